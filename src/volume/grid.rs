//! Sampling a dense grid in continuous index space: nearest and trilinear, generic over the
//! voxel type so each scalar type gets its own monomorphised kernel.
//!
//! Positions outside `[0, dims-1]` are clamped to the border (the renderer only asks inside).
//! An axis with a single grid point is constant along that axis.

use super::{Volume, Voxel};
use glam::Vec3;

/// A scalar field the renderer can sample at continuous index positions.
pub trait Field: Sync {
    fn sample(&self, p: Vec3) -> f32;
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
}

impl<'a, T: Voxel> GridView<'a, T> {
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
        }
    }

    #[inline(always)]
    pub fn at(&self, i: usize, j: usize, k: usize) -> f32 {
        self.data[i + self.dims[0] * (j + self.dims[1] * k)].to_f32()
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

impl<T: Voxel> Field for Nearest<'_, T> {
    #[inline]
    fn sample(&self, p: Vec3) -> f32 {
        let g = &self.0;
        let q = (p.clamp(Vec3::ZERO, g.max) + 0.5).floor().min(g.max);
        g.at(q.x as usize, q.y as usize, q.z as usize)
    }
}

impl<T: Voxel> Field for Trilinear<'_, T> {
    #[inline]
    fn sample(&self, p: Vec3) -> f32 {
        let g = &self.0;
        let p = p.clamp(Vec3::ZERO, g.max);
        // The cell's lower corner; on the upper border, the last cell with fraction 1.
        let c = p.floor().min((g.max - 1.0).max(Vec3::ZERO));
        let f = p - c;
        let base = c.x as usize + g.dims[0] * (c.y as usize + g.dims[1] * c.z as usize);
        let [sx, sy, sz] = g.step;
        let d = g.data;
        let v = |o: usize| d[base + o].to_f32();
        let x00 = lerp(v(0), v(sx), f.x);
        let x10 = lerp(v(sy), v(sy + sx), f.x);
        let x01 = lerp(v(sz), v(sz + sx), f.x);
        let x11 = lerp(v(sz + sy), v(sz + sy + sx), f.x);
        lerp(lerp(x00, x10, f.y), lerp(x01, x11, f.y), f.z)
    }
}

#[inline(always)]
fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + (b - a) * t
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
