//! Lights and Phong / Blinn-Phong shading of a sample's colour from its gradient normal
//! (Levoy 1988). Gradients come from the field in index space and are mapped to world
//! space here (accounting for spacing and the direction matrix); normals stay in float.

use glam::{Mat3, Vec3};
use serde::Deserialize;

#[cfg(target_arch = "x86_64")]
pub mod avx2;

/// A light resolved for one frame, in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Light {
    /// Light travelling along `direction` (unit) everywhere; headlights resolve to this.
    Directional { direction: Vec3, radiance: Vec3 },
    /// Light from a point, no distance falloff in shading; 1/r^2 in single scattering.
    Point { position: Vec3, radiance: Vec3 },
}

impl Light {
    /// Unit vector from `x` toward the light, and the light's radiance there
    /// (`falloff` applies 1/r^2 to point lights).
    #[inline]
    pub fn toward(&self, x: Vec3, falloff: bool) -> (Vec3, Vec3) {
        match *self {
            Light::Directional {
                direction,
                radiance,
            } => (-direction, radiance),
            Light::Point { position, radiance } => {
                let d = position - x;
                let r2 = d.length_squared().max(1e-30);
                let scale = if falloff { 1.0 / r2 } else { 1.0 };
                (d / r2.sqrt(), radiance * scale)
            }
        }
    }
}

/// Phong material coefficients (VTK's property defaults are the scene defaults).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shading {
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub specular_power: f32,
    pub model: ShadingModel,
    pub two_sided: bool,
}

impl Shading {
    /// Shaded colour of a sample with base colour `color`, world gradient `gradient`,
    /// world position `x` and unit vector `to_eye`. A zero gradient has no normal and
    /// gets the ambient term only.
    pub fn shade(
        &self,
        color: Vec3,
        gradient: Vec3,
        x: Vec3,
        to_eye: Vec3,
        lights: &[Light],
    ) -> Vec3 {
        self.for_ray(lights, to_eye).shade(color, gradient, x)
    }

    /// This shading along one ray (`to_eye` fixed), for many samples.
    pub fn for_ray<'a>(&'a self, lights: &'a [Light], to_eye: Vec3) -> RayShading<'a> {
        // Pushed one at a time: `collect` into a SmallVec is a library call per ray.
        let mut halves = smallvec::SmallVec::new();
        for light in lights {
            halves.push(match (self.model, light) {
                (ShadingModel::BlinnPhong, Light::Directional { .. }) => {
                    let (l, _) = light.toward(Vec3::ZERO, false);
                    Some(half_vector(l, to_eye))
                }
                _ => None,
            });
        }
        RayShading {
            shading: self,
            lights,
            to_eye,
            halves,
        }
    }
}

/// A [`Shading`] along one ray: the Blinn-Phong half vectors of directional lights depend
/// only on the ray's direction, so they are computed once per ray (the same bits as per
/// sample).
pub struct RayShading<'a> {
    shading: &'a Shading,
    lights: &'a [Light],
    to_eye: Vec3,
    /// Per light: its half vector when it is fixed along the ray.
    halves: smallvec::SmallVec<[Option<Vec3>; 4]>,
}

impl RayShading<'_> {
    /// [`Shading::shade`] of a sample of this ray.
    #[inline]
    pub fn shade(&self, color: Vec3, gradient: Vec3, x: Vec3) -> Vec3 {
        let s = self.shading;
        let len = gradient.length();
        let mut diffuse = Vec3::ZERO;
        let mut specular = Vec3::ZERO;
        if len > 1e-20 && len.is_finite() {
            // The outward normal of a dense region points down the gradient.
            let n = -gradient / len;
            for (light, half) in self.lights.iter().zip(&self.halves) {
                let (l, radiance) = light.toward(x, false);
                let mut ndl = n.dot(l);
                let mut spec = match s.model {
                    ShadingModel::BlinnPhong => {
                        n.dot(half.unwrap_or_else(|| half_vector(l, self.to_eye)))
                    }
                    ShadingModel::Phong => (2.0 * ndl * n - l).dot(self.to_eye),
                };
                if s.two_sided {
                    ndl = ndl.abs();
                    spec = spec.abs();
                }
                diffuse += radiance * ndl.max(0.0);
                if ndl > 0.0 && spec > 0.0 {
                    specular += radiance * power(spec, s.specular_power);
                }
            }
        }
        color * (s.ambient + s.diffuse * diffuse) + s.specular * specular
    }
}

/// Blinn's half vector between the directions to the light and to the eye.
#[inline]
fn half_vector(l: Vec3, to_eye: Vec3) -> Vec3 {
    (l + to_eye).normalize_or_zero()
}

