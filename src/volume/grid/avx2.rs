//! Trilinear sampling of f32 and 8- and 16-bit integer grids at [`LANES`] positions along a
//! ray with AVX2 (one gather per x pair of corners), bit-identical to
//! [`GridView::trilinear`]: per lane the same IEEE operations in the same order (no fused
//! multiply-add), so frames do not depend on the CPU. [`crate::render::kernel`] builds on it.

use super::GridView;
use crate::simd::LANES;
use crate::volume::{ScalarType, Voxel};
#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// `[f(a[0]), f(a[1]), f(a[2])]`, always inlined: the vector kernels' per-channel work.
/// `array::map` and `array::from_fn` are library functions the compiler may leave out of
/// line, and then compiled without AVX2, calling the vector closure once per channel.
#[inline(always)]
pub fn each3<T, U>(a: [T; 3], mut f: impl FnMut(T) -> U) -> [U; 3] {
    let [x, y, z] = a;
    [f(x), f(y), f(z)]
}

/// A trilinear grid of a voxel type whose x pair of corner values is one gather: f32 (8
/// bytes), and 8- and 16-bit integers (4 bytes, converted exactly).
#[derive(Clone, Copy)]
pub enum LaneGrid<'a> {
    F32(GridView<'a, f32>),
    U8(GridView<'a, u8>),
    I8(GridView<'a, i8>),
    U16(GridView<'a, u16>),
    I16(GridView<'a, i16>),
}

/// `$body` with `$g` bound to the [`GridView`] that `$grid` (a `&LaneGrid`) holds, one
/// copy of it per voxel type.
macro_rules! with_grid {
    ($grid:expr, $g:ident => $body:expr) => {
        match $grid {
            $crate::volume::grid::avx2::LaneGrid::F32($g) => $body,
            $crate::volume::grid::avx2::LaneGrid::U8($g) => $body,
            $crate::volume::grid::avx2::LaneGrid::I8($g) => $body,
            $crate::volume::grid::avx2::LaneGrid::U16($g) => $body,
            $crate::volume::grid::avx2::LaneGrid::I16($g) => $body,
        }
    };
}
pub(crate) use with_grid;

impl LaneGrid<'_> {
    /// The number of grid points.
    pub fn points(&self) -> usize {
        with_grid!(self, g => g.data.len())
    }
}

/// Whether a grid of `dims` fits the lanes: x neighbours are adjacent (so a cell's x pair
/// is one read), and every corner index (at most the last cell's far corner, which is in
/// the grid), every product on the way to it and the 8-bit reads' end check (a few past
/// it) fit an i32.
pub fn lane_layout(dims: [usize; 3]) -> bool {
    let len: usize = dims.iter().product();
    let stride = [1, dims[0], dims[0] * dims[1]];
    let [sx, sy, sz] = [0, 1, 2].map(|a| if dims[a] > 1 { stride[a] } else { 0 });
    let c = dims.map(|n| n.saturating_sub(2));
    let far = c[0] + dims[0] * (c[1] + dims[1] * c[2]);
    sx == 1 && far + sx + sy + sz < len && len <= i32::MAX as usize - 8
}

/// Whether voxels of type `t` have a [`LaneGrid`]: their x pair of corners is one gather.
pub fn lane_type(t: ScalarType) -> bool {
    matches!(
        t,
        ScalarType::F32 | ScalarType::U8 | ScalarType::I8 | ScalarType::U16 | ScalarType::I16
    )
}

impl<'a, T: Voxel> GridView<'a, T> {
    /// This view as a [`LaneGrid`], when the voxel type has one ([`lane_type`]) and the
    /// grid fits the lanes ([`lane_layout`]).
    pub(crate) fn lane_grid(&self) -> Option<LaneGrid<'a>> {
        if !(lane_type(T::TYPE) && lane_layout(self.dims)) {
            return None;
        }
        self.cast::<f32>()
            .map(LaneGrid::F32)
            .or_else(|| self.cast::<u8>().map(LaneGrid::U8))
            .or_else(|| self.cast::<i8>().map(LaneGrid::I8))
            .or_else(|| self.cast::<u16>().map(LaneGrid::U16))
            .or_else(|| self.cast::<i16>().map(LaneGrid::I16))
    }

    /// This view as one of `U` voxels, when `T` is `U`.
    fn cast<U: Voxel>(&self) -> Option<GridView<'a, U>> {
        (std::any::TypeId::of::<T>() == std::any::TypeId::of::<U>()).then(|| {
            // SAFETY: T is U, so the slice is one of U.
            let data = unsafe {
                std::slice::from_raw_parts(self.data.as_ptr().cast::<U>(), self.data.len())
            };
            GridView {
                data,
                dims: self.dims,
                max: self.max,
                step: self.step,
                last_cell: self.last_cell,
            }
        })
    }
}

/// The positions `(o + d t).as_vec3()` of the ray distances in `ts` (in f64, product then
/// sum, rounded to f32), one vector per axis, as the scalar path computes them.
///
/// # Safety
/// The CPU has AVX2 ([`available`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn positions(o: glam::DVec3, d: glam::DVec3, ts: &[f64; LANES]) -> [__m256; 3] {
    // SAFETY: `ts` holds 8 f64.
    let (t_lo, t_hi) = unsafe {
        (
            _mm256_loadu_pd(ts.as_ptr()),
            _mm256_loadu_pd(ts.as_ptr().add(4)),
        )
    };
    let axis = |o: f64, d: f64| {
        let (o, d) = (_mm256_set1_pd(o), _mm256_set1_pd(d));
        let lo = _mm256_cvtpd_ps(_mm256_add_pd(o, _mm256_mul_pd(d, t_lo)));
        let hi = _mm256_cvtpd_ps(_mm256_add_pd(o, _mm256_mul_pd(d, t_hi)));
        _mm256_set_m128(hi, lo)
    };
    [axis(o.x, d.x), axis(o.y, d.y), axis(o.z, d.z)]
}

