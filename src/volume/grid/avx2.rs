//! Trilinear sampling of an f32 grid at [`LANES`] positions along a ray with AVX2 (gathers
//! for the corners), bit-identical to [`GridView::trilinear`]: per lane the same IEEE
//! operations in the same order (no fused multiply-add), so frames do not depend on the
//! CPU. [`crate::lanes`] builds on it.

use super::GridView;
use crate::integrate::LANES;

/// Whether this CPU runs the AVX2 kernels (detected once; cached by the standard library).
#[inline(always)]
pub fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

impl GridView<'_, f32> {
    /// Whether [`values`] may read this grid: x neighbours are adjacent (so a cell's x pair
    /// is one 8-byte read), and every corner index (at most the last cell's far corner,
    /// which is in the slice) and every product on the way to it fit an i32.
    pub(crate) fn fits_lanes(&self) -> bool {
        let [sx, sy, sz] = self.step;
        let c = self.last_cell;
        let far = c.x as usize + self.dims[0] * (c.y as usize + self.dims[1] * c.z as usize);
        sx == 1 && far + sx + sy + sz < self.data.len() && self.data.len() <= i32::MAX as usize
    }
}

/// The trilinear samples of `g` at the index positions `(o + d t).as_vec3()` of the ray
/// distances in `ts` (in f64, then rounded to f32), as [`GridView::trilinear`] gives them.
///
/// # Safety
/// The CPU has AVX2 ([`available`]) and [`GridView::fits_lanes`] holds.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn values(
    g: &GridView<f32>,
    o: glam::DVec3,
    d: glam::DVec3,
    ts: &[f64; LANES],
) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    // SAFETY: `ts` holds 8 f64.
    let (t_lo, t_hi) = unsafe {
        (
            _mm256_loadu_pd(ts.as_ptr()),
            _mm256_loadu_pd(ts.as_ptr().add(4)),
        )
    };
    // One axis of the positions: o + d t in f64 (product, then sum), rounded to f32, then
    // clamped like `Vec3::clamp(ZERO, max)`: max(p, 0) gives 0 for NaN (the second
    // operand), then min(p, max).
    let axis = |o: f64, d: f64, max: f32| {
        let (o, d) = (_mm256_set1_pd(o), _mm256_set1_pd(d));
        let lo = _mm256_cvtpd_ps(_mm256_add_pd(o, _mm256_mul_pd(d, t_lo)));
        let hi = _mm256_cvtpd_ps(_mm256_add_pd(o, _mm256_mul_pd(d, t_hi)));
        let p = _mm256_set_m128(hi, lo);
        _mm256_min_ps(_mm256_max_ps(p, _mm256_setzero_ps()), _mm256_set1_ps(max))
    };
    let (px, py, pz) = (
        axis(o.x, d.x, g.max.x),
        axis(o.y, d.y, g.max.y),
        axis(o.z, d.z, g.max.z),
    );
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
    let ptr = g.data.as_ptr().cast::<i64>();
    let [_, sy, sz] = g.step.map(|s| s as i32);
    // The x pair (v(o), v(o + 1)) of each lane's corner o: one 8-byte gather per four
    // lanes, then split into the pairs' first and second values in lane order.
    // SAFETY: base + o + 1 <= the last cell's far corner, in the slice (`fits_lanes`).
    let pair = |o: i32| unsafe {
        let at = _mm256_add_epi32(base, _mm256_set1_epi32(o));
        let lo = _mm256_castsi256_ps(_mm256_i32gather_epi64::<4>(ptr, _mm256_castsi256_si128(at)));
        let hi = _mm256_castsi256_ps(_mm256_i32gather_epi64::<4>(
            ptr,
            _mm256_extracti128_si256::<1>(at),
        ));
        let order = |x: __m256| {
            _mm256_castpd_ps(_mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_castps_pd(x)))
        };
        (
            order(_mm256_shuffle_ps::<0b10_00_10_00>(lo, hi)),
            order(_mm256_shuffle_ps::<0b11_01_11_01>(lo, hi)),
        )
    };
    let lerp =
        |a: __m256, b: __m256, t: __m256| _mm256_add_ps(a, _mm256_mul_ps(_mm256_sub_ps(b, a), t));
    let x = |o: i32| {
        let (a, b) = pair(o);
        lerp(a, b, fx)
    };
    let (x00, x10, x01, x11) = (x(0), x(sy), x(sz), x(sz + sy));
    lerp(lerp(x00, x10, fy), lerp(x01, x11, fy), fz)
}
