//! `integrator = "adaptive"`: step tripling of `exact` per ray to the frame's tolerance, with
//! a placement estimate for stiff pieces and a watch for the transfer function's kinks
//! between samples, and a signed estimate of the pixel's error.

use super::*;

/// The smallest step `adaptive` refines to, as a fraction of `step`.
const MIN_STEP_FRACTION: f64 = 1.0 / 1024.0;

/// `adaptive`: the share of `tolerance` a rough step (one whose error does not shrink like
/// a smooth integrand's when it is refined: a jump of the classified sample inside it) may
/// spend on its own.
const ROUGH_SHARE: f64 = 0.25;

/// Step tripling of the midpoint exponential integrator, front to back, like an embedded
/// ODE solver. A step `[t, t + h]` takes samples at `t + h/6`, `t + h/2` and `t + 5h/6`: the
/// fine solution is three segments of `h/3` (the fixed-step `exact` at `h/3`), the coarse
/// one is one segment from the middle sample alone, so the estimate costs no sample and one
/// segment. With a local error O(h^3), the fine solution's error is an eighth of
/// coarse - fine, in radiance and in transmittance (which carries the optical-depth error to
/// what is behind: it vanishes behind opaque matter), weighted by the transmittance in front
/// of it. The step is smooth when that is at most `tolerance * h / (t1 - t0)`; the next step
/// is then `h * 0.9 / sqrt(ratio)` (at most 3 h and `step`). Otherwise the step is cut to a
/// third (its first sample is the middle one of the new step) until it is smooth, or rough
/// (refining shrank the weighted error by less than 1.5x, as at a jump, and it is at most
/// `ROUGH_SHARE * tolerance`), or `step * MIN_STEP_FRACTION` long; rough and smallest steps
/// are accepted and let the next step triple. Every step adds its fine solution and records
/// its error for [`Accumulator::error_estimate`].
pub(super) fn march_adaptive(
    s: &MarchSettings,
    t0: f64,
    t1: f64,
    acc: &mut Accumulator,
    source: &impl Source,
) -> bool {
    let length = t1 - t0;
    let h_max = s.step.min(length);
    let h_min = s.step * MIN_STEP_FRACTION;
    let per_length = s.tolerance / length;
    let mut t = t0;
    let mut h = h_max;
    // The middle sample of the step to try, when a rejection already took it, and the
    // error ratio of that rejected try.
    let mut known_mid: Option<Sample> = None;
    let mut rejected_ratio = f64::INFINITY;
    let mut kinks = KinkWatch::new(s.kinks);
    let tabulated = tabulated_length(Integrator::Adaptive, s.step);
    // The last accepted step's errors (radiance, optical depth) and length.
    let mut last_error: Option<(DVec3, f64, f64)> = None;
    while t < t1 {
        if t + h > t1 || t1 - (t + h) < 1e-9 * h {
            let rest = t1 - t;
            if let Some((e_radiance, e_depth, last_h)) = last_error.filter(|_| rest <= h / 3.0) {
                // A rest no longer than a piece is one piece, as `exact` would take it, with
                // the local error O(h^3) of the step before.
                let x = source.at(t + 0.5 * rest);
                let before = acc.transmittance;
                let piece = Segment::new(s.model, x.color, x.sigma_t, rest);
                acc.push_back(piece, t + 0.5 * rest);
                let cube = (rest / last_h).powi(3);
                acc.add_step_error(before, e_radiance * cube, e_depth * cube);
                acc.err_source += before * (1.0 - piece.transmittance) * x.source_error as f64;
                return acc.transmittance >= s.early_termination;
            }
            h = rest;
            known_mid = None;
        }
        let third = h / 3.0;
        let mid = known_mid.take().unwrap_or_else(|| source.at(t + 0.5 * h));
        let first = source.at(t + 0.5 * third);
        let last = source.at(t + 2.5 * third);
        let table = tabulates(s.model, third, tabulated);
        let pieces = [
            segment_of(s.model, first, third, table),
            segment_of(s.model, mid, third, table),
            segment_of(s.model, last, third, table),
        ];
        let coarse = pieces[1].tripled();
        let fine = pieces.iter().fold(Segment::EMPTY, |f, p| Segment {
            radiance: f.radiance + p.radiance * f.transmittance,
            transmittance: f.transmittance * p.transmittance,
        });
        // Error of the fine solution: radiance (signed, per channel), transmittance and
        // optical depth. Where stiff pieces show the colour at their sample instead of their
        // front, the placement estimate is larger and taken instead.
        let e_radiance = (coarse.radiance - fine.radiance) / 8.0;
        let e_placement = placement_error(s.model, [first, mid, last], &pieces, third);
        let e_radiance = if e_placement.abs().max_element() > e_radiance.abs().max_element() {
            e_placement
        } else {
            e_radiance
        };
        let e_transmittance = (coarse.transmittance - fine.transmittance) / 8.0;
        let weight = acc.transmittance * (e_radiance.abs().max_element() + e_transmittance.abs());
        let ratio = weight / (per_length * h);
        let hidden = kinks.hides_a_kink([first.value, mid.value, last.value]);
        let smooth = ratio <= 1.0 && !hidden;
        let rough = 1.5 * ratio > rejected_ratio && weight <= ROUGH_SHARE * s.tolerance;
        if smooth || rough || h <= h_min || !weight.is_finite() {
            let e_depth = match s.model {
                OpticalModel::Emission => 0.0,
                _ => {
                    let sigma = |x: Sample| x.sigma_t.max(0.0) as f64;
                    let d =
                        (sigma(mid) - (sigma(first) + sigma(mid) + sigma(last)) / 3.0) * h / 8.0;
                    if d.is_finite() {
                        d
                    } else {
                        0.0
                    }
                }
            };
            let before = acc.transmittance;
            // The fine solution at once, its sample where the first non-empty piece's is.
            if let Some(k) = pieces.iter().position(|p| !p.is_empty()) {
                acc.push_back(fine, t + (k as f64 + 0.5) * third);
            }
            acc.add_step_error(before, e_radiance, e_depth);
            acc.err_source += before * source_error([first, mid, last], &pieces);
            last_error = Some((e_radiance, e_depth, h));
            t += h;
            if acc.transmittance < s.early_termination {
                return false;
            }
            if h < h_max {
                let grow = if smooth {
                    (0.9 / ratio.sqrt()).min(3.0)
                } else {
                    3.0
                };
                h = (h * grow).min(h_max);
            }
            rejected_ratio = f64::INFINITY;
        } else {
            h = third;
            known_mid = Some(first);
            // A hidden kink is no evidence of roughness.
            rejected_ratio = if hidden { f64::INFINITY } else { ratio };
        }
    }
    true
}