/// `x^p` for `x > 0`: by repeated squaring when `p` is a whole number up to 256 (the usual
/// specular powers; within a few ulps of `powf`, and several times faster), else `powf`.
#[inline]
fn power(x: f32, p: f32) -> f32 {
    if p.fract() == 0.0 && (0.0..=256.0).contains(&p) {
        x.powi(p as i32)
    } else {
        x.powf(p)
    }
}

/// Maps index-space gradients to world space: `grad_world = M^T grad_index` where
/// `M` is the linear part of index_from_world.
pub fn world_gradient_matrix(index_from_world_linear: glam::DMat3) -> Mat3 {
    index_from_world_linear.transpose().as_mat3()
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ShadingModel {
    /// Specular from the half vector: (n.h)^p.
    #[default]
    BlinnPhong,
    /// Specular from the reflected light: (r.v)^p.
    Phong,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn phong() -> Shading {
        Shading {
            ambient: 0.1,
            diffuse: 0.7,
            specular: 0.2,
            specular_power: 10.0,
            model: ShadingModel::BlinnPhong,
            two_sided: false,
        }
    }

    #[test]
    fn whole_powers_agree_with_powf() {
        for p in [1.0f32, 2.0, 10.0, 37.0, 128.0, 256.0, 10.5, 300.0] {
            for x in [1e-3f32, 0.2, 0.5, 0.93, 0.999, 1.0] {
                let (got, want) = (power(x, p), x.powf(p));
                assert!(
                    (got - want).abs() <= 1e-5 * want + 1e-37,
                    "{x}^{p}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn head_on_light_gives_full_diffuse_and_specular() {
        let light = [Light::Directional {
            direction: -Vec3::Z,
            radiance: Vec3::ONE,
        }];
        // Gradient pointing -z: outward normal +z, facing the light and the eye.
        let c = phong().shade(
            Vec3::new(1.0, 0.5, 0.0),
            -Vec3::Z,
            Vec3::ZERO,
            Vec3::Z,
            &light,
        );
        assert!(
            (c - Vec3::new(0.1 + 0.7 + 0.2, 0.5 * 0.8 + 0.2, 0.2)).length() < 1e-6,
            "{c}"
        );
    }

    #[test]
    fn grazing_and_back_facing_normals() {
        let light = [Light::Directional {
            direction: -Vec3::Z,
            radiance: Vec3::ONE,
        }];
        let s = phong();
        let grazing = s.shade(Vec3::ONE, Vec3::X, Vec3::ZERO, Vec3::Z, &light);
        assert!((grazing - Vec3::splat(0.1)).length() < 1e-6);
        // Facing away: one-sided sees ambient only, two-sided sees the full light.
        let back = s.shade(Vec3::ONE, Vec3::Z, Vec3::ZERO, Vec3::Z, &light);
        assert!((back - Vec3::splat(0.1)).length() < 1e-6);
        let two = Shading {
            two_sided: true,
            ..s
        }
        .shade(Vec3::ONE, Vec3::Z, Vec3::ZERO, Vec3::Z, &light);
        assert!((two - Vec3::splat(1.0)).length() < 1e-6);
        // No gradient: ambient only.
        assert_eq!(
            s.shade(Vec3::ONE, Vec3::ZERO, Vec3::ZERO, Vec3::Z, &light),
            Vec3::splat(0.1)
        );
    }

    #[test]
    fn phong_and_blinn_agree_at_the_mirror_direction() {
        let light = [Light::Directional {
            direction: Vec3::new(1.0, 0.0, -1.0).normalize(),
            radiance: Vec3::ONE,
        }];
        let eye = Vec3::new(1.0, 0.0, 1.0).normalize();
        let s = phong();
        let blinn = s.shade(Vec3::ZERO, -Vec3::Z, Vec3::ZERO, eye, &light);
        let phong = Shading {
            model: ShadingModel::Phong,
            ..s
        }
        .shade(Vec3::ZERO, -Vec3::Z, Vec3::ZERO, eye, &light);
        assert!(
            (blinn - Vec3::splat(0.2)).length() < 1e-5
                && (phong - Vec3::splat(0.2)).length() < 1e-5
        );
    }

    #[test]
    fn point_lights_fall_off_only_when_asked() {
        let l = Light::Point {
            position: Vec3::new(0.0, 0.0, 2.0),
            radiance: Vec3::ONE,
        };
        assert_eq!(l.toward(Vec3::ZERO, false), (Vec3::Z, Vec3::ONE));
        assert_eq!(l.toward(Vec3::ZERO, true).1, Vec3::splat(0.25));
    }
}
