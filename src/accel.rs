//! Empty-space skipping: min/max macrocells over a volume (built once per volume), the value
//! ranges that the transfer function (and scalar clipping) can make visible, and the runs of
//! a ray that cross macrocells whose range may be visible (a 3D DDA). Samples outside the
//! runs are transparent without being taken.
//!
//! Each macrocell covers `edge`^3 voxels of index space and bounds every value a nearest,
//! trilinear or tricubic sample inside it can take (its points plus the tricubic stencil's
//! margin; Catmull-Rom overshoot is added per frame when the scene uses tricubic), so
//! skipping changes no pixel: a skipped sample would have classified to zero.

use crate::overlay::ScalarClip;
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
    /// The last frame's visibility mask and what it was computed from: consecutive frames
    /// with the same transfer function and clip ranges share it.
    last_mask: Mutex<Option<MaskKey>>,
}

/// What a visibility mask was computed from (visible ranges, tricubic), and the mask.
type MaskKey = (VisibleRanges, bool, Arc<Vec<bool>>);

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
        let mut ranges = Vec::with_capacity(cells.iter().product());
        // The points a sample in cell b can read: the tricubic stencil [floor - 1, floor + 2].
        let span = |b: usize, a: usize| {
            (
                (b * size).saturating_sub(1),
                ((b + 1) * size + 1).min(dims[a] - 1),
            )
        };
        for bz in 0..cells[2] {
            let (z0, z1) = span(bz, 2);
            for by in 0..cells[1] {
                let (y0, y1) = span(by, 1);
                for bx in 0..cells[0] {
                    let (x0, x1) = span(bx, 0);
                    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                    for k in z0..=z1 {
                        for j in y0..=y1 {
                            for i in x0..=x1 {
                                let v = g.at(i, j, k);
                                if v.is_finite() {
                                    lo = lo.min(v);
                                    hi = hi.max(v);
                                }
                            }
                        }
                    }
                    ranges.push((lo, hi));
                }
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
            last_mask: Mutex::new(None),
        }
    }

    /// The cell holding index position `p` (clamped to the grid of cells).
    #[inline]
    fn cell_of(&self, p: [f64; 3]) -> [usize; 3] {
        std::array::from_fn(|a| {
            (((p[a].max(0.0) as usize) + self.offset[a]) >> self.shift).min(self.cells[a] - 1)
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
    /// when `tricubic`); the last mask is reused while its inputs stay the same.
    pub fn visible(&self, visible: &VisibleRanges, tricubic: bool) -> VisibleCells<'_> {
        let mut last = self.last_mask.lock().unwrap_or_else(|e| e.into_inner());
        let mask = match &*last {
            Some((v, t, mask)) if v == visible && *t == tricubic => mask.clone(),
            _ => {
                let mask: Arc<Vec<bool>> = Arc::new(
                    self.ranges
                        .iter()
                        .map(|&(lo, hi)| {
                            let w = if tricubic && lo <= hi {
                                TRICUBIC_OVERSHOOT * (hi - lo)
                            } else {
                                0.0
                            };
                            lo <= hi && visible.intersects((lo - w, hi + w))
                        })
                        .collect(),
                );
                *last = Some((visible.clone(), tricubic, mask.clone()));
                mask
            }
        };
        VisibleCells { cells: self, mask }
    }
}

/// Distance (index units) by which runs are widened on each side, against the rounding of
/// sample positions to f32 (at most ~1e-3 voxel for grids up to 10^4 points per axis).
const RUN_MARGIN: f64 = 1e-3;

/// One frame's visible macrocells.
pub struct VisibleCells<'a> {
    cells: &'a Macrocells,
    mask: Arc<Vec<bool>>,
}

/// Ray intervals `(ta, tb)`, sorted and disjoint.
pub type Runs = SmallVec<[(f64, f64); 8]>;

impl VisibleCells<'_> {
    /// Whether every macrocell may be visible (then skipping would only cost time).
    pub fn all_visible(&self) -> bool {
        self.mask.iter().all(|&v| v)
    }

    /// The value range of the macrocell holding index position `p`.
    #[inline]
    pub fn range_at(&self, p: Vec3) -> (f32, f32) {
        self.cells.range_at(p)
    }

    /// The parts of `[t0, t1]` of the index-space ray `o + t d` that cross visible
    /// macrocells, widened by [`RUN_MARGIN`] and merged (Amanatides-Woo walk).
    pub fn runs(&self, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Runs {
        let m = self.cells;
        let mut runs = Runs::new();
        let margin = RUN_MARGIN / d.length().max(f64::MIN_POSITIVE);
        let p = o + d * t0;
        let mut c = m.cell_of(p.to_array());
        let size = (1usize << m.shift) as f64;
        // Per axis: the t of the next cell boundary, the t between boundaries, the step.
        let mut next = [f64::INFINITY; 3];
        let mut delta = [f64::INFINITY; 3];
        let mut dir = [0isize; 3];
        for a in 0..3 {
            let lower = (c[a] << m.shift) as f64 - m.offset[a] as f64;
            if d[a] > 0.0 {
                dir[a] = 1;
                delta[a] = size / d[a];
                next[a] = (lower + size - o[a]) / d[a];
            } else if d[a] < 0.0 {
                dir[a] = -1;
                delta[a] = -size / d[a];
                next[a] = (lower - o[a]) / d[a];
            }
        }
        let mut t = t0;
        loop {
            let a = if next[0] <= next[1] && next[0] <= next[2] {
                0
            } else if next[1] <= next[2] {
                1
            } else {
                2
            };
            let exit = next[a].min(t1);
            if self.mask[m.linear(c)] {
                let (ta, tb) = ((t - margin).max(t0), (exit + margin).min(t1));
                match runs.last_mut() {
                    Some(last) if last.1 >= ta => last.1 = tb,
                    _ => runs.push((ta, tb)),
                }
            }
            if exit >= t1 {
                return runs;
            }
            t = exit;
            let ci = c[a] as isize + dir[a];
            if ci < 0 || ci as usize >= m.cells[a] {
                return runs;
            }
            c[a] = ci as usize;
            next[a] += delta[a];
        }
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
    fn runs_cover_every_visible_macrocell_on_the_ray() {
        // A 37 x 29 x 21 grid whose values make a few scattered cells visible.
        let dims = [37, 29, 21];
        let v: Vec<f32> = (0..dims.iter().product::<usize>())
            .map(|n| ((n * 7919) % 1009) as f32 / 1009.0)
            .collect();
        let g = GridView::new(&v, dims);
        let m = Macrocells::build(&g);
        let visible = VisibleRanges(vec![(0.9985, 2.0)]);
        let cells = m.visible(&visible, false);
        let hi = DVec3::new(36.0, 28.0, 20.0);
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut inside, mut outside) = (0, 0);
        for _ in 0..300 {
            let o = DVec3::new(
                rnd() * 80.0 - 20.0,
                rnd() * 60.0 - 15.0,
                rnd() * 50.0 - 15.0,
            );
            let target = DVec3::new(rnd(), rnd(), rnd()) * hi;
            let d = (target - o) * (0.5 + rnd());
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
        // Both kinds occur: the test sees visible cells and skips invisible ones.
        assert!(inside > 1000 && outside > 10000, "{inside} {outside}");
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