/// The bound of the error the samples' colours carry into a step's radiance
/// ([`Sample::source_error`]): each times its piece's opacity, seen through the pieces in
/// front of it.
fn source_error(x: [Sample; 3], pieces: &[Segment; 3]) -> f64 {
    let mut front = 1.0;
    let mut e = 0.0;
    for (x, p) in x.iter().zip(pieces) {
        if x.source_error > 0.0 {
            e += front * (1.0 - p.transmittance) * x.source_error as f64;
        }
        front *= p.transmittance;
    }
    e
}

/// [`placement_error`] is taken only where a piece keeps less than this (optical depth
/// above 1): for thinner pieces it is a part of the O(h^3) error coarse - fine estimates.
const STIFF_TRANSMITTANCE: f64 = 0.367_879_441_171_442_33;

/// The error of the fine pieces' radiance (three pieces of length `d`, from the samples `x`)
/// that comes from where along each piece its opacity lies: with colour c changing at a slope
/// c' (from the neighbouring samples), a piece's radiance is `c alpha + c' M` to first order,
/// where `M = integral over the piece of (s - d/2) sigma exp(-sigma s) ds` is the first
/// moment of its opacity about the sample. `M` is `-sigma^2 d^3 / 12` for thin pieces, but
/// `1/sigma - d/2` for stiff ones (optical depth >> 1), which show the colour of their front:
/// there the midpoint rule is only first order and coarse - fine, sharing the middle sample,
/// does not see it. Emission-absorption models only.
fn placement_error(model: OpticalModel, x: [Sample; 3], pieces: &[Segment; 3], d: f64) -> DVec3 {
    if !matches!(
        model,
        OpticalModel::EmissionAbsorption | OpticalModel::SingleScattering
    ) || (pieces[0].transmittance > STIFF_TRANSMITTANCE
        && pieces[1].transmittance > STIFF_TRANSMITTANCE
        && pieces[2].transmittance > STIFF_TRANSMITTANCE)
    {
        return DVec3::ZERO;
    }
    let c = x.map(|x| visible(x.color));
    let slopes = [
        (c[1] - c[0]) / d,
        (c[2] - c[0]) / (2.0 * d),
        (c[2] - c[1]) / d,
    ];
    let mut front = 1.0;
    let mut e = DVec3::ZERO;
    for k in 0..3 {
        let sigma = x[k].sigma_t as f64;
        let tau = sigma * d;
        let alpha = 1.0 - pieces[k].transmittance;
        let m = if !(sigma > 0.0) {
            0.0
        } else if tau == f64::INFINITY {
            -0.5 * d
        } else if tau < 1e-3 {
            -d * tau * tau / 12.0
        } else {
            (alpha - tau * (1.0 - alpha)) / sigma - 0.5 * alpha * d
        };
        e -= slopes[k] * (m * front);
        front *= pieces[k].transmittance;
    }
    e
}

