//! Sampling a dense grid in continuous index space: nearest, trilinear and tricubic
//! (Catmull-Rom), and central-difference gradients, generic over the voxel type so each
//! scalar type gets its own monomorphised kernel.
//!
//! Positions outside `[0, dims-1]` are clamped to the border (the renderer only asks inside).
//! An axis with a single grid point is constant along that axis.

use super::{Volume, Voxel};
use glam::{UVec3, Vec3, Vec4};

pub(crate) mod avx2;

/// A scalar field the renderer can sample at continuous index positions.
pub trait Field: Sync {
    fn sample(&self, p: Vec3) -> f32;

    /// The largest index coordinate along each axis (the field's domain is `[0, max]`).
    fn index_max(&self) -> Vec3;

    /// Grid points per axis when the field is a dense grid (isosurfaces then use its
    /// trilinear cells); None for fields without cells.
    fn grid_dims(&self) -> Option<[usize; 3]> {
        None
    }

    /// The 8 corner values of cell `c` (`v[i + 2j + 4k]`), when [`Field::grid_dims`] is Some.
    fn cell(&self, _c: [usize; 3]) -> [f64; 8] {
        [0.0; 8]
    }

    /// Whether [`Field::sample_with_gradient`] costs about one sample (the grid stores each
    /// point's gradient with its value), so that a classifier may take the gradient with
    /// every sample rather than only with the visible ones.
    const GRADIENT_WITH_SAMPLE: bool = false;

    /// [`Field::sample`] and [`Field::gradient`] at `p` together (one interpolation where
    /// the grid stores both per point).
    #[inline(always)]
    fn sample_with_gradient(&self, p: Vec3) -> (f32, Vec3) {
        (self.sample(p), self.gradient(p))
    }

    /// This field as a trilinear grid the vector kernels sample ([`crate::render::kernel`]).
    fn lane_grid(&self) -> Option<avx2::LaneGrid<'_>> {
        None
    }

    /// The gradients (with the values) stored per point of [`Self::lane_grid`], for shaded
    /// vector kernels.
    fn lane_gradients(&self) -> Option<&[Vec4]> {
        None
    }

    /// Gradient in index space (per voxel step) by central differences one voxel apart,
    /// one-sided where the border cuts the stencil; zero along an axis of one point.
    #[inline]
    fn gradient(&self, p: Vec3) -> Vec3 {
        let max = self.index_max();
        let mut g = Vec3::ZERO;
        for a in 0..3 {
            let (mut hi, mut lo) = (p, p);
            hi[a] = (p[a] + 1.0).min(max[a]);
            lo[a] = (p[a] - 1.0).max(0.0);
            let h = hi[a] - lo[a];
            if h > 0.0 {
                g[a] = (self.sample(hi) - self.sample(lo)) / h;
            }
        }
        g
    }
}

/// Borrowed view of a dense grid with precomputed strides.
#[derive(Clone, Copy)]
pub struct GridView<'a, T> {
    data: &'a [T],
    dims: [usize; 3],
    /// Index of the last grid point along each axis, as f32.
    max: Vec3,
    /// Stride to the +1 neighbour along each axis (0 for an axis of one point).
    step: [usize; 3],
    /// The last cell's lower corner along each axis (0 for an axis of one point).
    last_cell: UVec3,
}

impl<'a, T: Voxel> GridView<'a, T> {
    /// The 8 corner values of cell `c`, `v[i + 2j + 4k]`.
    #[inline]
    pub fn cell(&self, c: [usize; 3]) -> [f64; 8] {
        std::array::from_fn(|n| {
            self.data[(c[0] + (n & 1))
                + self.dims[0] * ((c[1] + ((n >> 1) & 1)) + self.dims[1] * (c[2] + (n >> 2)))]
                .to_f64()
        })
    }

