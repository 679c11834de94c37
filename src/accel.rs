//! Empty-space skipping: min/max macrocells over a dense grid, and the value ranges that
//! the transfer function (and scalar clipping) can make visible. A sample whose
//! macrocell's range misses every visible range is transparent without being sampled.
//!
//! Each macrocell covers `SIZE`^3 voxels of index space and bounds every value a nearest,
//! trilinear or tricubic sample inside it can take (its points plus a one-voxel margin),
//! so skipping changes no pixel: a skipped sample would have classified to zero.

use crate::overlay::ScalarClip;
use crate::transfer::{Opacity, TransferFunction};
use crate::volume::grid::GridView;
use crate::volume::Voxel;
use glam::Vec3;
use std::sync::atomic::{AtomicU32, Ordering};

/// Macrocell edge in voxels (a power of two; measured by `volbatch bench`, docs/performance.md).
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

/// Per-macrocell (min, max) of the finite values a sample there can take.
#[derive(Clone, Debug)]
pub struct Macrocells {
    cells: [usize; 3],
    /// log2 of the edge in voxels.
    shift: u32,
    ranges: Vec<(f32, f32)>,
}

impl Macrocells {
    pub fn build<T: Voxel>(g: &GridView<T>) -> Macrocells {
        let dims = g.dims();
        let shift = EDGE_LOG2.load(Ordering::Relaxed);
        let size = 1usize << shift;
        let cells = dims.map(|d| d.div_ceil(size).max(1));
        let mut ranges = Vec::with_capacity(cells.iter().product());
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
        Macrocells {
            cells,
            shift,
            ranges,
        }
    }

    /// The value range of the macrocell holding index position `p` (empty: lo > hi).
    #[inline]
    pub fn range_at(&self, p: Vec3) -> (f32, f32) {
        let c = |a: usize| ((p[a].max(0.0) as usize) >> self.shift).min(self.cells[a] - 1);
        self.ranges[c(0) + self.cells[0] * (c(1) + self.cells[1] * c(2))]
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