/// The cells of [`LANES`] index positions in a grid: per lane the index of the cell's lower
/// corner and the position's fraction in it along each axis, as [`GridView::trilinear`]
/// finds them.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub struct Cells {
    base: __m256i,
    f: [__m256; 3],
    /// The grid's y and z steps between points.
    steps: [usize; 2],
}

/// The [`Cells`] of `g` at the index positions of the ray distances `ts` ([`positions`]).
///
/// # Safety
/// The CPU has AVX2 ([`available`]) and `g` is a [`LaneGrid`]'s.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn cells<T: Voxel>(
    g: &GridView<T>,
    o: glam::DVec3,
    d: glam::DVec3,
    ts: &[f64; LANES],
) -> Cells {
    // SAFETY: the caller's contract.
    let [px, py, pz] = unsafe { positions(o, d, ts) };
    // Clamped like `Vec3::clamp(ZERO, max)`: max(p, 0) gives 0 for NaN (the second
    // operand), then min(p, max).
    let clamp = |p: __m256, max: f32| {
        _mm256_min_ps(_mm256_max_ps(p, _mm256_setzero_ps()), _mm256_set1_ps(max))
    };
    let (px, py, pz) = (clamp(px, g.max.x), clamp(py, g.max.y), clamp(pz, g.max.z));
    // The cell's lower corner (truncation; p >= 0) capped at the last cell, and the fraction.
    let corner = |p: __m256, last: u32| {
        _mm256_min_epi32(_mm256_cvttps_epi32(p), _mm256_set1_epi32(last as i32))
    };
    let (cx, cy, cz) = (
        corner(px, g.last_cell.x),
        corner(py, g.last_cell.y),
        corner(pz, g.last_cell.z),
    );
    let fx = _mm256_sub_ps(px, _mm256_cvtepi32_ps(cx));
    let fy = _mm256_sub_ps(py, _mm256_cvtepi32_ps(cy));
    let fz = _mm256_sub_ps(pz, _mm256_cvtepi32_ps(cz));
    let (nx, ny) = (
        _mm256_set1_epi32(g.dims[0] as i32),
        _mm256_set1_epi32(g.dims[1] as i32),
    );
    let base = _mm256_add_epi32(
        cx,
        _mm256_mullo_epi32(nx, _mm256_add_epi32(cy, _mm256_mullo_epi32(ny, cz))),
    );
    Cells {
        base,
        f: [fx, fy, fz],
        steps: [g.step[1], g.step[2]],
    }
}

