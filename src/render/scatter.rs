//! Single scattering (Max 1995, section 5): light from each source, attenuated by the
//! volume between it and the sample (shadows), scattered once toward the eye by a phase
//! function. Light transmittance comes from shadow rays or from a per-frame transmittance
//! grid, whichever costs fewer samples (see [`ShadowMethod`]).

use crate::render::shade::Light;
use crate::volume::grid::{Field, GridView, Trilinear};
use glam::{DAffine3, DVec3, Vec3};
use rayon::prelude::*;
use serde::Deserialize;
use std::f32::consts::PI;

/// The angular distribution of scattered light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Phase {
    Isotropic,
    /// Henyey-Greenstein with asymmetry `g` in (-1, 1) (> 0 scatters forward).
    HenyeyGreenstein {
        g: f32,
    },
}

impl Phase {
    /// Density per steradian for the cosine between the light's travel direction and
    /// the scattered direction.
    #[inline]
    pub fn eval(&self, cos_theta: f32) -> f32 {
        match *self {
            Phase::Isotropic => 1.0 / (4.0 * PI),
            Phase::HenyeyGreenstein { g } => {
                let denom = 1.0 + g * g - 2.0 * g * cos_theta;
                (1.0 - g * g) / (4.0 * PI * denom * denom.sqrt())
            }
        }
    }

    /// A direction scattered from light travelling along the unit vector `incoming`, drawn
    /// with density [`Self::eval`] of its cosine to `incoming` from two uniform numbers in
    /// [0, 1) (the inverse of the cosine's distribution, then a uniform azimuth).
    pub fn sample(&self, incoming: DVec3, u: [f64; 2]) -> DVec3 {
        let cos = match *self {
            Phase::HenyeyGreenstein { g } if g.abs() >= 1e-3 => {
                let g = g as f64;
                let s = (1.0 - g * g) / (1.0 + g - 2.0 * g * u[0]);
                (1.0 + g * g - s * s) / (2.0 * g)
            }
            _ => 1.0 - 2.0 * u[0],
        }
        .clamp(-1.0, 1.0);
        let sin = (1.0 - cos * cos).max(0.0).sqrt();
        let (sp, cp) = (2.0 * std::f64::consts::PI * u[1]).sin_cos();
        let (t, b) = orthonormal_basis(incoming);
        (t * (sin * cp) + b * (sin * sp) + incoming * cos).normalize()
    }
}

/// Two unit vectors completing the unit vector `n` to an orthonormal basis (Duff et al.
/// 2017, without a branch on the sign but `copysign`).
fn orthonormal_basis(n: DVec3) -> (DVec3, DVec3) {
    let sign = 1.0f64.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        DVec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        DVec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

/// How extinction is looked up along shadow rays: the caller's classification.
pub trait Extinction: Sync {
    /// Extinction at index-space position `p`.
    fn sigma_t(&self, p: Vec3) -> f32;
    fn index_max(&self) -> Vec3;
}

/// Marches shadow rays from a point toward a light through the volume.
pub struct ShadowRays<'a, E> {
    pub extinction: &'a E,
    pub index_from_world: DAffine3,
    pub clipping: &'a crate::render::clip::Clipping,
    /// Segment length in world units.
    pub step: f64,
}

impl<E: Extinction> ShadowRays<'_, E> {
    /// Transmittance from world point `x` toward `light`.
    pub fn transmittance(&self, x: DVec3, light: &Light) -> f32 {
        let (dir, reach) = match *light {
            Light::Directional { direction, .. } => (-direction.as_dvec3(), f64::INFINITY),
            Light::Point { position, .. } => {
                let d = position.as_dvec3() - x;
                (d.normalize_or_zero(), d.length())
            }
        };
        let ray = crate::render::camera::Ray {
            origin: x,
            direction: dir,
        };
        let hi = self.extinction.index_max().as_dvec3();
        let Some((o, d, t0, t1)) =
            crate::render::ray_interval(&self.index_from_world, hi, self.clipping, &ray)
        else {
            return 1.0;
        };
        let t1 = t1.min(reach);
        if !(t1 > t0) {
            return 1.0;
        }
        let mut tau = 0.0f64;
        for (tm, dt) in crate::render::integrate::segments(t0, t1, self.step) {
            tau += self.extinction.sigma_t((o + d * tm).as_vec3()) as f64 * dt;
            if tau > 50.0 {
                return 0.0;
            }
        }
        (-tau).exp() as f32
    }
}

