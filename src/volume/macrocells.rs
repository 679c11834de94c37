//! Min/max macrocells over a volume: per block of `edge`^3 voxels of index space, the range
//! of every value a nearest, trilinear or tricubic sample inside it can take (its points
//! plus the tricubic stencil's margin). Built once per volume (a sparse volume's bricks are
//! its cells); the renderer's empty-space skipping (`render::skip`) walks them.

use crate::volume::grid::{scoped_for_each, GridView};
use crate::volume::Voxel;
use glam::Vec3;
use std::sync::atomic::{AtomicU64, Ordering};

/// Macrocell edge in voxels of dense grids (a power of two; measured by `volbatch bench`,
/// docs/performance.md). Sparse volumes use their bricks.
pub const SIZE: usize = 8;

/// The next [`Macrocells::id`].
static NEXT_ID: AtomicU64 = AtomicU64::new(1);

/// The range of no value (lo > hi): the start of a union.
pub(crate) const EMPTY_RANGE: (f32, f32) = (f32::INFINITY, f32::NEG_INFINITY);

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
pub(crate) fn column_ranges<T: Voxel>(lo: &mut [f32], hi: &mut [f32], plane: &[T]) {
    for ((lo, hi), v) in lo.iter_mut().zip(hi.iter_mut()).zip(plane) {
        let (a, b) = union((*lo, *hi), finite(v.to_f32()));
        (*lo, *hi) = (a, b);
    }
}

/// Per axis and cell of `size` voxels, the points a sample in the cell can read: the
/// tricubic stencil [floor - 1, floor + 2], so [b size - 1, (b + 1) size + 1] within the grid.
pub(crate) fn spans(dims: [usize; 3], size: usize) -> [Vec<(usize, usize)>; 3] {
    std::array::from_fn(|a| {
        (0..dims[a].div_ceil(size).max(1))
            .map(|b| {
                (
                    (b * size).saturating_sub(1),
                    ((b + 1) * size + 1).min(dims[a] - 1),
                )
            })
            .collect()
    })
}

/// The ranges of one slab of cells (one z span of [`spans`]), x fastest: `planes` widens
/// each (x, y) column's range by every plane of the span ([`column_ranges`]).
///
/// A box's range is the union of its columns' ranges, so it is found one axis at a time:
/// each column's range over the z span, point by point over whole planes (vector
/// instructions), then those over each row's x spans, then over the y spans. Every point is
/// read about (size + 3) / size times, not (size + 3)^3 / size^3.
pub(crate) fn slab_ranges(
    dims: [usize; 3],
    spans: &[Vec<(usize, usize)>; 3],
    planes: impl FnOnce(&mut [f32], &mut [f32]),
) -> Vec<(f32, f32)> {
    let [nx, ny, _] = dims;
    let cx = spans[0].len();
    let (mut lo, mut hi) = (
        vec![f32::INFINITY; nx * ny],
        vec![f32::NEG_INFINITY; nx * ny],
    );
    planes(&mut lo, &mut hi);
    let mut along_x = Vec::with_capacity(cx * ny);
    for j in 0..ny {
        let (lo, hi) = (&lo[nx * j..][..nx], &hi[nx * j..][..nx]);
        along_x.extend(
            spans[0]
                .iter()
                .map(|&(x0, x1)| (x0..=x1).fold(EMPTY_RANGE, |r, i| union(r, (lo[i], hi[i])))),
        );
    }
    let mut out = Vec::with_capacity(cx * spans[1].len());
    for &(y0, y1) in &spans[1] {
        out.extend(
            (0..cx).map(|bx| (y0..=y1).fold(EMPTY_RANGE, |r, j| union(r, along_x[bx + cx * j]))),
        );
    }
    out
}

/// Per-macrocell (min, max) of the finite values a sample there can take.
#[derive(Clone, Debug)]
pub struct Macrocells {
    cells: [usize; 3],
    /// log2 of the edge in voxels.
    shift: u32,
    /// Index position i lies in cell `(i + offset) >> shift` (sparse bricks are aligned to
    /// the file's index grid, not to the volume's corner).
    offset: [usize; 3],
    ranges: Vec<(f32, f32)>,
    /// Tells these cells from those of every other build (clones share it), so that what a
    /// renderer derives from them per frame can be kept for the next frame.
    id: u64,
}

impl Macrocells {
    /// Macrocells of a dense grid, with the edge [`SIZE`].
    pub fn build<T: Voxel>(g: &GridView<T>) -> Macrocells {
        Macrocells::build_with_edge(g, SIZE)
    }

    /// Macrocells of a dense grid, `edge` voxels wide (a power of two: `volbatch bench`
    /// measures other edges than [`SIZE`]).
    pub fn build_with_edge<T: Voxel>(g: &GridView<T>, edge: usize) -> Macrocells {
        assert!(
            edge.is_power_of_two(),
            "macrocell edge {edge} must be a power of two"
        );
        let dims = g.dims();
        let shift = edge.trailing_zeros();
        let spans = spans(dims, 1 << shift);
        // The slabs on the job's threads, each with its own planes; their cells in order.
        let mut slabs = vec![Vec::new(); spans[2].len()];
        scoped_for_each(slabs.iter_mut().zip(&spans[2]), |(out, &(z0, z1))| {
            *out = slab_ranges(dims, &spans, |lo, hi| {
                for k in z0..=z1 {
                    column_ranges(lo, hi, g.plane(k));
                }
            });
        });
        let cells = spans.each_ref().map(|s| s.len());
        Macrocells::from_ranges(cells, shift, [0; 3], slabs.concat())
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
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
        }
    }

    /// The cell holding index position `p` (clamped to the grid of cells). The position is
    /// truncated through i64, one instruction before AVX-512 (it saturates at 2^63 - 1, which
    /// clamps to the last cell as well).
    #[inline]
    pub(crate) fn cell_of(&self, p: [f64; 3]) -> [usize; 3] {
        std::array::from_fn(|a| {
            let i = p[a].max(0.0) as i64 as usize;
            ((i + self.offset[a]) >> self.shift).min(self.cells[a] - 1)
        })
    }

    #[inline]
    pub(crate) fn linear(&self, c: [usize; 3]) -> usize {
        c[0] + self.cells[0] * (c[1] + self.cells[1] * c[2])
    }

    /// The value range of the macrocell holding index position `p` (empty: lo > hi).
    #[inline]
    pub fn range_at(&self, p: Vec3) -> (f32, f32) {
        self.ranges[self.linear(self.cell_of([p.x as f64, p.y as f64, p.z as f64]))]
    }

    /// The number of cells along each axis.
    pub fn cells(&self) -> [usize; 3] {
        self.cells
    }

    /// log2 of the cell edge in voxels.
    pub fn shift(&self) -> u32 {
        self.shift
    }

    /// Index position i lies in cell `(i + offset) >> shift`.
    pub fn offset(&self) -> [usize; 3] {
        self.offset
    }

    /// Per cell (x fastest), the range of the finite values a sample there can take (empty:
    /// lo > hi).
    pub fn ranges(&self) -> &[(f32, f32)] {
        &self.ranges
    }

    /// What tells these cells from those of other builds (clones share it).
    pub fn id(&self) -> u64 {
        self.id
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
