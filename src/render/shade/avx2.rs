//! [`RayShading::shade`] of [`LANES`] samples of a ray at once with AVX2: per lane the same
//! IEEE operations in the same order as the scalar code (no fused multiply-add, `powi`'s
//! squaring order), so shaded frames do not depend on the CPU. [`crate::render::kernel`] calls it.

use super::{Light, RayShading};
use crate::render::shade::ShadingModel;
use crate::simd::LANES;
use crate::volume::grid::avx2::each3;
use std::arch::x86_64::*;

/// Three channels of eight lanes.
pub type V3 = [__m256; 3];

impl RayShading<'_> {
    /// [`Self::shade`] of eight samples: base colour, world gradient and world position, one
    /// vector per channel.
    ///
    /// # Safety
    /// The CPU has AVX2.
    #[target_feature(enable = "avx2")]
    pub unsafe fn shade_lanes(&self, color: V3, g: V3, x: V3) -> V3 {
        let splat = |v: glam::Vec3| -> V3 { each3(v.to_array(), |c| _mm256_set1_ps(c)) };
        let m = self.shading;
        let len = _mm256_sqrt_ps(dot(g, g));
        // `len > 1e-20 && len.is_finite()` (len is >= 0 or NaN).
        let lit = _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_GT_OQ>(len, _mm256_set1_ps(1e-20)),
            _mm256_cmp_ps::<_CMP_LT_OQ>(len, _mm256_set1_ps(f32::INFINITY)),
        );
        let n = each3(g, |c| _mm256_div_ps(neg(c), len));
        let zero = _mm256_setzero_ps();
        let (mut diffuse, mut specular) = ([zero; 3], [zero; 3]);
        let to_eye = splat(self.to_eye);
        for (light, half) in self.lights.iter().zip(&self.halves) {
            // `Light::toward(x, false)`.
            let (l, radiance) = match *light {
                Light::Directional {
                    direction,
                    radiance,
                } => (splat(-direction), splat(radiance)),
                Light::Point { position, radiance } => {
                    let p = splat(position);
                    let d: V3 = each3([0, 1, 2], |c| _mm256_sub_ps(p[c], x[c]));
                    let r = _mm256_sqrt_ps(_mm256_max_ps(dot(d, d), _mm256_set1_ps(1e-30)));
                    (each3(d, |c| _mm256_div_ps(c, r)), splat(radiance))
                }
            };
            let mut ndl = dot(n, l);
            let mut spec = match (m.model, half) {
                (ShadingModel::BlinnPhong, Some(h)) => dot(n, splat(*h)),
                (ShadingModel::BlinnPhong, None) => dot(n, half_vector(l, to_eye)),
                (ShadingModel::Phong, _) => {
                    let k = _mm256_mul_ps(_mm256_set1_ps(2.0), ndl);
                    let r = each3([0, 1, 2], |c| _mm256_sub_ps(_mm256_mul_ps(k, n[c]), l[c]));
                    dot(r, to_eye)
                }
            };
            if m.two_sided {
                (ndl, spec) = (abs(ndl), abs(spec));
            }
            // `diffuse += radiance * ndl.max(0.0)` (NaN -> 0 as `f32::max`).
            let facing = _mm256_max_ps(ndl, zero);
            for c in 0..3 {
                let sum = _mm256_add_ps(diffuse[c], _mm256_mul_ps(radiance[c], facing));
                diffuse[c] = _mm256_blendv_ps(diffuse[c], sum, lit);
            }
            let glossy = _mm256_and_ps(
                lit,
                _mm256_and_ps(
                    _mm256_cmp_ps::<_CMP_GT_OQ>(ndl, zero),
                    _mm256_cmp_ps::<_CMP_GT_OQ>(spec, zero),
                ),
            );
            if _mm256_movemask_ps(glossy) == 0 {
                continue;
            }
            let p = power(spec, m.specular_power, glossy);
            for c in 0..3 {
                let sum = _mm256_add_ps(specular[c], _mm256_mul_ps(radiance[c], p));
                specular[c] = _mm256_blendv_ps(specular[c], sum, glossy);
            }
        }
        // `color * (ambient + diffuse_k * diffuse) + specular_k * specular`.
        let (ka, kd, ks) = (
            _mm256_set1_ps(m.ambient),
            _mm256_set1_ps(m.diffuse),
            _mm256_set1_ps(m.specular),
        );
        each3([0, 1, 2], |c| {
            let lit = _mm256_add_ps(ka, _mm256_mul_ps(kd, diffuse[c]));
            _mm256_add_ps(_mm256_mul_ps(color[c], lit), _mm256_mul_ps(ks, specular[c]))
        })
    }
}

/// `a.dot(b)` as glam's `Vec3::dot`: `(x x' + y y') + z z'`.
#[target_feature(enable = "avx2")]
#[inline]
fn dot(a: V3, b: V3) -> __m256 {
    _mm256_add_ps(
        _mm256_add_ps(_mm256_mul_ps(a[0], b[0]), _mm256_mul_ps(a[1], b[1])),
        _mm256_mul_ps(a[2], b[2]),
    )
}

#[target_feature(enable = "avx2")]
#[inline]
fn neg(a: __m256) -> __m256 {
    _mm256_xor_ps(a, _mm256_set1_ps(-0.0))
}

#[target_feature(enable = "avx2")]
#[inline]
fn abs(a: __m256) -> __m256 {
    _mm256_andnot_ps(_mm256_set1_ps(-0.0), a)
}