/// Light transmittance precomputed on a grid covering the volume's index box.
pub struct TransmittanceGrid {
    values: Vec<f32>,
    dims: [usize; 3],
    /// Grid index per volume index along each axis.
    scale: Vec3,
}

/// Largest transmittance grid edge: beyond it the grid costs more than it saves.
pub const MAX_GRID_EDGE: usize = 128;
/// Smallest grid edge: transmittance falls exponentially, so even a tiny volume needs
/// enough points for linear interpolation of it to be accurate.
pub const MIN_GRID_EDGE: usize = 32;

impl TransmittanceGrid {
    /// The grid shape for a volume of `dims` points.
    pub fn dims_for(volume_dims: [usize; 3]) -> [usize; 3] {
        volume_dims.map(|d| {
            if d == 1 {
                1
            } else {
                d.clamp(MIN_GRID_EDGE, MAX_GRID_EDGE)
            }
        })
    }

    /// Builds the grid by a shadow ray from every grid point (in parallel over slices).
    pub fn build<E: Extinction>(
        rays: &ShadowRays<E>,
        light: &Light,
        world_from_index: DAffine3,
    ) -> Self {
        let hi = rays.extinction.index_max();
        let volume_dims = [hi.x as usize + 1, hi.y as usize + 1, hi.z as usize + 1];
        let dims = Self::dims_for(volume_dims);
        let to_volume = Vec3::from_array(std::array::from_fn(|a| {
            if dims[a] > 1 {
                hi[a] / (dims[a] - 1) as f32
            } else {
                0.0
            }
        }));
        let values: Vec<f32> = (0..dims[2])
            .into_par_iter()
            .flat_map_iter(|k| {
                let mut slice = Vec::with_capacity(dims[0] * dims[1]);
                for j in 0..dims[1] {
                    for i in 0..dims[0] {
                        let p = Vec3::new(i as f32, j as f32, k as f32) * to_volume;
                        let x = world_from_index.transform_point3(p.as_dvec3());
                        slice.push(rays.transmittance(x, light));
                    }
                }
                slice
            })
            .collect();
        let scale = Vec3::from_array(std::array::from_fn(|a| {
            if hi[a] > 0.0 {
                (dims[a] - 1) as f32 / hi[a]
            } else {
                0.0
            }
        }));
        TransmittanceGrid {
            values,
            dims,
            scale,
        }
    }

    /// Transmittance at a volume index-space position.
    #[inline]
    pub fn at(&self, p: Vec3) -> f32 {
        Trilinear(GridView::new(&self.values, self.dims)).sample(p * self.scale)
    }

    pub fn point_count(&self) -> usize {
        self.values.len()
    }
}