/// The trilinear samples of `g` in `cells`, as [`GridView::trilinear`] gives them; None
/// where a 4-byte read of an 8-bit grid's x pair would pass the slice's end (at the grid's
/// last points: the scalar path takes those).
///
/// # Safety
/// The CPU has AVX2 ([`available`]), `g` is a [`LaneGrid`]'s and `cells` are `g`'s.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn values<T: Voxel>(g: &GridView<T>, cells: &Cells) -> Option<__m256> {
    let Cells {
        base,
        f: [fx, fy, fz],
        ..
    } = *cells;
    let [_, sy, sz] = g.step.map(|s| s as i32);
    if matches!(T::TYPE, ScalarType::U8 | ScalarType::I8) {
        // The largest pair start is base + sy + sz; its 4-byte read ends 3 bytes later.
        let last = _mm256_add_epi32(base, _mm256_set1_epi32(sy + sz + 3));
        let end = _mm256_set1_epi32(g.data.len() as i32);
        if _mm256_movemask_epi8(_mm256_cmpgt_epi32(end, last)) != -1 {
            return None;
        }
    }
    let ptr = g.data.as_ptr();
    // The x pair (v(o), v(o + 1)) of each lane's corner o, as f32 (exactly: the integers
    // have at most 16 bits), in lane order.
    // SAFETY: base + o + 1 <= the last cell's far corner, in the slice (`lane_grid`), and
    // 8-bit reads end in it (checked above).
    let pair = |o: i32| unsafe {
        let at = _mm256_add_epi32(base, _mm256_set1_epi32(o));
        let f = _mm256_cvtepi32_ps;
        match T::TYPE {
            ScalarType::U8 => {
                let w = _mm256_i32gather_epi32::<1>(ptr.cast(), at);
                let byte = _mm256_set1_epi32(0xff);
                let second = _mm256_srli_epi32::<8>(w);
                (
                    f(_mm256_and_si256(w, byte)),
                    f(_mm256_and_si256(second, byte)),
                )
            }
            ScalarType::I8 => {
                let w = _mm256_i32gather_epi32::<1>(ptr.cast(), at);
                let first = _mm256_srai_epi32::<24>(_mm256_slli_epi32::<24>(w));
                (
                    f(first),
                    f(_mm256_srai_epi32::<24>(_mm256_slli_epi32::<16>(w))),
                )
            }
            ScalarType::U16 => {
                let w = _mm256_i32gather_epi32::<2>(ptr.cast(), at);
                let first = _mm256_and_si256(w, _mm256_set1_epi32(0xffff));
                (f(first), f(_mm256_srli_epi32::<16>(w)))
            }
            ScalarType::I16 => {
                let w = _mm256_i32gather_epi32::<2>(ptr.cast(), at);
                let first = _mm256_srai_epi32::<16>(_mm256_slli_epi32::<16>(w));
                (f(first), f(_mm256_srai_epi32::<16>(w)))
            }
            _ => {
                // f32: one 8-byte gather per four lanes, split into first and second values.
                let ptr = ptr.cast::<i64>();
                let lo = _mm256_i32gather_epi64::<4>(ptr, _mm256_castsi256_si128(at));
                let hi = _mm256_i32gather_epi64::<4>(ptr, _mm256_extracti128_si256::<1>(at));
                let (lo, hi) = (_mm256_castsi256_ps(lo), _mm256_castsi256_ps(hi));
                let order = |x: __m256| {
                    _mm256_castpd_ps(_mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_castps_pd(x)))
                };
                (
                    order(_mm256_shuffle_ps::<0b10_00_10_00>(lo, hi)),
                    order(_mm256_shuffle_ps::<0b11_01_11_01>(lo, hi)),
                )
            }
        }
    };
    let x = |o: i32| {
        let (a, b) = pair(o);
        lerp(a, b, fx)
    };
    let (x00, x10, x01, x11) = (x(0), x(sy), x(sz), x(sz + sy));
    Some(lerp(lerp(x00, x10, fy), lerp(x01, x11, fy), fz))
}

