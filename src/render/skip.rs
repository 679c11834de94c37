//! Empty-space skipping: min/max macrocells over a volume (built once per volume), the value
//! ranges that the transfer function (and scalar clipping) can make visible, and the runs of
//! a ray that cross macrocells whose range may be visible (a 3D DDA). Samples outside the
//! runs are transparent without being taken.
//!
//! Each macrocell covers `edge`^3 voxels of index space and bounds every value a nearest,
//! trilinear or tricubic sample inside it can take (its points plus the tricubic stencil's
//! margin; Catmull-Rom overshoot is added per frame when the scene uses tricubic), so
//! skipping changes no pixel: a skipped sample would have classified to zero.

use crate::render::overlay::ScalarClip;
use crate::transfer::{Opacity, TransferFunction};
use crate::volume::grid::GridView;
use crate::volume::Voxel;
use glam::{DVec3, Vec3};
use smallvec::SmallVec;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};

/// Macrocell edge in voxels of dense grids (a power of two; measured by `volbatch bench`,
/// docs/performance.md). Sparse volumes use their bricks.
pub const SIZE: usize = 8;

/// log2 of the edge the next [`Macrocells::build`] uses: SIZE, unless `volbatch bench` is
/// measuring another edge (see [`set_edge_for_bench`]).
static EDGE_LOG2: AtomicU32 = AtomicU32::new(SIZE.trailing_zeros());

/// For `volbatch bench` only: the macrocell edge (4, 8, 16, ...) of the following builds.
pub fn set_edge_for_bench(edge: usize) {
    assert!(
        edge.is_power_of_two(),
        "macrocell edge {edge} must be a power of two"
    );
    EDGE_LOG2.store(edge.trailing_zeros(), Ordering::Relaxed);
}

/// Worst-case Catmull-Rom overshoot in 3D, as a fraction of the stencil's value range: the
/// weights' negative parts sum to at most (1.25^3 - 1) / 2 < 0.48.
const TRICUBIC_OVERSHOOT: f32 = 0.48;

/// The range of no value (lo > hi): the start of a union.
const EMPTY_RANGE: (f32, f32) = (f32::INFINITY, f32::NEG_INFINITY);

/// The union of two ranges (of non-NaN bounds; either may be empty).
#[inline(always)]
fn union(a: (f32, f32), b: (f32, f32)) -> (f32, f32) {
    // The comparisons are the min and max instructions: no NaN to handle.
    (
        if b.0 < a.0 { b.0 } else { a.0 },
        if b.1 > a.1 { b.1 } else { a.1 },
    )
}

/// The range of `v` alone, empty if `v` is not finite.
#[inline(always)]
fn finite(v: f32) -> (f32, f32) {
    if v.is_finite() {
        (v, v)
    } else {
        EMPTY_RANGE
    }
}

/// Widens each column's range (`lo[n]`, `hi[n]`) by point n of `plane` where it is finite.
#[inline]
fn column_ranges<T: Voxel>(lo: &mut [f32], hi: &mut [f32], plane: &[T]) {
    for ((lo, hi), v) in lo.iter_mut().zip(hi.iter_mut()).zip(plane) {
        let (a, b) = union((*lo, *hi), finite(v.to_f32()));
        (*lo, *hi) = (a, b);
    }
}

/// Per-macrocell (min, max) of the finite values a sample there can take.
#[derive(Debug)]
pub struct Macrocells {
    cells: [usize; 3],
    /// log2 of the edge in voxels.
    shift: u32,
    /// Index position i lies in cell `(i + offset) >> shift` (sparse bricks are aligned to
    /// the file's index grid, not to the volume's corner).
    offset: [usize; 3],
    ranges: Vec<(f32, f32)>,
    /// The last frame's distances to visible cells and what they were computed from:
    /// consecutive frames with the same transfer function and clip ranges share them.
    last_distance: Mutex<Option<DistanceKey>>,
}

/// What the distances to visible cells were computed from (visible ranges, tricubic), and
/// the distances.
type DistanceKey = (VisibleRanges, bool, Arc<Vec<u8>>);

impl Clone for Macrocells {
    fn clone(&self) -> Self {
        Macrocells::from_ranges(self.cells, self.shift, self.offset, self.ranges.clone())
    }
}

