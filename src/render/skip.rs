//! Empty-space skipping: the runs of a ray that cross macrocells whose value range the
//! frame's transfer function (and scalar clipping) may make visible, found by a 3D DDA over
//! the volume's min/max macrocells ([`Macrocells`]). Samples outside the runs are
//! transparent without being taken, so skipping changes no pixel: a skipped sample would
//! have classified to zero.

use crate::transfer::VisibleRanges;
use crate::volume::macrocells::Macrocells;
use glam::DVec3;
use smallvec::SmallVec;
use std::sync::{Arc, Mutex};

/// Worst-case Catmull-Rom overshoot in 3D, as a fraction of the stencil's value range: the
/// weights' negative parts sum to at most (1.25^3 - 1) / 2 < 0.48.
const TRICUBIC_OVERSHOOT: f32 = 0.48;

/// The values samples in a macrocell of point range `(lo, hi)` can take: the range itself,
/// widened by the Catmull-Rom overshoot when `tricubic` (empty stays empty).
#[inline]
pub(crate) fn sampled((lo, hi): (f32, f32), tricubic: bool) -> (f32, f32) {
    let w = if tricubic && lo <= hi {
        TRICUBIC_OVERSHOOT * (hi - lo)
    } else {
        0.0
    };
    (lo - w, hi + w)
}

/// How many macrocell grids' distances a [`VisibleCellsCache`] keeps (frames in flight may
/// show different volumes of a sequence).
const CACHED: usize = 4;

/// The distances to visible cells of the last frames, kept while a volume's macrocells, the
/// visible ranges and the interpolation stay the same (consecutive frames with the same
/// transfer function and clip ranges); owned by the renderer.
#[derive(Debug, Default)]
pub struct VisibleCellsCache(Mutex<Vec<CachedDistances>>);

/// What distances were computed from (macrocells id, visible ranges, tricubic), and them.
type CachedDistances = (u64, VisibleRanges, bool, Arc<Vec<u8>>);

impl VisibleCellsCache {
    /// The cells of `cells` whose range may hold a visible value (widened by the Catmull-Rom
    /// overshoot when `tricubic`), as each cell's distance to the nearest of them.
    pub fn visible<'a>(
        &self,
        cells: &'a Macrocells,
        visible: &VisibleRanges,
        tricubic: bool,
    ) -> VisibleCells<'a> {
        let lock = || self.0.lock().unwrap_or_else(|e| e.into_inner());
        let key =
            |(id, v, t, _): &CachedDistances| *id == cells.id() && v == visible && *t == tricubic;
        let hit = lock().iter().find(|e| key(e)).map(|e| e.3.clone());
        // Computed outside the lock: frames rendered at once do not wait for each other.
        let distance = hit.unwrap_or_else(|| {
            let mask: Vec<bool> = cells
                .ranges()
                .iter()
                .map(|&range| range.0 <= range.1 && visible.intersects(sampled(range, tricubic)))
                .collect();
            let distance = Arc::new(chessboard_distance(&mask, cells.cells()));
            let mut entries = lock();
            entries.retain(|e| !key(e));
            entries.insert(0, (cells.id(), visible.clone(), tricubic, distance.clone()));
            entries.truncate(CACHED);
            distance
        });
        VisibleCells { cells, distance }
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

impl<'a> VisibleCells<'a> {
    /// Whether every macrocell may be visible (then skipping would only cost time).
    pub fn all_visible(&self) -> bool {
        self.distance.iter().all(|&d| d == 0)
    }

    /// The macrocells these are the visible ones of.
    pub fn macrocells(&self) -> &'a Macrocells {
        self.cells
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
        let offset = m.offset().map(|x| x as i64 as f64);
        let leave = |a: usize, lo: usize, hi: usize| {
            let at = |c: usize| (c << m.shift()) as i64 as f64 - offset[a];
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
        let size = (1usize << m.shift()) as f64;
        let delta: [f64; 3] = std::array::from_fn(|a| (size / d[a]).abs());
        let dir: [isize; 3] = std::array::from_fn(|a| d[a].signum() as isize);
        let stride = [1, m.cells()[0], m.cells()[0] * m.cells()[1]];
        let mut at = m.linear(c);
        let mut t = t0;
        // The last run, which the next visible cell may extend.
        let mut open: Option<(f64, f64)> = None;
        // Axis `$a` one cell on (the walk ends where it leaves the grid); every index of
        // the walk's arrays a constant, so that they stay in registers.
        macro_rules! advance {
            ($a:literal) => {{
                let ci = c[$a] as isize + dir[$a];
                if ci < 0 || ci as usize >= m.cells()[$a] {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::grid::GridView;

    /// Asserts that the runs of 300 random rays through a grid of `dims` with values `v`
    /// cover every sample in a macrocell visible for `visible`, sorted and disjoint; returns
    /// how many samples were in visible cells and how many outside every run.
    fn check_runs_cover(dims: [usize; 3], v: &[f32], visible: VisibleRanges) -> (usize, usize) {
        let g = GridView::new(v, dims);
        let m = Macrocells::build(&g);
        let cells = VisibleCellsCache::default().visible(&m, &visible, false);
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
        let (inside, outside) = check_runs_cover(dims, &v, VisibleRanges::new(vec![(0.9985, 2.0)]));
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
        let (inside, outside) = check_runs_cover(dims, &v, VisibleRanges::new(vec![(0.5, 2.0)]));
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
    fn the_cache_reuses_distances_only_for_the_same_cells_and_ranges() {
        let v: Vec<f32> = (0..20 * 20 * 20).map(|n| (n % 20) as f32).collect();
        let g = GridView::new(&v, [20, 20, 20]);
        let (a, b) = (Macrocells::build(&g), Macrocells::build(&g));
        let cache = VisibleCellsCache::default();
        let low = VisibleRanges::new(vec![(0.0, 1.0)]);
        let high = VisibleRanges::new(vec![(18.5, 30.0)]);
        let first = cache.visible(&a, &low, false).distance;
        assert!(Arc::ptr_eq(
            &first,
            &cache.visible(&a, &low, false).distance
        ));
        assert!(Arc::ptr_eq(
            &first,
            &cache.visible(&a.clone(), &low, false).distance
        ));
        for other in [
            cache.visible(&b, &low, false).distance,
            cache.visible(&a, &high, false).distance,
            cache.visible(&a, &low, true).distance,
        ] {
            assert!(!Arc::ptr_eq(&first, &other));
        }
        // Other ranges give other distances, equal to a fresh computation.
        let fresh = VisibleCellsCache::default()
            .visible(&a, &high, false)
            .distance;
        assert_eq!(*cache.visible(&a, &high, false).distance, *fresh);
        assert_ne!(*first, *fresh);
    }
}