/// `a + (b - a) t`, as [`super::Lerp`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn lerp(a: __m256, b: __m256, t: __m256) -> __m256 {
    _mm256_add_ps(a, _mm256_mul_ps(_mm256_sub_ps(b, a), t))
}

/// The trilinear interpolation of the grid points' `points` (one `Vec4` per point, such as
/// [`GridView::point_gradients`]) in the lanes of `lanes` (bit j for lane j; the others are
/// 0), one vector per channel, with per lane the operations of [`GridView::trilinear`] on
/// `Vec4`; two lanes at a time (one per half of a register).
///
/// # Safety
/// The CPU has AVX2 ([`available`]), `cells` are a [`LaneGrid`]'s and `points` has one
/// entry per point of that grid.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn point_values(points: &[glam::Vec4], cells: &Cells, lanes: u32) -> [__m256; 4] {
    let [sy, sz] = cells.steps;
    let mut base = [0i32; LANES];
    // SAFETY: 8 i32.
    unsafe { _mm256_storeu_si256(base.as_mut_ptr().cast(), cells.base) };
    let ptr = points.as_ptr().cast::<f32>();
    let zero = _mm256_setzero_ps();
    // Per pair of lanes (j, j + 1): [lane j's Vec4 | lane j + 1's].
    let pair = |j: usize| {
        if lanes >> j & 0b11 == 0 {
            return zero;
        }
        // Each lane's fraction along an axis, in its half.
        let idx = _mm256_setr_epi32(
            j as i32,
            j as i32,
            j as i32,
            j as i32,
            1 + j as i32,
            1 + j as i32,
            1 + j as i32,
            1 + j as i32,
        );
        let [fx, fy, fz] = each3(cells.f, |f| _mm256_permutevar8x32_ps(f, idx));
        // The x pair of corner o: both lanes' (v(o), v(o + 1)), one 32-byte read each.
        // SAFETY: base + o + 1 <= the last cell's far corner, a point of the grid.
        let x = |o: usize| unsafe {
            let a = _mm256_loadu_ps(ptr.add(4 * (base[j] as usize + o)));
            let b = _mm256_loadu_ps(ptr.add(4 * (base[j + 1] as usize + o)));
            lerp(
                _mm256_permute2f128_ps::<0x20>(a, b),
                _mm256_permute2f128_ps::<0x31>(a, b),
                fx,
            )
        };
        let (x00, x10, x01, x11) = (x(0), x(sy), x(sz), x(sz + sy));
        lerp(lerp(x00, x10, fy), lerp(x01, x11, fy), fz)
    };
    let (p01, p23, p45, p67) = (pair(0), pair(2), pair(4), pair(6));
    // To one vector per channel: [x0 x2 y0 y2 | x1 x3 y1 y3] and so on, then lane order.
    let (a, b) = (_mm256_unpacklo_ps(p01, p23), _mm256_unpackhi_ps(p01, p23));
    let (c, d) = (_mm256_unpacklo_ps(p45, p67), _mm256_unpackhi_ps(p45, p67));
    let order = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
    let lanes = |v: __m256| _mm256_permutevar8x32_ps(v, order);
    [
        lanes(_mm256_shuffle_ps::<0b01_00_01_00>(a, c)),
        lanes(_mm256_shuffle_ps::<0b11_10_11_10>(a, c)),
        lanes(_mm256_shuffle_ps::<0b01_00_01_00>(b, d)),
        lanes(_mm256_shuffle_ps::<0b11_10_11_10>(b, d)),
    ]
}