impl Macrocells {
    /// Macrocells of a dense grid, with the edge [`SIZE`] (or the bench's).
    pub fn build<T: Voxel>(g: &GridView<T>) -> Macrocells {
        let dims = g.dims();
        let shift = EDGE_LOG2.load(Ordering::Relaxed);
        let size = 1usize << shift;
        let cells = dims.map(|d| d.div_ceil(size).max(1));
        // The points a sample in cell b can read along axis a: the tricubic stencil
        // [floor - 1, floor + 2], so [b size - 1, (b + 1) size + 1] within the grid.
        let spans: [Vec<(usize, usize)>; 3] = std::array::from_fn(|a| {
            (0..cells[a])
                .map(|b| {
                    (
                        (b * size).saturating_sub(1),
                        ((b + 1) * size + 1).min(dims[a] - 1),
                    )
                })
                .collect()
        });
        // A box's range is the union of its columns' ranges, so it is found one axis at a
        // time, a slab of cells (one z span) at a time: each (x, y) column's range over the
        // z span, point by point over whole planes (vector instructions), then those over
        // each row's x spans, then over the y spans. Every point is read about
        // (size + 3) / size times, not (size + 3)^3 / size^3.
        let [nx, ny, _] = dims;
        let cx = cells[0];
        let (mut lo, mut hi) = (vec![0f32; nx * ny], vec![0f32; nx * ny]);
        let mut along_x = Vec::with_capacity(cx * ny);
        let mut ranges = Vec::with_capacity(cells.iter().product());
        for &(z0, z1) in &spans[2] {
            lo.fill(f32::INFINITY);
            hi.fill(f32::NEG_INFINITY);
            for k in z0..=z1 {
                column_ranges(&mut lo, &mut hi, g.plane(k));
            }
            along_x.clear();
            for j in 0..ny {
                let (lo, hi) = (&lo[nx * j..][..nx], &hi[nx * j..][..nx]);
                along_x.extend(
                    spans[0].iter().map(|&(x0, x1)| {
                        (x0..=x1).fold(EMPTY_RANGE, |r, i| union(r, (lo[i], hi[i])))
                    }),
                );
            }
            for &(y0, y1) in &spans[1] {
                ranges.extend(
                    (0..cx).map(|bx| {
                        (y0..=y1).fold(EMPTY_RANGE, |r, j| union(r, along_x[bx + cx * j]))
                    }),
                );
            }
        }
        Macrocells::from_ranges(cells, shift, [0; 3], ranges)
    }

    /// Macrocells from precomputed per-cell ranges (sparse volumes: one cell per brick).
    pub fn from_ranges(
        cells: [usize; 3],
        shift: u32,
        offset: [usize; 3],
        ranges: Vec<(f32, f32)>,
    ) -> Macrocells {
        assert_eq!(ranges.len(), cells.iter().product::<usize>());
        Macrocells {
            cells,
            shift,
            offset,
            ranges,
            last_distance: Mutex::new(None),
        }
    }

    /// The cell holding index position `p` (clamped to the grid of cells). The position is
    /// truncated through i64, one instruction before AVX-512 (it saturates at 2^63 - 1, which
    /// clamps to the last cell as well).
    #[inline]
    fn cell_of(&self, p: [f64; 3]) -> [usize; 3] {
        std::array::from_fn(|a| {
            let i = p[a].max(0.0) as i64 as usize;
            ((i + self.offset[a]) >> self.shift).min(self.cells[a] - 1)
        })
    }

    #[inline]
    fn linear(&self, c: [usize; 3]) -> usize {
        c[0] + self.cells[0] * (c[1] + self.cells[1] * c[2])
    }

    /// The value range of the macrocell holding index position `p` (empty: lo > hi).
    #[inline]
    pub fn range_at(&self, p: Vec3) -> (f32, f32) {
        self.ranges[self.linear(self.cell_of([p.x as f64, p.y as f64, p.z as f64]))]
    }

    /// The cells whose range may hold a visible value (widened by the Catmull-Rom overshoot
    /// when `tricubic`), as each cell's distance to the nearest of them; the last one is
    /// reused while its inputs stay the same.
    pub fn visible(&self, visible: &VisibleRanges, tricubic: bool) -> VisibleCells<'_> {
        let mut last = self.last_distance.lock().unwrap_or_else(|e| e.into_inner());
        let distance = match &*last {
            Some((v, t, distance)) if v == visible && *t == tricubic => distance.clone(),
            _ => {
                let mask: Vec<bool> = self
                    .ranges
                    .iter()
                    .map(|&(lo, hi)| {
                        let w = if tricubic && lo <= hi {
                            TRICUBIC_OVERSHOOT * (hi - lo)
                        } else {
                            0.0
                        };
                        lo <= hi && visible.intersects((lo - w, hi + w))
                    })
                    .collect();
                let distance = Arc::new(chessboard_distance(&mask, self.cells));
                *last = Some((visible.clone(), tricubic, distance.clone()));
                distance
            }
        };
        VisibleCells {
            cells: self,
            distance,
        }
    }
}

