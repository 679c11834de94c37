//! The optical models of Max 1995 along one ray, as the exact solution per segment of
//! constant extinction `sigma_t` and source colour `c`, composited front to back (with
//! early termination) or back to front.
//!
//! Each model turns a segment into a [`Segment`]: premultiplied radiance it adds and the
//! factor by which it attenuates what lies behind it:
//! - emission-absorption: `alpha = -expm1(-sigma_t dt)`, adds `c alpha`, keeps `1 - alpha`;
//! - emission only: adds `c sigma_t dt`, keeps everything (`I = I0 + integral of g`);
//! - absorption only: adds nothing, keeps `exp(-sigma_t dt)` (`I = I0 exp(-tau)`).
//!
//! This is unconditionally stable: `sigma_t -> 0` gives `c sigma_t dt` without
//! cancellation, `sigma_t = inf` gives `alpha = 1`, and nothing produces NaN for finite or
//! infinite non-negative inputs. Accumulators are f64 so that 10^7 tiny segments on one
//! ray keep their sum (an f32 `1 - alpha` would round to 1 and stop attenuating).

use crate::scene::{OpticalModel, Order};
use glam::{DVec3, Vec3};

/// How the volume part of a ray interval is integrated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarchSettings {
    pub model: OpticalModel,
    pub order: Order,
    /// Segment length in world units.
    pub step: f64,
    /// Front to back: stop when the transmittance falls below this.
    pub early_termination: f64,
}

/// The segments of `[t0, t1]`: `step` long from `t0`, the last one shorter; each as
/// (midpoint distance, length).
pub fn segments(t0: f64, t1: f64, step: f64) -> impl DoubleEndedIterator<Item = (f64, f64)> {
    let n = ((t1 - t0) / step).ceil().max(1.0) as u64;
    (0..n).filter_map(move |k| {
        let ta = t0 + k as f64 * step;
        let tb = (ta + step).min(t1);
        let dt = tb - ta;
        (dt > 0.0).then(|| (0.5 * (ta + tb), dt))
    })
}

/// Integrates `[t0, t1]` into `acc` (behind what it holds, for front to back; in front
/// of it, for back to front). `source(t)` gives the colour and extinction at distance
/// `t`, held constant over the segment whose midpoint is `t`. Returns false when early
/// termination stopped the ray.
pub fn march(s: &MarchSettings, t0: f64, t1: f64, acc: &mut Accumulator, source: impl Fn(f64) -> (Vec3, f32)) -> bool {
    let segment = |(tm, dt): (f64, f64)| {
        let (color, sigma_t) = source(tm);
        (Segment::new(s.model, color, sigma_t, dt), tm)
    };
    match s.order {
        Order::FrontToBack => {
            for (seg, tm) in segments(t0, t1, s.step).map(segment) {
                acc.push_back(seg, tm);
                if acc.transmittance < s.early_termination {
                    return false;
                }
            }
        }
        Order::BackToFront => {
            for (seg, tm) in segments(t0, t1, s.step).rev().map(segment) {
                acc.push_front(seg, tm);
            }
        }
    }
    true
}

/// What one segment does to the light passing through it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Premultiplied radiance emitted toward the eye by the segment itself.
    pub radiance: DVec3,
    /// Transmittance of the segment.
    pub transmittance: f64,
}

impl Segment {
    pub const EMPTY: Segment = Segment { radiance: DVec3::ZERO, transmittance: 1.0 };

    /// The segment of length `dt > 0` with colour `color` and extinction `sigma_t`.
    #[inline]
    pub fn new(model: OpticalModel, color: Vec3, sigma_t: f32, dt: f64) -> Segment {
        if !(sigma_t > 0.0) {
            return Segment::EMPTY;
        }
        let tau = sigma_t as f64 * dt;
        match model {
            OpticalModel::EmissionAbsorption | OpticalModel::SingleScattering => {
                let alpha = -(-tau).exp_m1();
                Segment { radiance: color.as_dvec3() * alpha, transmittance: 1.0 - alpha }
            }
            OpticalModel::Emission => Segment { radiance: color.as_dvec3() * tau, transmittance: 1.0 },
            OpticalModel::Absorption => Segment { radiance: DVec3::ZERO, transmittance: (-tau).exp() },
        }
    }

    pub fn is_empty(&self) -> bool {
        self.transmittance == 1.0 && self.radiance == DVec3::ZERO
    }
}

/// Radiance and transmittance accumulated front to back along a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Accumulator {
    /// Premultiplied radiance gathered so far.
    pub radiance: DVec3,
    /// Fraction of light from behind that still reaches the eye.
    pub transmittance: f64,
    /// Ray distance of the first non-empty segment's sample (inf if none yet).
    pub depth: f64,
}