    pub fn new(data: &'a [T], dims: [usize; 3]) -> Self {
        assert_eq!(
            data.len(),
            dims[0] * dims[1] * dims[2],
            "grid view of a mismatched slice"
        );
        let stride = [1, dims[0], dims[0] * dims[1]];
        let step = [0, 1, 2].map(|a| if dims[a] > 1 { stride[a] } else { 0 });
        let max = Vec3::new(
            (dims[0] - 1) as f32,
            (dims[1] - 1) as f32,
            (dims[2] - 1) as f32,
        );
        GridView {
            data,
            dims,
            max,
            step,
            last_cell: UVec3::from_array(dims.map(|n| n.saturating_sub(2) as u32)),
        }
    }

    #[inline(always)]
    pub fn at(&self, i: usize, j: usize, k: usize) -> f32 {
        self.data[i + self.dims[0] * (j + self.dims[1] * k)].to_f32()
    }

    /// The points of plane k, x fastest.
    #[inline]
    pub fn plane(&self, k: usize) -> &'a [T] {
        let n = self.dims[0] * self.dims[1];
        &self.data[n * k..][..n]
    }

    /// The points of row (j, k), x = 0 .. nx.
    #[inline]
    pub fn row(&self, j: usize, k: usize) -> &'a [T] {
        let nx = self.dims[0];
        &self.data[nx * (j + self.dims[1] * k)..][..nx]
    }

    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }
}

/// Nearest-neighbour sampling: the value of the closest grid point.
#[derive(Clone, Copy)]
pub struct Nearest<'a, T>(pub GridView<'a, T>);

/// Trilinear interpolation between the eight surrounding grid points.
#[derive(Clone, Copy)]
pub struct Trilinear<'a, T>(pub GridView<'a, T>);

/// Tricubic Catmull-Rom interpolation over the 4x4x4 surrounding grid points (border
/// points repeated): interpolating, C1, exact for quadratics; may overshoot at steps.
#[derive(Clone, Copy)]
pub struct Tricubic<'a, T>(pub GridView<'a, T>);

/// The [`Field`] methods every sampler over a [`GridView`] (its `.0`) shares.
macro_rules! dense_field_methods {
    () => {
        fn index_max(&self) -> Vec3 {
            self.0.max
        }

        fn grid_dims(&self) -> Option<[usize; 3]> {
            Some(self.0.dims)
        }

        fn cell(&self, c: [usize; 3]) -> [f64; 8] {
            self.0.cell(c)
        }
    };
}

impl<T: Voxel> Field for Nearest<'_, T> {
    dense_field_methods!();

    #[inline]
    fn sample(&self, p: Vec3) -> f32 {
        let g = &self.0;
        let q = nearest_point(g.max, p);
        g.at(q.x as usize, q.y as usize, q.z as usize)
    }
}

/// The grid point nearest to `p` in a grid whose largest index is `max` (`p` clamped into
/// it; NaN goes to 0).
#[inline(always)]
pub(crate) fn nearest_point(max: Vec3, p: Vec3) -> Vec3 {
    // Truncation is floor here: the position is >= 0.5.
    (p.clamp(Vec3::ZERO, max) + 0.5)
        .as_uvec3()
        .as_vec3()
        .min(max)
}

/// The lower corner of the trilinear cell at `p` and the fractions in it, in a grid whose
/// largest index is `max` and last cell `last_cell`: `p` clamped into the grid (NaN goes
/// to 0), and on the upper border the last cell with fraction 1.
#[inline(always)]
pub(crate) fn cell_at(max: Vec3, last_cell: UVec3, p: Vec3) -> (UVec3, Vec3) {
    let p = p.clamp(Vec3::ZERO, max);
    // Truncation is floor here (p >= 0). SAFETY: each coordinate is finite, >= 0 and at
    // most the grid's largest index (below 2^32), so the conversion is exact.
    let c = unsafe {
        UVec3::new(
            p.x.to_int_unchecked(),
            p.y.to_int_unchecked(),
            p.z.to_int_unchecked(),
        )
    }
    .min(last_cell);
    (c, p - c.as_vec3())
}