/// Per cell of a `cells` grid (x fastest), the chessboard (L-infinity) distance in cells to
/// the nearest cell set in `mask` (0 for those), at most 255 (also with none set): two
/// raster passes over the grid padded by a cell, each taking the 13 neighbours already
/// visited (exact for this metric).
fn chessboard_distance(mask: &[bool], cells: [usize; 3]) -> Vec<u8> {
    let [nx, ny, nz] = cells;
    let (px, py) = (nx + 2, ny + 2);
    let padded = |x: usize, y: usize, z: usize| x + 1 + px * (y + 1 + py * (z + 1));
    let mut d = vec![255u8; px * py * (nz + 2)];
    for z in 0..nz {
        for y in 0..ny {
            let (row, at) = (padded(0, y, z), nx * (y + ny * z));
            for x in 0..nx {
                d[row + x] = if mask[at + x] { 0 } else { 255 };
            }
        }
    }
    // How far back in the padded grid the 13 neighbours before a cell (in raster order: z,
    // then y, then x) lie; the backward pass takes their mirror images.
    let mut back = [0usize; 13];
    let mut n = 0;
    for z in -1isize..=1 {
        for y in -1isize..=1 {
            for x in -1isize..=1 {
                if (z, y, x) < (0, 0, 0) {
                    back[n] = -(x + px as isize * (y + py as isize * z)) as usize;
                    n += 1;
                }
            }
        }
    }
    for z in 0..nz {
        for y in 0..ny {
            for i in padded(0, y, z)..padded(0, y, z) + nx {
                let near = back.iter().map(|&o| d[i - o]).min().unwrap_or(255);
                d[i] = d[i].min(near.saturating_add(1));
            }
        }
    }
    for z in (0..nz).rev() {
        for y in (0..ny).rev() {
            for i in (padded(0, y, z)..padded(0, y, z) + nx).rev() {
                let near = back.iter().map(|&o| d[i + o]).min().unwrap_or(255);
                d[i] = d[i].min(near.saturating_add(1));
            }
        }
    }
    let mut out = Vec::with_capacity(mask.len());
    for z in 0..nz {
        for y in 0..ny {
            out.extend_from_slice(&d[padded(0, y, z)..padded(0, y, z) + nx]);
        }
    }
    out
}

/// Distance (index units) by which runs are widened on each side, against the rounding of
/// sample positions to f32 (at most ~1e-3 voxel for grids up to 10^4 points per axis).
const RUN_MARGIN: f64 = 1e-3;

/// One frame's visible macrocells.
pub struct VisibleCells<'a> {
    cells: &'a Macrocells,
    /// Per cell: the chessboard distance in cells to the nearest visible one (0: visible).
    distance: Arc<Vec<u8>>,
}

/// Ray intervals `(ta, tb)`, sorted and disjoint.
pub type Runs = SmallVec<[(f64, f64); 8]>;