impl Default for Accumulator {
    fn default() -> Self {
        Accumulator { radiance: DVec3::ZERO, transmittance: 1.0, depth: f64::INFINITY }
    }
}

impl Accumulator {
    /// Adds a segment behind everything gathered so far; its sample sits at distance `t`.
    #[inline]
    pub fn push_back(&mut self, s: Segment, t: f64) {
        if s.is_empty() {
            return;
        }
        self.radiance += s.radiance * self.transmittance;
        self.transmittance *= s.transmittance;
        if self.depth == f64::INFINITY {
            self.depth = t;
        }
    }

    /// Adds a segment in front of everything gathered so far (back-to-front order:
    /// `Out = C + (1 - a) In`); its sample sits at distance `t`.
    #[inline]
    pub fn push_front(&mut self, s: Segment, t: f64) {
        if s.is_empty() {
            return;
        }
        self.radiance = s.radiance + self.radiance * s.transmittance;
        self.transmittance *= s.transmittance;
        self.depth = t;
    }

    /// The pixel: radiance with the background seen through what is left, and the
    /// volume's own opacity.
    pub fn finish(&self, background: Vec3) -> ([f32; 4], f32) {
        let c = self.radiance + background.as_dvec3() * self.transmittance;
        (
            [c.x as f32, c.y as f32, c.z as f32, (1.0 - self.transmittance) as f32],
            self.depth as f32,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EA: OpticalModel = OpticalModel::EmissionAbsorption;

    #[test]
    fn homogeneous_segments_compose_to_the_closed_form() {
        let (sigma, length, c) = (1.7f32, 2.5, Vec3::new(0.2, 0.5, 1.0));
        for n in [1, 3, 100] {
            let mut acc = Accumulator::default();
            for k in 0..n {
                acc.push_back(Segment::new(EA, c, sigma, length / n as f64), k as f64);
            }
            let t = (-(sigma as f64) * length).exp();
            assert!((acc.transmittance - t).abs() < 1e-12 * n as f64);
            let want = c.as_dvec3() * (1.0 - t);
            assert!((acc.radiance - want).length() < 1e-7, "{n}: {:?} vs {want:?}", acc.radiance);
        }
    }

    #[test]
    fn front_to_back_equals_back_to_front() {
        let segs: Vec<Segment> = (0..50)
            .map(|k| Segment::new(EA, Vec3::new(0.1 * (k % 7) as f32, 0.5, 1.0), 0.3 * (k % 5) as f32, 0.2))
            .collect();
        let (mut f2b, mut b2f) = (Accumulator::default(), Accumulator::default());
        for (k, s) in segs.iter().enumerate() {
            f2b.push_back(*s, k as f64);
        }
        for (k, s) in segs.iter().enumerate().rev() {
            b2f.push_front(*s, k as f64);
        }
        assert!((f2b.radiance - b2f.radiance).length() < 1e-12);
        assert!((f2b.transmittance - b2f.transmittance).abs() < 1e-15);
        assert_eq!(f2b.depth, b2f.depth);
    }

    #[test]
    fn emission_and_absorption_models() {
        let e = Segment::new(OpticalModel::Emission, Vec3::ONE, 2.0, 0.25);
        assert_eq!((e.radiance.x, e.transmittance), (0.5, 1.0));
        let a = Segment::new(OpticalModel::Absorption, Vec3::ONE, 2.0, 0.25);
        assert_eq!((a.radiance, a.transmittance), (DVec3::ZERO, (-0.5f64).exp()));
    }

    #[test]
    fn extreme_extinctions_stay_finite() {
        for sigma in [0.0, 1e-30, 1e-8, 1.0, 1e3, 1e30, f32::INFINITY, f32::NAN] {
            for model in [EA, OpticalModel::Absorption] {
                let mut acc = Accumulator::default();
                acc.push_back(Segment::new(model, Vec3::ONE, sigma, 0.5), 0.0);
                let (rgba, _) = acc.finish(Vec3::splat(0.25));
                assert!(rgba.iter().all(|v| v.is_finite() && *v >= 0.0), "{sigma}: {rgba:?}");
                assert!(acc.transmittance >= 0.0 && acc.transmittance <= 1.0);
            }
        }
        let tiny = Segment::new(EA, Vec3::ONE, 1e-8, 2.0);
        assert!((tiny.radiance.x / 2e-8 - 1.0).abs() < 1e-7);
    }
}
