//! Built-in procedural scalar fields (no files needed): Gaussian blob, sphere, linear ramp,
//! constant box and the Marschner-Lobb test signal. Each is a closed-form function of world
//! position; [`Procedural::to_volume`] samples it on a grid.

use super::{Geometry, Volume, VolumeError, VoxelData};
use glam::DVec3;
use std::f64::consts::PI;

/// A closed-form scalar field over world space.
#[derive(Clone, Debug, PartialEq)]
pub enum Procedural {
    /// `amplitude * exp(-|x - center|^2 / (2 sigma^2))`.
    Gaussian {
        center: DVec3,
        sigma: f64,
        amplitude: f64,
    },
    /// Signed distance to a sphere surface, positive inside: `radius - |x - center|`.
    Sphere { center: DVec3, radius: f64 },
    /// `offset + gradient . x`.
    Ramp { gradient: DVec3, offset: f64 },
    /// The same value everywhere.
    Constant { value: f64 },
    /// Marschner & Lobb (1994): `(1 - sin(pi z / 2) + alpha (1 + rho(r))) / (2 (1 + alpha))`
    /// with `rho(r) = cos(2 pi fm cos(pi r / 2))`, `r = sqrt(x^2 + y^2)`, on [-1, 1]^3.
    MarschnerLobb { fm: f64, alpha: f64 },
}

impl Procedural {
    /// The field's value at world position `x`.
    pub fn eval(&self, x: DVec3) -> f64 {
        match *self {
            Procedural::Gaussian {
                center,
                sigma,
                amplitude,
            } => amplitude * (-(x - center).length_squared() / (2.0 * sigma * sigma)).exp(),
            Procedural::Sphere { center, radius } => radius - (x - center).length(),
            Procedural::Ramp { gradient, offset } => offset + gradient.dot(x),
            Procedural::Constant { value } => value,
            Procedural::MarschnerLobb { fm, alpha } => {
                let r = (x.x * x.x + x.y * x.y).sqrt();
                let rho = (2.0 * PI * fm * (PI * r / 2.0).cos()).cos();
                (1.0 - (PI * x.z / 2.0).sin() + alpha * (1.0 + rho)) / (2.0 * (1.0 + alpha))
            }
        }
    }

    /// Samples the field at every grid point of `geometry` into a `Float32` volume.
    pub fn to_volume(&self, geometry: Geometry) -> Result<Volume, VolumeError> {
        geometry.validate()?;
        let mut data = Vec::with_capacity(geometry.voxel_count());
        for k in 0..geometry.dims[2] {
            self.plane(&geometry, k, &mut data);
        }
        Volume::new(geometry, VoxelData::F32(data))
    }

    /// Appends the `Float32` values of `geometry`'s grid plane `k` (x fastest) to `out`: the
    /// values [`Procedural::to_volume`] stores there, for writers that stream a grid too
    /// large to hold.
    pub fn plane(&self, geometry: &Geometry, k: usize, out: &mut Vec<f32>) {
        let [nx, ny, _] = geometry.dims;
        let m = geometry.world_from_index();
        for j in 0..ny {
            for i in 0..nx {
                let w = m.transform_point3(DVec3::new(i as f64, j as f64, k as f64));
                out.push(self.eval(w) as f32);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_forms_at_known_points() {
        let g = Procedural::Gaussian {
            center: DVec3::ZERO,
            sigma: 0.5,
            amplitude: 2.0,
        };
        assert_eq!(g.eval(DVec3::ZERO), 2.0);
        assert!((g.eval(DVec3::new(0.5, 0.0, 0.0)) - 2.0 * (-0.5f64).exp()).abs() < 1e-15);
        let s = Procedural::Sphere {
            center: DVec3::ONE,
            radius: 0.5,
        };
        assert!((s.eval(DVec3::new(1.0, 1.0, 2.0)) + 0.5).abs() < 1e-15);
        let ml = Procedural::MarschnerLobb {
            fm: 6.0,
            alpha: 0.25,
        };
        // At the origin: (1 - 0 + 0.25 (1 + cos(12 pi))) / 2.5 = 0.6.
        assert!((ml.eval(DVec3::ZERO) - 0.6).abs() < 1e-12);
    }

    #[test]
    fn sampled_ramp_matches_the_field_at_grid_points() {
        let f = Procedural::Ramp {
            gradient: DVec3::new(1.0, 2.0, 3.0),
            offset: 0.5,
        };
        let geo = Geometry::new([3, 4, 5], DVec3::new(-1.0, 0.0, 1.0), DVec3::splat(0.25));
        let v = f.to_volume(geo).unwrap();
        // grid point (2, 3, 4) -> world (-0.5, 0.75, 2.0)
        let idx = 2 + 3 * (3 + 4 * 4);
        assert_eq!(v.data.get_f64(idx), 0.5 + (-0.5 + 1.5 + 6.0));
    }
}
