//! What one segment does to the light ([`Segment`]: premultiplied radiance and
//! transmittance) and the ray's front-to-back or back-to-front sum of them ([`Accumulator`]).

use super::*;

/// What one segment does to the light passing through it (laid out as four f64: radiance,
/// then transmittance).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Segment {
    /// Premultiplied radiance emitted toward the eye by the segment itself.
    pub radiance: DVec3,
    /// Transmittance of the segment.
    pub transmittance: f64,
}

impl Segment {
    pub const EMPTY: Segment = Segment {
        radiance: DVec3::ZERO,
        transmittance: 1.0,
    };

    /// The segment of length `dt > 0` with colour `color` and extinction `sigma_t`.
    #[inline]
    pub fn new(model: OpticalModel, color: Vec3, sigma_t: f32, dt: f64) -> Segment {
        if !(sigma_t > 0.0 && dt > 0.0) {
            return Segment::EMPTY;
        }
        let tau = sigma_t as f64 * dt;
        match model {
            OpticalModel::EmissionAbsorption
            | OpticalModel::SingleScattering
            | OpticalModel::MultipleScattering => Segment::absorbing(color, opacity(tau)),
            // Infinite extinction (opacity exactly 1) is opaque: it shows its colour and
            // hides what is behind, as in the emission-absorption model.
            OpticalModel::Emission if tau == f64::INFINITY => Segment {
                radiance: visible(color),
                transmittance: 0.0,
            },
            OpticalModel::Emission => Segment {
                radiance: visible(color) * tau,
                transmittance: 1.0,
            },
            OpticalModel::Absorption => Segment {
                radiance: DVec3::ZERO,
                transmittance: (-tau).exp(),
            },
        }
    }

    /// The segment of the same sample three times as long, without an exponential: the
    /// transmittance cubed, the radiance times `1 + (1 - alpha) + (1 - alpha)^2` (the
    /// opacity's growth, or 3 for emission only, where the transmittance is 1).
    #[inline]
    pub fn tripled(&self) -> Segment {
        let t = self.transmittance;
        Segment {
            radiance: self.radiance * (1.0 + t + t * t),
            transmittance: t * t * t,
        }
    }