/// The kinks of the classification along one ray, with the interval between two of them
/// that the last middle value fell in (values change little from step to step).
struct KinkWatch<'a> {
    kinks: &'a [f32],
    /// The number of kinks at or below the interval, and the interval's ends.
    i: usize,
    below: f32,
    above: f32,
}

impl<'a> KinkWatch<'a> {
    fn new(kinks: &'a [f32]) -> Self {
        KinkWatch {
            kinks,
            i: 0,
            below: f32::INFINITY,
            above: f32::NEG_INFINITY,
        }
    }

    /// Whether the values at 1/6, 1/2 and 5/6 of a step, continued as the parabola through
    /// them, cross a kink beyond the samples' own range: a kink, a step of the transfer
    /// function or a thin crossing that no sample sees (false when a value is unknown).
    #[inline(always)]
    fn hides_a_kink(&mut self, [v1, v2, v3]: [f32; 3]) -> bool {
        if self.kinks.is_empty() {
            return false;
        }
        // q(u) = v2 + b u + a u^2 on u in [-1/2, 1/2], with q(-1/3) = v1, q(1/3) = v3; its
        // range there is that of its ends and, when inside, its vertex (|b| < |a|).
        let b = 1.5 * (v3 - v1);
        let a = 4.5 * (v1 + v3 - 2.0 * v2);
        let (q_front, q_back) = (v2 + 0.25 * a - 0.5 * b, v2 + 0.25 * a + 0.5 * b);
        let (mut lo, mut hi) = (q_front.min(q_back), q_front.max(q_back));
        if b.abs() < a.abs() {
            let vertex = v2 - 0.25 * b * b / a;
            lo = lo.min(vertex);
            hi = hi.max(vertex);
        }
        // Most steps lie between two kinks (NaN: false).
        if lo > self.below && hi < self.above {
            return false;
        }
        if !(v1.is_finite() && v2.is_finite() && v3.is_finite()) {
            return false;
        }
        self.locate(v2);
        if lo > self.below && hi < self.above {
            return false;
        }
        let seen_lo = v1.min(v2).min(v3);
        let seen_hi = v1.max(v2).max(v3);
        // A kink strictly between a and b.
        let crosses = |a: f32, b: f32| {
            let i = self.kinks.partition_point(|&k| k <= a);
            self.kinks.get(i).is_some_and(|&k| k < b)
        };
        (lo < seen_lo && crosses(lo, seen_lo)) || (hi > seen_hi && crosses(seen_hi, hi))
    }