impl<T: Voxel> GridView<'_, T> {
    /// Trilinear interpolation at index position `p` of `v` of the per-point `points` (the
    /// voxels, or their gradients; one per grid point).
    #[inline(always)]
    fn trilinear<S, Q: Lerp>(&self, p: Vec3, points: &[S], v: impl Fn(&S) -> Q) -> Q {
        let (c, f) = cell_at(self.max, self.last_cell, p);
        let base = c.x as usize + self.dims[0] * (c.y as usize + self.dims[1] * c.z as usize);
        let [sx, sy, sz] = self.step;
        // The cell's far corner is a grid point (c <= last_cell; a step is 0 along an axis
        // of one point), so every corner's index is below the point count.
        assert!(points.len() == self.data.len() && base + sx + sy + sz < points.len());
        // SAFETY: o <= sx + sy + sz, checked just above.
        let v = |o: usize| v(unsafe { points.get_unchecked(base + o) });
        let x00 = Q::lerp(v(0), v(sx), f.x);
        let x10 = Q::lerp(v(sy), v(sy + sx), f.x);
        let x01 = Q::lerp(v(sz), v(sz + sx), f.x);
        let x11 = Q::lerp(v(sz + sy), v(sz + sy + sx), f.x);
        Q::lerp(Q::lerp(x00, x10, f.y), Q::lerp(x01, x11, f.y), f.z)
    }

    /// The index-space gradient at every grid point, by central differences (one-sided on
    /// the border, zero along an axis of one point): what [`Field::gradient`] gives there;
    /// with the point's value as `w`, so that one interpolation gives both.
    ///
    /// Built a z slab at a time by [`scoped_for_each`] (not a rayon loop: see there).
    pub fn point_gradients(&self) -> Vec<Vec4> {
        let [nx, ny, nz] = self.dims;
        let mut out = Vec::with_capacity(nx * ny * nz);
        let slabs = out.spare_capacity_mut()[..nx * ny * nz]
            .chunks_exact_mut(nx * ny)
            .enumerate();
        scoped_for_each(slabs, |(k, slab)| self.gradient_slab(k, slab));
        // SAFETY: the slabs cover the first nx ny nz points and each wrote all of its own.
        unsafe { out.set_len(nx * ny * nz) };
        out
    }

    /// Writes the gradients of z slab k to `slab` (nx ny points).
    fn gradient_slab(&self, k: usize, slab: &mut [std::mem::MaybeUninit<Vec4>]) {
        let [nx, ny, nz] = self.dims;
        let (km, kp, sz) = neighbours(k, nz);
        for (j, points) in slab.chunks_exact_mut(nx).enumerate() {
            let (jm, jp, sy) = neighbours(j, ny);
            GradientRows {
                row: self.row(j, k),
                y: (self.row(jm, k), self.row(jp, k), sy),
                z: (self.row(j, km), self.row(j, kp), sz),
            }
            .write(points);
        }
    }
}

/// `work(item)` for each of `items`, on scoped OS threads (as many as the current rayon
/// pool has, each taking the next item until none is left). Not a rayon loop: point
/// gradients and macrocells are built inside a `OnceLock` during a frame, and a rayon
/// thread waiting there for the rest of its own loop could take another frame from the
/// pool, whose wait for the same `OnceLock` would never end.
pub(crate) fn scoped_for_each<I>(items: I, work: impl Fn(I::Item) + Sync)
where
    I: ExactSizeIterator + Send,
    I::Item: Send,
{
    scoped_for_each_on(rayon::current_num_threads(), items, work)
}

/// [`scoped_for_each`] on at most `threads` threads (the caller's among them).
pub(crate) fn scoped_for_each_on<I>(threads: usize, items: I, work: impl Fn(I::Item) + Sync)
where
    I: ExactSizeIterator + Send,
    I::Item: Send,
{
    let n = items.len();
    let items = std::sync::Mutex::new(items);
    let run = || loop {
        let next = items.lock().unwrap_or_else(|e| e.into_inner()).next();
        let Some(item) = next else { break };
        work(item);
    };
    std::thread::scope(|scope| {
        for _ in 1..threads.min(n) {
            // A thread that cannot be started leaves its items to the others.
            let _ = std::thread::Builder::new().spawn_scoped(scope, run);
        }
        run();
    });
}