    /// The emission-absorption segment of colour `color` and opacity `alpha` in [0, 1]:
    /// what [`Segment::new`] makes of `alpha = opacity(sigma_t dt)`.
    #[inline]
    pub fn absorbing(color: Vec3, alpha: f64) -> Segment {
        Segment {
            radiance: visible(color) * alpha,
            transmittance: 1.0 - alpha,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.transmittance == 1.0 && self.radiance == DVec3::ZERO
    }

    /// The segment as its four f64 (radiance r, g, b, transmittance), for vector loads.
    #[inline(always)]
    pub fn as_f64s(&self) -> &[f64; 4] {
        // SAFETY: as in `as_mut_f64s`.
        unsafe { &*(self as *const Segment).cast::<[f64; 4]>() }
    }

    /// The segment as its four f64 (radiance r, g, b, transmittance), for vector stores.
    #[inline(always)]
    pub fn as_mut_f64s(&mut self) -> &mut [f64; 4] {
        const _: () = assert!(std::mem::size_of::<Segment>() == 32);
        // SAFETY: repr(C) of a DVec3 (repr(C), three f64) and an f64: four f64, no padding
        // (the size is checked above), aligned as f64.
        unsafe { &mut *(self as *mut Segment).cast::<[f64; 4]>() }
    }
}

/// A source colour as emitted light: NaN (a shaded sample next to NaN voxels) or negative
/// colour counts as black.
#[inline]
pub(super) fn visible(color: Vec3) -> DVec3 {
    if color.is_finite() {
        color.max(Vec3::ZERO).as_dvec3()
    } else {
        DVec3::ZERO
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
    /// `adaptive`: sum over steps k of T_before(k) e_k, the radiance error of step k
    /// seen through what is in front of it (signed, per channel).
    pub err_radiance: DVec3,
    /// `adaptive`: sum of the steps' optical-depth errors d_k.
    pub err_depth: f64,
    /// `adaptive`: sum of d_k R_k, R_k the radiance gathered up to and including step k.
    pub err_depth_radiance: DVec3,
    /// `adaptive`: the bound of the error the samples' colours bring with them
    /// ([`Sample::source_error`]), each weighted by its piece's opacity and the
    /// transmittance in front of it.
    pub err_source: f64,
}

impl Default for Accumulator {
    fn default() -> Self {
        Accumulator {
            radiance: DVec3::ZERO,
            transmittance: 1.0,
            depth: f64::INFINITY,
            err_radiance: DVec3::ZERO,
            err_depth: 0.0,
            err_depth_radiance: DVec3::ZERO,
            err_source: 0.0,
        }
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

    /// Puts everything `front` gathered in front of what this holds (back-to-front
    /// composition of whole intervals), error terms included.
    pub fn push_front_all(&mut self, front: &Accumulator) {
        let back = *self;
        self.radiance = front.radiance + back.radiance * front.transmittance;
        self.transmittance = front.transmittance * back.transmittance;
        if front.depth != f64::INFINITY {
            self.depth = front.depth;
        }
        self.err_radiance = front.err_radiance + back.err_radiance * front.transmittance;
        self.err_depth = front.err_depth + back.err_depth;
        self.err_depth_radiance = front.err_depth_radiance
            + front.radiance * back.err_depth
            + back.err_depth_radiance * front.transmittance;
        self.err_source = front.err_source + back.err_source * front.transmittance;
    }

    /// Records the error of the step just pushed: `before` is the transmittance in front
    /// of it, `e_radiance` the error of its own radiance and `e_depth` of its optical depth.
    #[inline]
    pub fn add_step_error(&mut self, before: f64, e_radiance: DVec3, e_depth: f64) {
        self.err_radiance += e_radiance * before;
        self.err_depth += e_depth;
        self.err_depth_radiance += self.radiance * e_depth;
    }

    /// The estimated error of the pixel [`Self::finish`] gives (largest over R, G, B, A),
    /// by first-order propagation of the steps' errors: a step's optical-depth error d
    /// scales all light from behind it by (1 - d); plus the bound of the colours' own
    /// error ([`Self::err_source`]).
    pub fn error_estimate(&self, background: Vec3) -> f32 {
        let total = self.radiance + background.as_dvec3() * self.transmittance;
        let d_color = self.err_radiance - total * self.err_depth + self.err_depth_radiance;
        let d_alpha = self.transmittance * self.err_depth;
        let e = (d_color.abs().max_element() + self.err_source).max(d_alpha.abs());
        if e.is_finite() {
            e.min(f32::MAX as f64) as f32
        } else {
            f32::MAX
        }
    }

    /// The pixel: radiance with the background seen through what is left, and the
    /// volume's own opacity (radiance saturates at `f32::MAX`).
    pub fn finish(&self, background: Vec3) -> ([f32; 4], f32) {
        let c = (self.radiance + background.as_dvec3() * self.transmittance)
            .min(DVec3::splat(f32::MAX as f64));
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
    use crate::render::integrate::tests::EA;

    #[test]
    fn class_table_step_opacity_agrees_with_segment_new() {
        use crate::transfer::{ClassTable, Opacity, Piecewise, CLASS_TABLE_TOLERANCE};
        // Thin to nearly opaque segments: opacity 0.001..0.95 per unit distance, a
        // vertical step, steps of a tenth to twice the unit distance.
        let tf = TransferFunction::new(
            Piecewise::new(&[(-1.0, [0.0, 0.2, 1.0]), (2.0, [1.0, 0.5, 0.0])]).unwrap(),
            Opacity::PerUnitDistance {
                opacity: Piecewise::new(&[
                    (-1.0, [0.001]),
                    (0.5, [0.3]),
                    (0.5, [0.6]),
                    (2.0, [0.95]),
                ])
                .unwrap(),
                unit_distance: 0.5,
            },
        );
        for dt in [0.05, 0.5, 1.0] {
            let table = ClassTable::build(&tf, Some(dt)).unwrap();
            let (mut known, mut worst, mut worst_radiance) = (0, 0.0f64, 0.0f64);
            for k in 0..100_001 {
                let v = -1.5 + 4.0 * k as f32 / 100_000.0;
                let (c, s, a) = table.classify(v);
                if a.is_nan() {
                    continue;
                }
                known += 1;
                let (c0, s0) = tf.classify(v);
                let want = Segment::new(EA, c0, s0, dt);
                let got = Segment::absorbing(c, a as f64);
                let alpha = 1.0 - want.transmittance;
                let rel = |x: f64, y: f64| (x - y).abs() / y.abs().max(1e-300);
                worst = worst.max(rel(1.0 - got.transmittance, alpha));
                // Radiance against the segment's opacity (colours are at most 1): the
                // colour itself is the table's, within 1e-7 absolute.
                let e = (got.radiance - want.radiance).abs().max_element() / alpha;
                worst_radiance = worst_radiance.max(e);
                // What the table's own extinction gives through `Segment::new`.
                let from_sigma = Segment::new(EA, c, s, dt);
                worst = worst.max(rel(1.0 - got.transmittance, 1.0 - from_sigma.transmittance));
            }
            eprintln!(
                "dt {dt}: {known} of 100001 tabulated, worst relative error {worst:.2e}, \
                 radiance {worst_radiance:.2e}"
            );
            // Only bins at the nodes (and outside them) are left to `exp`.
            assert!(known > 70_000, "dt {dt}: {known} known");
            assert!(
                worst <= 2.5 * CLASS_TABLE_TOLERANCE as f64,
                "dt {dt}: {worst:e}"
            );
            assert!(
                worst_radiance <= 2.5 * CLASS_TABLE_TOLERANCE as f64,
                "dt {dt}"
            );
        }
    }
}
