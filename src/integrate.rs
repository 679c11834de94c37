//! The optical model along one ray: front-to-back emission-absorption compositing with the
//! exact solution per segment of constant extinction `sigma_t` and colour `c`:
//! `alpha = 1 - exp(-sigma_t dt)` computed as `-expm1(-sigma_t dt)`, radiance `c * alpha`.
//!
//! This is unconditionally stable: `sigma_t -> 0` gives `c * sigma_t * dt` without
//! cancellation, `sigma_t = inf` gives `alpha = 1`, and nothing produces NaN for finite or
//! infinite non-negative inputs. Accumulators are f64 so that 10^7 tiny segments on one
//! ray keep their sum (an f32 `1 - alpha` would round to 1 and stop attenuating).

use glam::{DVec3, Vec3};

/// Radiance and transmittance accumulated front to back along a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Accumulator {
    /// Premultiplied radiance gathered so far.
    pub radiance: DVec3,
    /// Fraction of light from behind that still reaches the eye.
    pub transmittance: f64,
    /// Ray distance of the first segment with non-zero opacity (inf if none yet).
    pub depth: f64,
}

impl Default for Accumulator {
    fn default() -> Self {
        Accumulator {
            radiance: DVec3::ZERO,
            transmittance: 1.0,
            depth: f64::INFINITY,
        }
    }
}

impl Accumulator {
    /// Adds a segment of length `dt > 0` whose sample sits at ray distance `t`.
    #[inline]
    pub fn emission_absorption(&mut self, color: Vec3, sigma_t: f32, dt: f64, t: f64) {
        if sigma_t > 0.0 {
            let alpha = -(-(sigma_t as f64) * dt).exp_m1();
            self.radiance += color.as_dvec3() * (self.transmittance * alpha);
            self.transmittance *= 1.0 - alpha;
            if self.depth == f64::INFINITY {
                self.depth = t;
            }
        }
    }

    /// The pixel: radiance with the background seen through what is left, and the
    /// volume's own opacity.
    pub fn finish(&self, background: Vec3) -> ([f32; 4], f32) {
        let c = self.radiance + background.as_dvec3() * self.transmittance;
        (
            [
                c.x as f32,
                c.y as f32,
                c.z as f32,
                (1.0 - self.transmittance) as f32,
            ],
            self.depth as f32,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn homogeneous_segments_compose_to_the_closed_form() {
        let (sigma, length, c) = (1.7f32, 2.5, Vec3::new(0.2, 0.5, 1.0));
        for n in [1, 3, 100] {
            let mut acc = Accumulator::default();
            for k in 0..n {
                acc.emission_absorption(c, sigma, length / n as f64, k as f64);
            }
            let t = (-(sigma as f64) * length).exp();
            assert!((acc.transmittance - t).abs() < 1e-12 * n as f64);
            let want = c.as_dvec3() * (1.0 - t);
            assert!(
                (acc.radiance - want).length() < 1e-7,
                "{n}: {:?} vs {want:?}",
                acc.radiance
            );
        }
    }

    #[test]
    fn extreme_extinctions_stay_finite() {
        for sigma in [0.0, 1e-30, 1e-8, 1.0, 1e3, 1e30, f32::INFINITY] {
            let mut acc = Accumulator::default();
            acc.emission_absorption(Vec3::ONE, sigma, 0.5, 0.0);
            let (rgba, _) = acc.finish(Vec3::splat(0.25));
            assert!(
                rgba.iter().all(|v| v.is_finite() && *v >= 0.0),
                "{sigma}: {rgba:?}"
            );
            assert!(acc.transmittance >= 0.0 && acc.transmittance <= 1.0);
        }
        let mut tiny = Accumulator::default();
        tiny.emission_absorption(Vec3::ONE, 1e-8, 2.0, 0.0);
        assert!((tiny.radiance.x / 2e-8 - 1.0).abs() < 1e-7);
    }
}