/// The neighbours of i along an axis of n points, and their distance (0: none).
#[inline(always)]
pub(crate) fn neighbours(i: usize, n: usize) -> (usize, usize, f32) {
    let (lo, hi) = (i.saturating_sub(1), (i + 1).min(n - 1));
    (lo, hi, (hi - lo) as f32)
}

/// The difference quotient of two neighbours `span` apart (0 without neighbours).
#[inline(always)]
fn difference<T: Voxel>(hi: T, lo: T, span: f32) -> f32 {
    if span > 0.0 {
        (hi.to_f32() - lo.to_f32()) / span
    } else {
        0.0
    }
}

/// A grid row and its neighbour rows along y and z (lower, upper, distance), for
/// [`GridView::point_gradients`].
struct GradientRows<'a, T> {
    row: &'a [T],
    y: (&'a [T], &'a [T], f32),
    z: (&'a [T], &'a [T], f32),
}

impl<T: Voxel> GradientRows<'_, T> {
    /// Writes the row's gradients and values to `points` (one per point of the row).
    #[inline(always)]
    fn write(&self, points: &mut [std::mem::MaybeUninit<Vec4>]) {
        let (row, (ym, yp, sy), (zm, zp, sz)) = (self.row, self.y, self.z);
        let nx = row.len();
        let at = |i: usize, gx: f32| {
            Vec4::new(
                gx,
                difference(yp[i], ym[i], sy),
                difference(zp[i], zm[i], sz),
                row[i].to_f32(),
            )
        };
        // The ends' one-sided x differences, and the interior's central ones.
        let (first, last) = (neighbours(0, nx), neighbours(nx - 1, nx));
        points[0].write(at(0, difference(row[first.1], row[first.0], first.2)));
        if nx > 1 {
            let gx = difference(row[last.1], row[last.0], last.2);
            points[nx - 1].write(at(nx - 1, gx));
        }
        for i in 1..nx.saturating_sub(1) {
            points[i].write(at(i, (row[i + 1].to_f32() - row[i - 1].to_f32()) / 2.0));
        }
    }
}

/// Linear interpolation, for [`GridView::trilinear`].
pub(crate) trait Lerp: Copy {
    fn lerp(a: Self, b: Self, t: f32) -> Self;
}

impl Lerp for f32 {
    #[inline(always)]
    fn lerp(a: f32, b: f32, t: f32) -> f32 {
        a + (b - a) * t
    }
}

impl Lerp for Vec4 {
    /// Per lane the same operations as `f32`'s (so the same bits).
    #[inline(always)]
    fn lerp(a: Vec4, b: Vec4, t: f32) -> Vec4 {
        a + (b - a) * t
    }
}

impl<T: Voxel> Field for Trilinear<'_, T> {
    dense_field_methods!();

    #[inline(always)]
    fn sample(&self, p: Vec3) -> f32 {
        self.0.trilinear(p, self.0.data, |x| x.to_f32())
    }

    fn lane_grid(&self) -> Option<avx2::LaneGrid<'_>> {
        self.0.lane_grid()
    }
}

/// Trilinear interpolation with precomputed gradients ([`GridView::point_gradients`]):
/// the gradient at `p` is the trilinear interpolation of the points' gradients (8 reads
/// instead of 6 trilinear samples), for shading and gradient opacity.
#[derive(Clone, Copy)]
pub struct TrilinearWithGradients<'a, T>(pub GridView<'a, T>, pub &'a [Vec4]);