/// `super::half_vector`: `(l + to_eye).normalize_or_zero()` as glam computes it (times the
/// reciprocal length where that is finite and positive, else zero).
#[target_feature(enable = "avx2")]
#[inline]
fn half_vector(l: V3, to_eye: V3) -> V3 {
    let h: V3 = each3([0, 1, 2], |c| _mm256_add_ps(l[c], to_eye[c]));
    let rcp = _mm256_div_ps(_mm256_set1_ps(1.0), _mm256_sqrt_ps(dot(h, h)));
    let ok = _mm256_and_ps(
        _mm256_cmp_ps::<_CMP_LT_OQ>(abs(rcp), _mm256_set1_ps(f32::INFINITY)),
        _mm256_cmp_ps::<_CMP_GT_OQ>(rcp, _mm256_setzero_ps()),
    );
    each3(h, |c| _mm256_and_ps(_mm256_mul_ps(c, rcp), ok))
}

/// `super::power(x, p)` in the lanes of `mask`: whole powers up to 256 by the squaring of
/// `f32::powi` (compiler-builtins' `__powisf2`), others by `powf` per lane.
#[target_feature(enable = "avx2")]
#[inline]
fn power(x: __m256, p: f32, mask: __m256) -> __m256 {
    if p.fract() == 0.0 && (0.0..=256.0).contains(&p) {
        let (mut a, mut r, mut b) = (x, _mm256_set1_ps(1.0), p as u32);
        loop {
            if b & 1 != 0 {
                r = _mm256_mul_ps(r, a);
            }
            b >>= 1;
            if b == 0 {
                break r;
            }
            a = _mm256_mul_ps(a, a);
        }
    } else {
        let (mut v, mut m) = ([0.0f32; LANES], [0.0f32; LANES]);
        // SAFETY: 8 f32 each.
        unsafe {
            _mm256_storeu_ps(v.as_mut_ptr(), x);
            _mm256_storeu_ps(m.as_mut_ptr(), mask);
        }
        for (v, m) in v.iter_mut().zip(m) {
            if m.to_bits() != 0 {
                *v = v.powf(p);
            }
        }
        // SAFETY: 8 f32.
        unsafe { _mm256_loadu_ps(v.as_ptr()) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::shade::Shading;
    use glam::Vec3;

    /// Every lane is the scalar shading's colour, bit for bit, for each model, one and two
    /// sides, directional and point lights, whole and fractional powers, and gradients that
    /// are zero, tiny, huge, NaN or facing away.
    #[test]
    fn lanes_shade_as_the_scalar_code() {
        if !crate::simd::vector_tests_run("lanes_shade_as_the_scalar_code") {
            return;
        }
        let lights = [
            Light::Directional {
                direction: Vec3::new(0.3, -0.5, -0.8).normalize(),
                radiance: Vec3::new(1.0, 0.9, 0.7),
            },
            Light::Point {
                position: Vec3::new(2.0, 3.0, 1.5),
                radiance: Vec3::new(0.4, 0.5, 0.6),
            },
        ];
        let to_eye = Vec3::new(-0.2, 0.4, 0.9).normalize();
        let mut cases = 0;
        for model in [ShadingModel::BlinnPhong, ShadingModel::Phong] {
            for two_sided in [false, true] {
                for specular_power in [10.0, 1.0, 0.0, 37.5] {
                    let shading = Shading {
                        ambient: 0.1,
                        diffuse: 0.7,
                        specular: 0.3,
                        specular_power,
                        model,
                        two_sided,
                    };
                    let ray = shading.for_ray(&lights, to_eye);
                    for r in 0..16 {
                        let sample = |j: usize| {
                            let k = (r * LANES + j) as f32;
                            let gradient = match (r * LANES + j) % 13 {
                                0 => Vec3::ZERO,
                                1 => Vec3::splat(1e-21),
                                2 => Vec3::new(f32::NAN, 1.0, 0.0),
                                3 => Vec3::splat(3e30),
                                _ => Vec3::new((k * 0.7).sin(), (k * 1.3).cos(), (k * 0.4).sin()),
                            };
                            let color = Vec3::new(0.9, (k * 0.1).fract(), 0.2);
                            (color, gradient, Vec3::new(k * 0.1, 1.0 - k * 0.05, 0.5))
                        };
                        let samples: [_; LANES] = std::array::from_fn(sample);
                        // Per input (colour, gradient, position), per channel, the lanes.
                        let s: [[[f32; LANES]; 3]; 3] = std::array::from_fn(|k| {
                            std::array::from_fn(|ch| samples.map(|(c, g, x)| [c, g, x][k][ch]))
                        });
                        let mut out = [[0.0f32; LANES]; 3];
                        // SAFETY: AVX2 is available; 8 f32 per channel.
                        unsafe {
                            let [c, g, x] = s.map(|v| v.map(|ch| _mm256_loadu_ps(ch.as_ptr())));
                            for (o, v) in out.iter_mut().zip(ray.shade_lanes(c, g, x)) {
                                _mm256_storeu_ps(o.as_mut_ptr(), v);
                            }
                        }
                        for (j, &(c, g, x)) in samples.iter().enumerate() {
                            let want = ray.shade(c, g, x).to_array().map(f32::to_bits);
                            let got = [0, 1, 2].map(|ch| out[ch][j].to_bits());
                            assert_eq!(
                                got, want,
                                "{model:?} two-sided {two_sided} p {specular_power} g {g}"
                            );
                            cases += 1;
                        }
                    }
                }
            }
        }
        assert_eq!(cases, 2 * 2 * 4 * 16 * LANES);
    }
}