impl VisibleCells<'_> {
    /// Whether every macrocell may be visible (then skipping would only cost time).
    pub fn all_visible(&self) -> bool {
        self.distance.iter().all(|&d| d == 0)
    }

    /// The value range of the macrocell holding index position `p`.
    #[inline]
    pub fn range_at(&self, p: Vec3) -> (f32, f32) {
        self.cells.range_at(p)
    }

    /// The parts of `[t0, t1]` of the index-space ray `o + t d` that cross visible
    /// macrocells, widened by [`RUN_MARGIN`] and merged: an Amanatides-Woo walk that, from a
    /// cell `k + 1 > 1` cells from any visible one, jumps to where the ray leaves the
    /// `2k + 1` cells wide cube around it (all invisible), a few steps across open space.
    /// Inlined into the per-ray loop (compiled for the CPU's vector instructions there);
    /// the walk keeps the cell's linear index and the open run in registers.
    #[inline(always)]
    pub fn runs(&self, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Runs {
        let m = self.cells;
        let mut runs = Runs::new();
        let margin = RUN_MARGIN / d.length().max(f64::MIN_POSITIVE);
        // Where the ray leaves the cells lo..=hi of axis a. (Cell coordinates and offsets
        // are far below 2^53: through i64, each conversion is one instruction, not the
        // sequence an unsigned one takes before AVX-512.)
        let offset = m.offset.map(|x| x as i64 as f64);
        let leave = |a: usize, lo: usize, hi: usize| {
            let at = |c: usize| (c << m.shift) as i64 as f64 - offset[a];
            if d[a] > 0.0 {
                (at(hi + 1) - o[a]) / d[a]
            } else if d[a] < 0.0 {
                (at(lo) - o[a]) / d[a]
            } else {
                f64::INFINITY
            }
        };
        let mut c = m.cell_of((o + d * t0).to_array());
        // Per axis: the t of the next cell boundary, the t between boundaries, the step in
        // cells and in the linear index.
        let mut next: [f64; 3] = std::array::from_fn(|a| leave(a, c[a], c[a]));
        let size = (1usize << m.shift) as f64;
        let delta: [f64; 3] = std::array::from_fn(|a| (size / d[a]).abs());
        let dir: [isize; 3] = std::array::from_fn(|a| d[a].signum() as isize);
        let stride = [1, m.cells[0], m.cells[0] * m.cells[1]];
        let mut at = m.linear(c);
        let mut t = t0;
        // The last run, which the next visible cell may extend.
        let mut open: Option<(f64, f64)> = None;
        // Axis `$a` one cell on (the walk ends where it leaves the grid); every index of
        // the walk's arrays a constant, so that they stay in registers.
        macro_rules! advance {
            ($a:literal) => {{
                let ci = c[$a] as isize + dir[$a];
                if ci < 0 || ci as usize >= m.cells[$a] {
                    break;
                }
                c[$a] = ci as usize;
                at = at.wrapping_add_signed(dir[$a] * stride[$a] as isize);
                next[$a] += delta[$a];
            }};
        }
        loop {
            let (a, boundary) = if next[0] <= next[1] && next[0] <= next[2] {
                (0, next[0])
            } else if next[1] <= next[2] {
                (1, next[1])
            } else {
                (2, next[2])
            };
            let exit = boundary.min(t1);
            match self.distance[at] {
                0 => {
                    let (ta, tb) = ((t - margin).max(t0), (exit + margin).min(t1));
                    match &mut open {
                        Some(last) if last.1 >= ta => last.1 = tb,
                        _ => {
                            if let Some(last) = open.replace((ta, tb)) {
                                runs.push(last);
                            }
                        }
                    }
                }
                1 => {}
                far => {
                    let k = far as usize - 1;
                    let out = (0..3)
                        .map(|a| leave(a, c[a].saturating_sub(k), c[a] + k))
                        .fold(f64::INFINITY, f64::min);
                    if out >= t1 {
                        break;
                    }
                    // Just inside the cube, if that is past this cell and the position
                    // rounds to a cell of the cube.
                    let tj = out - margin;
                    let to = m.cell_of((o + d * tj).to_array());
                    if tj > exit && (0..3).all(|a| to[a].abs_diff(c[a]) <= k) {
                        (t, c, at) = (tj, to, m.linear(to));
                        next = std::array::from_fn(|a| leave(a, c[a], c[a]));
                        continue;
                    }
                }
            }
            if exit >= t1 {
                break;
            }
            t = exit;
            match a {
                0 => advance!(0),
                1 => advance!(1),
                _ => advance!(2),
            }
        }
        if let Some(last) = open {
            runs.push(last);
        }
        runs
    }
}

/// Value intervals whose classification may be non-zero.
#[derive(Clone, Debug, PartialEq)]
pub struct VisibleRanges(Vec<(f32, f32)>);

impl VisibleRanges {
    /// None when every value may be visible (e.g. Levoy contours, whose opacity depends
    /// on the gradient only).
    pub fn of(transfer: &TransferFunction, clip: Option<&ScalarClip>) -> Option<VisibleRanges> {
        let nodes: Vec<(f32, f32)> = match &transfer.opacity {
            Opacity::PerUnitDistance { opacity, .. } => {
                opacity.nodes().map(|(x, y)| (x, y[0])).collect()
            }
            Opacity::Extinction(e) => e.nodes().map(|(x, y)| (x, y[0])).collect(),
            Opacity::Levoy { .. } => return None,
        };
        let mut ranges = Vec::new();
        let (first, last) = (nodes[0], nodes[nodes.len() - 1]);
        if first.1 > 0.0 {
            ranges.push((f32::NEG_INFINITY, first.0));
        }
        for w in nodes.windows(2) {
            if w[0].1 > 0.0 || w[1].1 > 0.0 {
                ranges.push((w[0].0, w[1].0));
            }
        }
        if last.1 > 0.0 {
            ranges.push((last.0, f32::INFINITY));
        }
        if let Some(clip) = clip {
            let support = clip.support();
            ranges = ranges
                .iter()
                .flat_map(|&(a, b)| support.iter().map(move |&(c, d)| (a.max(c), b.min(d))))
                .filter(|(a, b)| a <= b)
                .collect();
        }
        Some(VisibleRanges(ranges))
    }