    /// Moves the interval to the one holding `v`.
    fn locate(&mut self, v: f32) {
        let k = self.kinks;
        let mut i = self.i.min(k.len());
        while i > 0 && k[i - 1] > v {
            i -= 1;
        }
        while i < k.len() && k[i] <= v {
            i += 1;
        }
        self.i = i;
        self.below = i.checked_sub(1).map_or(f32::NEG_INFINITY, |j| k[j]);
        self.above = k.get(i).copied().unwrap_or(f32::INFINITY);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::integrate::tests::{reference, EA};

    #[test]
    fn the_kink_watch_flags_only_crossings_no_sample_straddles() {
        let mut watch = KinkWatch::new(&[0.5]);
        // Between kinks with room to spare (parabola range 0.295 .. 0.325).
        assert!(!watch.hides_a_kink([0.30, 0.31, 0.32]));
        // The samples straddle the kink: coarse - fine sees it.
        assert!(!watch.hides_a_kink([0.48, 0.52, 0.56]));
        // The parabola reaches 0.519 past the last sample (0.49) at the step's end.
        assert!(watch.hides_a_kink([0.40, 0.44, 0.49]));
        // A thin crossing: every sample below 0.5, the vertex (u = 0.15) at 0.505.
        assert!(watch.hides_a_kink([0.40, 0.495, 0.49]));
        // The same shape a little lower peaks at 0.495: nothing hidden.
        assert!(!watch.hides_a_kink([0.39, 0.485, 0.48]));
        // Unknown values hide nothing; then the watch still works.
        assert!(!watch.hides_a_kink([f32::NAN, 0.495, 0.49]));
        assert!(!watch.hides_a_kink([0.40, f32::INFINITY, 0.49]));
        assert!(watch.hides_a_kink([0.60, 0.505, 0.51]));
        assert!(!KinkWatch::new(&[]).hides_a_kink([0.40, 0.495, 0.49]));
    }

    /// Adaptive at a jump of the extinction and at a stiff ramp to opacity: a bounded
    /// number of samples and a small error. Not asserted: the error estimate, which misses
    /// a jump in the first or last sixth of a step, where coarse and fine put the same
    /// sample (docs/accuracy.md, known limits).
    #[test]
    fn adaptive_does_not_collapse_at_jumps_and_stiff_ramps() {
        let c = Vec3::new(0.9, 0.6, 0.3);
        let bg = Vec3::splat(0.2);
        for (name, sigma, tol) in [
            (
                "jump",
                (|x: f64| if x > 1.3 { 5.0 } else { 0.0 }) as fn(f64) -> f64,
                1e-6,
            ),
            ("stiff ramp", |x: f64| 2e4 * (x - 1.3).max(0.0), 1e-5),
        ] {
            let count = std::cell::Cell::new(0usize);
            let src = |x: f64| {
                count.set(count.get() + 1);
                (c, sigma(x) as f32)
            };
            let mut ad = Accumulator::default();
            let s = MarchSettings {
                integrator: Integrator::Adaptive,
                tolerance: tol,
                ..MarchSettings::exact(EA, Order::FrontToBack, 1.0, 0.0)
            };
            march(&s, 0.0, 3.0, &mut ad, src);
            let samples = count.get();
            let truth = reference(1e-5, 0.0, 3.0, |x: f64| (c, sigma(x) as f32));
            let (a, b) = (ad.finish(bg).0, truth.finish(bg).0);
            let err = (0..4).map(|k| (a[k] - b[k]).abs()).fold(0.0f32, f32::max);
            let est = ad.error_estimate(bg);
            eprintln!("{name}: {samples} samples, error {err:.2e}, estimate {est:.2e}");
            assert!(samples < 400, "{name}: {samples} samples");
            assert!(err < 1e-3, "{name}: error {err}");
        }
    }

    /// Adaptive (largest step 1) on one ray with colour changing along it, against the
    /// reference, and whether the error estimate is within 3x of the true error.
    fn adaptive_against_reference(
        kinks: &[f32],
        tolerance: f64,
        src: impl Fn(f64) -> Sample + Copy,
    ) -> (f32, f32) {
        let mut ad = Accumulator::default();
        let s = MarchSettings {
            integrator: Integrator::Adaptive,
            tolerance,
            kinks,
            ..MarchSettings::exact(EA, Order::FrontToBack, 1.0, 0.0)
        };
        march(&s, 0.0, 3.0, &mut ad, src);
        let truth = reference(1e-4, 0.0, 3.0, src);
        let bg = Vec3::splat(0.2);
        let (a, b) = (ad.finish(bg).0, truth.finish(bg).0);
        let err = (0..4).map(|k| (a[k] - b[k]).abs()).fold(0.0f32, f32::max);
        (err, ad.error_estimate(bg))
    }

    /// Matter that turns opaque within a fraction of a step shows the colour where it
    /// begins. Here it begins at 1.25, between the first and middle samples of the step
    /// [1, 2]: coarse and fine share the opaque middle sample and agree, the placement
    /// estimate sees it and refines.
    #[test]
    fn adaptive_places_the_front_of_stiff_matter() {
        let src = |x: f64| Sample {
            color: Vec3::new((x / 3.0) as f32, 0.5, 1.0 - (x / 3.0) as f32),
            sigma_t: (2e4 * (x - 1.25).max(0.0)) as f32,
            value: f32::NAN,
            step_opacity: f32::NAN,
            source_error: 0.0,
        };
        let (err, est) = adaptive_against_reference(&[], 1e-4, src);
        assert!(err < 1e-4, "error {err}");
        assert!(est < 1e-4, "estimate {est}");
        // The same ray with the colour held constant over the step in front of it: the front
        // is seen as by the midpoint rule, with an error the test above would catch.
        let mut exact = Accumulator::default();
        march(
            &MarchSettings::exact(EA, Order::FrontToBack, 1.0 / 3.0, 0.0),
            0.0,
            3.0,
            &mut exact,
            src,
        );
        let truth = reference(1e-4, 0.0, 3.0, src);
        let bg = Vec3::splat(0.2);
        let (a, b) = (exact.finish(bg).0, truth.finish(bg).0);
        assert!((a[0] - b[0]).abs() > 1e-2, "{a:?} {b:?}");
    }

    /// A thin crossing of a kink that lies between all samples of a step (the value peaks
    /// at 0.31 at x = 1.33, above the kink at 0.3 only for |x - 1.33| < 0.1) is found from
    /// the parabola through the step's values, and only with the kinks given.
    #[test]
    fn adaptive_finds_a_kink_crossing_between_its_samples() {
        let src = |x: f64| {
            let v = 0.31 - (x - 1.33) * (x - 1.33);
            Sample {
                color: Vec3::new(1.0, 0.6, 0.2),
                sigma_t: (2e3 * (v - 0.3).max(0.0)) as f32,
                value: v as f32,
                step_opacity: f32::NAN,
                source_error: 0.0,
            }
        };
        let (blind, _) = adaptive_against_reference(&[], 1e-4, src);
        let (err, est) = adaptive_against_reference(&[0.3], 1e-4, src);
        assert!(blind > 1e-2, "without kinks: error {blind}");
        assert!(err < 1e-4, "with kinks: error {err}");
        assert!(est < 3.0 * err.max(1e-6), "estimate {est}, error {err}");
    }
}