impl<T: Voxel> Field for TrilinearWithGradients<'_, T> {
    dense_field_methods!();

    const GRADIENT_WITH_SAMPLE: bool = true;

    #[inline(always)]
    fn sample(&self, p: Vec3) -> f32 {
        self.0.trilinear(p, self.0.data, |x| x.to_f32())
    }

    #[inline]
    fn gradient(&self, p: Vec3) -> Vec3 {
        self.0.trilinear(p, self.1, |&g| g).truncate()
    }

    #[inline(always)]
    fn sample_with_gradient(&self, p: Vec3) -> (f32, Vec3) {
        let q = self.0.trilinear(p, self.1, |&g| g);
        (q.w, q.truncate())
    }

    fn lane_grid(&self) -> Option<avx2::LaneGrid<'_>> {
        self.0.lane_grid()
    }

    fn lane_gradients(&self) -> Option<&[Vec4]> {
        Some(self.1)
    }
}

impl<T: Voxel> Field for Tricubic<'_, T> {
    dense_field_methods!();

    #[inline]
    fn sample(&self, p: Vec3) -> f32 {
        let g = &self.0;
        tricubic_at(g.max, g.dims, p, |i, j, k| g.at(i, j, k))
    }
}

/// Catmull-Rom interpolation at `p` over a grid of `dims` points whose values `at`
/// returns (border points repeated); shared by the dense and sparse samplers so both give
/// identical results.
#[inline]
pub(crate) fn tricubic_at(
    max: Vec3,
    dims: [usize; 3],
    p: Vec3,
    at: impl Fn(usize, usize, usize) -> f32,
) -> f32 {
    let p = p.clamp(Vec3::ZERO, max);
    let c = p.floor();
    let f = p - c;
    let w = [catmull_rom(f.x), catmull_rom(f.y), catmull_rom(f.z)];
    let idx =
        |a: usize, o: i64| -> usize { (c[a] as i64 + o).clamp(0, dims[a] as i64 - 1) as usize };
    let mut sum = 0.0;
    for (kz, wz) in w[2].iter().enumerate() {
        let k = idx(2, kz as i64 - 1);
        let mut sy = 0.0;
        for (ky, wy) in w[1].iter().enumerate() {
            let j = idx(1, ky as i64 - 1);
            let mut sx = 0.0;
            for (kx, wx) in w[0].iter().enumerate() {
                sx += wx * at(idx(0, kx as i64 - 1), j, k);
            }
            sy += wy * sx;
        }
        sum += wz * sy;
    }
    sum
}

/// Catmull-Rom weights of the points at offsets -1, 0, 1, 2 for a fraction `t`.
#[inline(always)]
fn catmull_rom(t: f32) -> [f32; 4] {
    let (t2, t3) = (t * t, t * t * t);
    [
        0.5 * (-t3 + 2.0 * t2 - t),
        0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
        0.5 * (-3.0 * t3 + 4.0 * t2 + t),
        0.5 * (t3 - t2),
    ]
}

/// Runs `$body` with `$g` bound to a [`GridView`] of the volume's own voxel type.
#[macro_export]
macro_rules! with_grid {
    ($volume:expr, $g:ident => $body:expr) => {{
        let dims = $volume.geometry.dims;
        $crate::with_voxels!(&$volume.data, v => {
            let $g = $crate::volume::grid::GridView::new(v.as_slice(), dims);
            $body
        })
    }};
}