    /// Whether any value in `[lo, hi]` may be visible.
    #[inline]
    pub fn intersects(&self, (lo, hi): (f32, f32)) -> bool {
        self.0.iter().any(|&(a, b)| lo <= b && hi >= a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transfer::Piecewise;

    #[test]
    fn macrocells_bound_their_samples() {
        let dims = [20, 9, 3];
        let v: Vec<f32> = (0..dims.iter().product::<usize>())
            .map(|n| (n % 20) as f32)
            .collect();
        let g = GridView::new(&v, dims);
        let m = Macrocells::build(&g);
        // Cell 0 along x covers points 0..=9 (with the margin), cell 1 points 7..=17.
        assert_eq!(m.range_at(Vec3::new(3.0, 1.0, 1.0)), (0.0, 9.0));
        assert_eq!(m.range_at(Vec3::new(8.0, 1.0, 1.0)), (7.0, 17.0));
        assert_eq!(m.range_at(Vec3::new(19.0, 8.0, 2.0)), (15.0, 19.0));
    }

    #[test]
    fn macrocells_are_the_brute_force_ranges() {
        // Odd sizes, axes of one and two points, NaN and infinities among the values.
        for dims in [[37, 29, 21], [1, 17, 9], [8, 8, 8], [9, 2, 1], [2, 1, 33]] {
            let v: Vec<f32> = (0..dims.iter().product::<usize>())
                .map(|n| match (n * 7919) % 1013 {
                    0 => f32::NAN,
                    1 => f32::INFINITY,
                    2 => f32::NEG_INFINITY,
                    r => r as f32 - 500.0,
                })
                .collect();
            let g = GridView::new(&v, dims);
            let m = Macrocells::build(&g);
            let mut want = Vec::new();
            for bz in 0..m.cells[2] {
                for by in 0..m.cells[1] {
                    for bx in 0..m.cells[0] {
                        let span = |b: usize, a: usize| {
                            (b * SIZE).saturating_sub(1)..=((b + 1) * SIZE + 1).min(dims[a] - 1)
                        };
                        let mut r = EMPTY_RANGE;
                        for k in span(bz, 2) {
                            for j in span(by, 1) {
                                for i in span(bx, 0) {
                                    let x = g.at(i, j, k);
                                    if x.is_finite() {
                                        r = (r.0.min(x), r.1.max(x));
                                    }
                                }
                            }
                        }
                        want.push(r);
                    }
                }
            }
            assert_eq!(m.ranges, want, "{dims:?}");
        }
    }

    /// Asserts that the runs of 300 random rays through a grid of `dims` with values `v`
    /// cover every sample in a macrocell visible for `visible`, sorted and disjoint; returns
    /// how many samples were in visible cells and how many outside every run.
    fn check_runs_cover(dims: [usize; 3], v: &[f32], visible: VisibleRanges) -> (usize, usize) {
        let g = GridView::new(v, dims);
        let m = Macrocells::build(&g);
        let cells = m.visible(&visible, false);
        let hi = DVec3::from_array(dims.map(|n| (n - 1) as f64));
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut inside, mut outside) = (0, 0);
        for r in 0..300 {
            let o = (DVec3::new(rnd(), rnd(), rnd()) * 2.2 - 0.6) * hi;
            let target = DVec3::new(rnd(), rnd(), rnd()) * hi;
            // Every tenth ray along an axis (no crossings of the other two).
            let d = match r % 10 {
                0 => DVec3::new(hi.x * (0.5 + rnd()), 0.0, 0.0),
                _ => (target - o) * (0.5 + rnd()),
            };
            let o = if r % 10 == 0 {
                DVec3::new(-5.0, target.y, target.z)
            } else {
                o
            };
            let Some((t0, t1)) = crate::render::clip_to_box(o, d, hi) else {
                continue;
            };
            let runs = cells.runs(o, d, t0, t1);
            assert!(runs.windows(2).all(|w| w[0].1 < w[1].0), "{runs:?}");
            for k in 0..=2000 {
                let t = (t0 + (t1 - t0) * k as f64 / 2000.0).min(t1);
                let p = (o + d * t).as_vec3();
                let in_run = runs.iter().any(|&(a, b)| a <= t && t <= b);
                if visible.intersects(m.range_at(p)) {
                    assert!(
                        in_run,
                        "t {t} at {p} in a visible cell but in no run {runs:?}"
                    );
                    inside += 1;
                } else if !in_run {
                    outside += 1;
                }
            }
        }
        (inside, outside)
    }

    #[test]
    fn runs_cover_every_visible_macrocell_on_the_ray() {
        // A 37 x 29 x 21 grid whose values make a few scattered cells visible.
        let dims = [37, 29, 21];
        let v: Vec<f32> = (0..dims.iter().product::<usize>())
            .map(|n| ((n * 7919) % 1009) as f32 / 1009.0)
            .collect();
        let (inside, outside) = check_runs_cover(dims, &v, VisibleRanges(vec![(0.9985, 2.0)]));
        // Both kinds occur: the test sees visible cells and skips invisible ones.
        assert!(inside > 1000 && outside > 10000, "{inside} {outside}");
    }

    #[test]
    fn runs_jump_open_space_without_missing_a_cell() {
        // 97^3 (13^3 cells) with three small visible blobs and open space around them,
        // so that walks jump (cells up to 12 cells from a visible one).
        let dims = [97, 97, 97];
        let blobs = [[20.0, 30.0, 70.0], [80.0, 75.0, 20.0], [50.0, 50.0, 50.0]];
        let v: Vec<f32> = (0..97 * 97 * 97)
            .map(|n| {
                let p = [n % 97, n / 97 % 97, n / 9409].map(|c| c as f32);
                let near = blobs
                    .iter()
                    .any(|b| (0..3).all(|a| (p[a] - b[a]).abs() < 2.5));
                if near {
                    1.0
                } else {
                    0.0
                }
            })
            .collect();
        let (inside, outside) = check_runs_cover(dims, &v, VisibleRanges(vec![(0.5, 2.0)]));
        assert!(inside > 1000 && outside > 100_000, "{inside} {outside}");
    }

    #[test]
    fn chessboard_distance_is_the_brute_force_one() {
        let cells = [7, 5, 6];
        let n: usize = cells.iter().product();
        let mask: Vec<bool> = (0..n).map(|i| (i * 37) % 23 == 0).collect();
        let d = chessboard_distance(&mask, cells);
        let xyz = |i: usize| [i % 7, i / 7 % 5, i / 35].map(|c| c as isize);
        for (i, &got) in d.iter().enumerate() {
            let want = (0..n)
                .filter(|&j| mask[j])
                .map(|j| (0..3).map(|a| (xyz(i)[a] - xyz(j)[a]).abs()).max().unwrap())
                .min()
                .unwrap();
            assert_eq!(got as isize, want, "cell {:?}", xyz(i));
        }
        assert!(d.iter().any(|&x| x >= 2), "the mask leaves open space");
        assert!(chessboard_distance(&[false; 8], [2, 2, 2])
            .iter()
            .all(|&x| x == 255));
    }

    #[test]
    fn visible_ranges_from_opacity_nodes_and_clipping() {
        let tf = TransferFunction::new(
            Piecewise::new(&[(0.0, [1.0, 1.0, 1.0])]).unwrap(),
            Opacity::PerUnitDistance {
                opacity: Piecewise::new(&[
                    (0.0, [0.0]),
                    (1.0, [0.0]),
                    (2.0, [0.5]),
                    (3.0, [0.0]),
                    (5.0, [0.0]),
                ])
                .unwrap(),
                unit_distance: 1.0,
            },
        );
        let r = VisibleRanges::of(&tf, None).unwrap();
        assert_eq!(r, VisibleRanges(vec![(1.0, 2.0), (2.0, 3.0)]));
        assert!(!r.intersects((3.5, 4.5)) && r.intersects((2.9, 9.0)));
        let clip = ScalarClip {
            ranges: vec![(2.5, 10.0)],
            soft: 0.0,
            slices: false,
        };
        let c = VisibleRanges::of(&tf, Some(&clip)).unwrap();
        assert_eq!(c, VisibleRanges(vec![(2.5, 3.0)]));
    }
}