/// Which shadow method a frame uses: the grid when its points are fewer than the
/// primary samples that would each need a shadow ray.
pub fn choose_shadow_method(
    method: ShadowMethod,
    volume_dims: [usize; 3],
    primary_samples: f64,
) -> ShadowMethod {
    match method {
        ShadowMethod::Auto => {
            let grid: usize = TransmittanceGrid::dims_for(volume_dims).iter().product();
            if (grid as f64) < primary_samples {
                ShadowMethod::Volume
            } else {
                ShadowMethod::Rays
            }
        }
        m => m,
    }
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ShadowMethod {
    /// A transmittance volume when it costs fewer samples than shadow rays, else rays.
    #[default]
    Auto,
    /// March a shadow ray from every sample to every light (exact, slow).
    Rays,
    /// Precompute light transmittance on a grid per frame and interpolate it.
    Volume,
}

/// Resolved `[scattering]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Scattering {
    pub albedo: f32,
    pub phase: Phase,
    pub shadows: bool,
    pub method: ShadowMethod,
    /// `model = "multiple-scattering"`: the path tracer's settings.
    pub paths: Option<crate::render::pathtrace::Paths>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phase_functions_integrate_to_one() {
        for phase in [
            Phase::Isotropic,
            Phase::HenyeyGreenstein { g: 0.6 },
            Phase::HenyeyGreenstein { g: -0.3 },
        ] {
            // Integral over the sphere = 2 pi * integral over cos theta in [-1, 1].
            let n = 20000;
            let sum: f64 = (0..n)
                .map(|i| phase.eval(-1.0 + 2.0 * (i as f32 + 0.5) / n as f32) as f64)
                .sum::<f64>()
                * 2.0
                / n as f64;
            assert!(
                (sum * 2.0 * std::f64::consts::PI - 1.0).abs() < 1e-3,
                "{phase:?}: {sum}"
            );
        }
        assert_eq!(
            Phase::HenyeyGreenstein { g: 0.0 }.eval(0.3),
            Phase::Isotropic.eval(0.7)
        );
    }

    #[test]
    fn sampled_directions_follow_the_phase_function() {
        let incoming = DVec3::new(0.3, -0.5, 0.8).normalize();
        for phase in [
            Phase::Isotropic,
            Phase::HenyeyGreenstein { g: 0.7 },
            Phase::HenyeyGreenstein { g: -0.4 },
            Phase::HenyeyGreenstein { g: 0.9999 },
        ] {
            // Histogram of the cosine against the density 2 pi p(cos) per unit cosine.
            let (n, bins) = (200_000, 20);
            let mut hist = vec![0usize; bins];
            let mut state = 0x9e3779b97f4a7c15u64;
            let mut uniform = || {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (state >> 11) as f64 / (1u64 << 53) as f64
            };
            let mut mean = 0.0;
            for _ in 0..n {
                let w = phase.sample(incoming, [uniform(), uniform()]);
                assert!((w.length() - 1.0).abs() < 1e-9, "{phase:?}: {w}");
                let c = w.dot(incoming);
                mean += c / n as f64;
                hist[(((c + 1.0) / 2.0 * bins as f64) as usize).min(bins - 1)] += 1;
            }
            let g = match phase {
                Phase::Isotropic => 0.0,
                Phase::HenyeyGreenstein { g } => g as f64,
            };
            // The mean cosine of Henyey-Greenstein is g.
            assert!((mean - g).abs() < 0.01, "{phase:?}: mean cosine {mean}");
            if g < 0.99 {
                for (i, &h) in hist.iter().enumerate() {
                    let (a, b) = (
                        -1.0 + 2.0 * i as f64 / bins as f64,
                        -1.0 + 2.0 * (i + 1) as f64 / bins as f64,
                    );
                    let want: f64 = (0..100)
                        .map(|k| {
                            let c = a + (b - a) * (k as f64 + 0.5) / 100.0;
                            2.0 * std::f64::consts::PI * phase.eval(c as f32) as f64 * (b - a)
                                / 100.0
                        })
                        .sum::<f64>()
                        * n as f64;
                    assert!(
                        (h as f64 - want).abs() < 5.0 * want.sqrt() + 5.0,
                        "{phase:?} bin {i}: {h} want {want:.0}"
                    );
                }
            }
        }
    }

    #[test]
    fn auto_picks_the_cheaper_method() {
        assert_eq!(
            choose_shadow_method(ShadowMethod::Auto, [64; 3], 1e7),
            ShadowMethod::Volume
        );
        assert_eq!(
            choose_shadow_method(ShadowMethod::Auto, [64; 3], 1e4),
            ShadowMethod::Rays
        );
        assert_eq!(
            choose_shadow_method(ShadowMethod::Rays, [64; 3], 1e9),
            ShadowMethod::Rays
        );
    }
}