impl Volume {
    /// Trilinear value at a continuous index position (slow path for tools and tests; the
    /// renderer uses the monomorphised samplers directly).
    pub fn sample_trilinear(&self, p: Vec3) -> f32 {
        with_grid!(self, g => Trilinear(g).sample(p))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp_grid() -> (Vec<f32>, [usize; 3]) {
        let dims = [4, 3, 5];
        let mut v = Vec::new();
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    v.push(1.0 + 2.0 * i as f32 - 3.0 * j as f32 + 0.5 * k as f32);
                }
            }
        }
        (v, dims)
    }

    /// Positions outside the grid, infinite or NaN are clamped to it (NaN to 0) before the
    /// unchecked corner conversion and reads; grids of one point along an axis too.
    #[test]
    fn trilinear_clamps_every_position_into_the_grid() {
        let (v, dims) = ramp_grid();
        let t = Trilinear(GridView::new(&v, dims));
        let at = |x: f32, y: f32, z: f32| t.sample(Vec3::new(x, y, z));
        assert_eq!(at(f32::NAN, 1e30, -1e30), at(0.0, 2.0, 0.0));
        assert_eq!(
            at(f32::INFINITY, f32::NEG_INFINITY, f32::NAN),
            at(3.0, 0.0, 0.0)
        );
        assert_eq!(at(-0.5, 7.0, 4.0000005), at(0.0, 2.0, 4.0));
        assert_eq!(at(3.0, 2.0, 4.0), 1.0 + 6.0 - 6.0 + 2.0);
        let line = [1.0f32, 3.0, 7.0];
        let t = Trilinear(GridView::new(&line, [1, 3, 1]));
        assert_eq!(t.sample(Vec3::new(5.0, 1.5, f32::NAN)), 5.0);
        assert_eq!(t.sample(Vec3::new(0.0, 9.0, 0.0)), 7.0);
    }

    #[test]
    fn trilinear_reproduces_a_linear_field_exactly() {
        let (v, dims) = ramp_grid();
        let t = Trilinear(GridView::new(&v, dims));
        for p in [
            Vec3::new(0.25, 1.5, 3.75),
            Vec3::new(3.0, 2.0, 4.0),
            Vec3::ZERO,
            Vec3::new(2.9, 0.1, 0.5),
        ] {
            let want = 1.0 + 2.0 * p.x - 3.0 * p.y + 0.5 * p.z;
            assert!(
                (t.sample(p) - want).abs() < 1e-5,
                "{p}: {} vs {want}",
                t.sample(p)
            );
        }
        // Clamped outside the grid.
        assert_eq!(t.sample(Vec3::new(-1.0, 0.0, 0.0)), 1.0);
    }

    #[test]
    fn gradients_of_a_linear_field_are_its_slope_everywhere() {
        let (v, dims) = ramp_grid();
        let t = Trilinear(GridView::new(&v, dims));
        for p in [
            Vec3::new(1.5, 1.0, 2.0),
            Vec3::ZERO,
            Vec3::new(3.0, 2.0, 4.0),
            Vec3::new(0.3, 1.7, 3.9),
        ] {
            // Exact up to f32 rounding of the two samples.
            let g = t.gradient(p);
            assert!(
                (g - Vec3::new(2.0, -3.0, 0.5)).abs().max_element() < 1e-6,
                "at {p}: {g}"
            );
        }
    }

    #[test]
    fn precomputed_gradients_are_the_per_point_differences() {
        // Axes of one, two and several points; a NaN and an infinity among the values.
        for dims in [[6, 1, 3], [1, 5, 2], [2, 2, 2], [7, 4, 5], [1, 1, 1]] {
            let n = dims.iter().product::<usize>();
            let v: Vec<f32> = (0..n)
                .map(|i| match i % 17 {
                    5 => f32::NAN,
                    11 => f32::INFINITY,
                    r => (r as f32 * 0.37).sin() * 3.0,
                })
                .collect();
            let g = GridView::new(&v, dims);
            let grads = g.point_gradients();
            let mut want = Vec::new();
            for k in 0..dims[2] {
                for j in 0..dims[1] {
                    for i in 0..dims[0] {
                        let p = [i, j, k];
                        let mut d = [0f32; 3];
                        for a in 0..3 {
                            let (lo, hi) = (p[a].saturating_sub(1), (p[a] + 1).min(dims[a] - 1));
                            if hi > lo {
                                let at = |x: usize| {
                                    let mut q = p;
                                    q[a] = x;
                                    g.at(q[0], q[1], q[2])
                                };
                                d[a] = (at(hi) - at(lo)) / (hi - lo) as f32;
                            }
                        }
                        want.push([d[0], d[1], d[2], g.at(i, j, k)]);
                    }
                }
            }
            let bits = |x: &[[f32; 4]]| -> Vec<[u32; 4]> {
                x.iter().map(|q| q.map(f32::to_bits)).collect()
            };
            let got: Vec<[f32; 4]> = grads.iter().map(|q| q.to_array()).collect();
            assert_eq!(bits(&got), bits(&want), "{dims:?}");
        }
    }

    #[test]
    fn precomputed_gradients_match_central_differences() {
        // Linear field: the slope everywhere.
        let (v, dims) = ramp_grid();
        let g = GridView::new(&v, dims);
        let grads = g.point_gradients();
        let t = TrilinearWithGradients(g, &grads);
        for p in [
            Vec3::new(0.3, 1.7, 3.9),
            Vec3::ZERO,
            Vec3::new(3.0, 2.0, 4.0),
        ] {
            assert!(
                (t.gradient(p) - Vec3::new(2.0, -3.0, 0.5))
                    .abs()
                    .max_element()
                    < 1e-6
            );
            assert_eq!(t.sample(p), Trilinear(g).sample(p));
            // Interpolated together, the value and the gradient are the same bits.
            let (value, gradient) = t.sample_with_gradient(p);
            assert_eq!(value.to_bits(), t.sample(p).to_bits());
            assert_eq!(gradient, t.gradient(p));
        }
        // A curved field: at grid points, the on-the-fly gradient (border included; up to
        // the rounding of a trilinear sample with fraction 1 on the upper border).
        let dims = [5, 4, 3];
        let w: Vec<f32> = (0..60)
            .map(|n| {
                let (i, j, k) = ((n % 5) as f32, ((n / 5) % 4) as f32, (n / 20) as f32);
                i * i * 0.5 - j * k + (0.7 * i).sin()
            })
            .collect();
        let g = GridView::new(&w, dims);
        let grads = g.point_gradients();
        for k in 0..3 {
            for j in 0..4 {
                for i in 0..5 {
                    let p = Vec3::new(i as f32, j as f32, k as f32);
                    let want = Trilinear(g).gradient(p);
                    let got = TrilinearWithGradients(g, &grads).gradient(p);
                    assert!((got - want).abs().max_element() <= 1e-6 * want.abs().max_element());
                }
            }
        }
    }

    #[test]
    fn tricubic_interpolates_and_is_exact_on_quadratics() {
        let dims = [6, 6, 6];
        let f = |x: f32, y: f32, z: f32| 0.5 * x * x - y * z + 2.0 * z + 1.0;
        let mut v = Vec::new();
        for k in 0..6 {
            for j in 0..6 {
                for i in 0..6 {
                    v.push(f(i as f32, j as f32, k as f32));
                }
            }
        }
        let c = Tricubic(GridView::new(&v, dims));
        assert_eq!(c.sample(Vec3::new(2.0, 3.0, 1.0)), f(2.0, 3.0, 1.0));
        // Away from the border the full stencil is available.
        let p = Vec3::new(2.25, 2.5, 2.75);
        assert!(
            (c.sample(p) - f(p.x, p.y, p.z)).abs() < 1e-4,
            "{} vs {}",
            c.sample(p),
            f(p.x, p.y, p.z)
        );
        let w = catmull_rom(0.3);
        assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn nearest_picks_the_closest_point() {
        let (v, dims) = ramp_grid();
        let n = Nearest(GridView::new(&v, dims));
        assert_eq!(n.sample(Vec3::new(1.4, 0.6, 2.51)), 1.0 + 2.0 - 3.0 + 1.5);
        assert_eq!(n.sample(Vec3::new(10.0, 10.0, 10.0)), 1.0 + 6.0 - 6.0 + 2.0);
    }

    #[test]
    fn single_point_axes_are_constant() {
        let v = [1u8, 3, 5];
        let t = Trilinear(GridView::new(&v, [1, 1, 3]));
        assert_eq!(t.sample(Vec3::new(0.0, 0.0, 1.5)), 4.0);
        assert_eq!(t.sample(Vec3::new(0.7, 0.3, 2.0)), 5.0);
    }
}
