//! Light transmittance along a shadow ray with its error under control: the optical depth
//! of an absorption-only ray integrated by `adaptive`'s step tripling to an absolute error in
//! the transmittance (single scattering, `integrator = "adaptive"` and `"reference"`).

use super::*;

/// The transmittance `exp(-integral of sigma)` over `[t0, t1]` and the estimate of its
/// absolute error, by [`march_adaptive`] of the absorption model to `tolerance` (in
/// transmittance) with largest step `step`. `sigma(t)` gives the extinction and the value
/// at distance `t` (the value for the `kinks` watch; NaN when unknown). The march stops
/// once the transmittance is below `tolerance`: what lies behind can change it by less.
pub fn transmittance_adaptive(
    step: f64,
    tolerance: f64,
    kinks: &[f32],
    (t0, t1): (f64, f64),
    sigma: impl Fn(f64) -> (f32, f32),
) -> (f64, f64) {
    if !(t1 > t0) {
        return (1.0, 0.0);
    }
    let s = MarchSettings {
        model: OpticalModel::Absorption,
        order: Order::FrontToBack,
        step,
        early_termination: tolerance,
        integrator: Integrator::Adaptive,
        tolerance,
        table: None,
        kinks,
    };
    let mut acc = Accumulator::default();
    let source = FnSource(|t: f64| {
        let (sigma_t, value) = sigma(t);
        Sample {
            color: Vec3::ZERO,
            sigma_t,
            value,
            step_opacity: f32::NAN,
            source_error: 0.0,
        }
    });
    let finished = march_adaptive(&s, t0, t1, &mut acc, &source);
    let t = acc.transmittance;
    // A stopped march leaves at most its transmittance unaccounted for.
    let error = (t * acc.err_depth).abs() + if finished { 0.0 } else { t };
    (t, if error.is_finite() { error } else { 1.0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The transmittance of a smooth extinction, of a jump of the classification (a kink at
    /// the value 1.3, the value along the ray being x: how shadow rays see a vertical step of
    /// the transfer function), and of a ray that turns opaque, against the closed form:
    /// within the tolerance, with an estimate that covers the error; the jump to a floor set
    /// by the smallest step. (A jump the kinks do not announce can fall in the last sixth of
    /// a step and be missed: docs/accuracy.md.)
    #[test]
    fn adaptive_transmittance_meets_its_tolerance() {
        // Name, extinction, its integral over [0, 3], kinks.
        type Case = (&'static str, fn(f64) -> f64, f64, &'static [f32]);
        let cases: [Case; 3] = [
            (
                "gaussian",
                |x| 2.0 * (-(x - 1.5) * (x - 1.5) / 0.18).exp(),
                {
                    // integral of 2 exp(-(x-1.5)^2 / 0.18) over [0, 3]: 2 sqrt(0.18 pi) erf(...)
                    let a = (0.18f64 * std::f64::consts::PI).sqrt();
                    2.0 * a * erf(1.5 / 0.18f64.sqrt())
                },
                &[],
            ),
            (
                "jump",
                |x| if x > 1.3 { 0.7 } else { 0.1 },
                0.1 * 1.3 + 0.7 * 1.7,
                &[1.3],
            ),
            ("ramp", |x| 4.0 * x, 4.0 * 4.5, &[]),
        ];
        for (name, sigma, depth, kinks) in cases {
            for tol in [1e-3, 1e-5, 1e-7] {
                let count = std::cell::Cell::new(0);
                let (t, e) = transmittance_adaptive(1.0, tol, kinks, (0.0, 3.0), |x| {
                    count.set(count.get() + 1);
                    let value = if kinks.is_empty() { f32::NAN } else { x as f32 };
                    (sigma(x) as f32, value)
                });
                let truth = (-depth).exp();
                let err = (t - truth).abs();
                eprintln!(
                    "{name} tol {tol:e}: error {err:.2e}, estimate {e:.2e}, {} samples",
                    count.get()
                );
                if name == "jump" {
                    // Resolved to the smallest step (step / 1024), where the samples of the
                    // step holding it can all fall on one side: a floor of 7.3e-6, which the
                    // estimate does not see.
                    assert!(err <= (2.0 * tol).max(1e-5), "{name} {tol}: error {err:e}");
                    continue;
                }
                assert!(err <= 2.0 * tol, "{name} {tol}: error {err:e}");
                assert!(err <= 3.0 * e.max(1e-12), "{name} {tol}: {err:e} vs {e:e}");
            }
        }
    }

    fn erf(x: f64) -> f64 {
        // Abramowitz-Stegun 7.1.26 is too coarse here: sum the Taylor series.
        let mut sum = 0.0;
        let mut term = x;
        for n in 0..60 {
            sum += term / (2 * n + 1) as f64;
            term *= -x * x / (n + 1) as f64;
        }
        sum * 2.0 / std::f64::consts::PI.sqrt()
    }
}
