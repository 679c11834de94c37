//! The optical models of Max 1995 along one ray, composited front to back (with early
//! termination) or back to front, by one of five integrators (`[render] integrator`,
//! docs/accuracy.md):
//! - `exact`: the exact solution per segment of constant extinction `sigma_t` and source
//!   colour `c` taken at the segment's midpoint (second order in the step);
//! - `riemann`: the same per-segment formula with the sample at the segment's front, the
//!   lattice point `t0 + k step` (VTK's opacity-corrected compositing; first order);
//! - `preintegrated`: Engel, Kraus, Ertl 2001: the value is linear between the lattice
//!   points, and the segment's colour and opacity come from a table over (front value,
//!   back value) built once per frame ([`PreintegrationTable`]);
//! - `adaptive`: step tripling of `exact` per ray, to a tolerance, with a signed, linearly
//!   propagated estimate of the pixel's error ([`Accumulator::error_estimate`]);
//! - `reference`: `exact` on [`REFERENCE_SUBSTEPS`] sub-segments of every step.
//!
//! Each model turns a segment into a [`Segment`]: premultiplied radiance it adds and the
//! factor by which it attenuates what lies behind it:
//! - emission-absorption: `alpha = -expm1(-sigma_t dt)`, adds `c alpha`, keeps `1 - alpha`;
//! - emission only: adds `c sigma_t dt`, keeps everything (`I = I0 + integral of g`); an
//!   infinite `sigma_t` (opacity exactly 1) is opaque matter: adds `c`, keeps nothing;
//! - absorption only: adds nothing, keeps `exp(-sigma_t dt)` (`I = I0 exp(-tau)`).
//!
//! This is unconditionally stable: `sigma_t -> 0` gives `c sigma_t dt` without
//! cancellation, `sigma_t = inf` gives `alpha = 1`, and nothing produces NaN for finite or
//! infinite non-negative inputs (NaN extinction is transparent, a non-finite or negative
//! colour counts as black). Accumulators are f64 so that 10^7 tiny segments on one ray
//! keep their sum (an f32 `1 - alpha` would round to 1 and stop attenuating); pixels
//! saturate at `f32::MAX`.

mod adaptive;
mod fixed;
mod preintegrated;
mod segment;
pub mod shadow;

pub use preintegrated::{PreintegrationTable, TABLE_RESOLUTION};
pub use segment::{Accumulator, Segment};

use adaptive::march_adaptive;
use fixed::march_fixed;
use preintegrated::march_preintegrated;
use segment::visible;

use crate::render::settings::{Integrator, OpticalModel, Order};
use crate::simd::{lanes_in, LANES};
use crate::transfer::{opacity, TransferFunction};
use glam::{DVec3, Vec3};

/// Sub-segments per step of the `reference` integrator.
pub const REFERENCE_SUBSTEPS: u32 = 16;

/// How the volume part of a ray interval is integrated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarchSettings<'a> {
    pub model: OpticalModel,
    pub order: Order,
    /// Segment length in world units (the largest step, for `adaptive`).
    pub step: f64,
    /// Front to back: stop when the transmittance falls below this.
    pub early_termination: f64,
    pub integrator: Integrator,
    /// `adaptive`: the error allowed over the interval, in radiance units.
    pub tolerance: f64,
    /// `preintegrated`: the frame's table (built for this `step` and `model`); without it
    /// the integrator falls back to `exact`.
    pub table: Option<&'a PreintegrationTable>,
    /// `adaptive`: the values at which the classification may not be smooth (sorted;
    /// [`crate::transfer::TransferFunction::kinks`] and the scalar clip's ends), to find
    /// kinks and steps that lie between a step's samples.
    pub kinks: &'a [f32],
}

impl MarchSettings<'_> {
    /// The settings for `[a, b]`, a part of an interval `[t0, t1]` marched piece by piece:
    /// `adaptive`'s tolerance (the error allowed over the whole interval) shrinks to the
    /// part's share of the length, so the pieces together keep the interval's budget.
    pub fn part(&self, a: f64, b: f64, t0: f64, t1: f64) -> Self {
        let share = ((b - a) / (t1 - t0)).clamp(0.0, 1.0);
        MarchSettings {
            tolerance: self.tolerance * if share.is_finite() { share } else { 1.0 },
            ..*self
        }
    }

    /// The foundation's settings: `exact`, with no table.
    pub fn exact(model: OpticalModel, order: Order, step: f64, early_termination: f64) -> Self {
        MarchSettings {
            model,
            order,
            step,
            early_termination,
            integrator: Integrator::Exact,
            tolerance: 1e-3,
            table: None,
            kinks: &[],
        }
    }
}

/// What a source gives at a ray distance: colour and extinction of the classified (and
/// shaded) sample, the scalar value (NaN when unknown; `preintegrated` needs it), and the
/// opacity `1 - exp(-sigma_t step)` of a segment of the nominal step
/// ([`MarchSettings::step`]) when the source has it tabulated
/// ([`crate::transfer::ClassTable`]; NaN when unknown), which spares `exact` and `riemann`
/// the `exp` of their full-length segments, and a bound of the colour's own error (single
/// scattering's light transmittance, [`shadow`]; 0 when exact), which `adaptive` adds to
/// its estimate. A `(colour, sigma_t)` pair converts into one with an unknown value and
/// opacity and an exact colour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    pub color: Vec3,
    pub sigma_t: f32,
    pub value: f32,
    pub step_opacity: f32,
    pub source_error: f32,
}

impl From<(Vec3, f32)> for Sample {
    #[inline]
    fn from((color, sigma_t): (Vec3, f32)) -> Self {
        Sample {
            color,
            sigma_t,
            value: f32::NAN,
            step_opacity: f32::NAN,
            source_error: 0.0,
        }
    }
}

/// The segments of `[t0, t1]`: `step` long from `t0`, the last one shorter; each as
/// (midpoint distance, length).
pub fn segments(t0: f64, t1: f64, step: f64) -> impl DoubleEndedIterator<Item = (f64, f64)> {
    (0..segment_count(t0, t1, step)).filter_map(move |k| segment(t0, t1, step, k))
}

/// How many segments [`segments`] cuts `[t0, t1]` into.
#[inline]
pub fn segment_count(t0: f64, t1: f64, step: f64) -> u64 {
    ((t1 - t0) / step).ceil().max(1.0) as u64
}

/// Segment `k` of [`segments`] (None if it is empty).
#[inline]
pub fn segment(t0: f64, t1: f64, step: f64, k: u64) -> Option<(f64, f64)> {
    let (tm, dt) = segment_or_empty(t0, t1, step, k as f64);
    (dt > 0.0).then_some((tm, dt))
}

/// Segment `k` (a whole number) as [`segment`] cuts it, also when it is empty (a length
/// that is not > 0).
#[inline(always)]
pub fn segment_or_empty(t0: f64, t1: f64, step: f64, k: f64) -> (f64, f64) {
    let ta = t0 + k * step;
    let tb = (ta + step).min(t1);
    (0.5 * (ta + tb), tb - ta)
}

/// Integrates `[t0, t1]` into `acc` (behind what it holds, for front to back; in front
/// of it, for back to front). `source(t)` gives the colour and extinction at distance
/// `t` (and the value, for `preintegrated`). Returns false when early termination stopped
/// the ray.
pub fn march<S: Into<Sample>>(
    s: &MarchSettings,
    t0: f64,
    t1: f64,
    acc: &mut Accumulator,
    source: impl Fn(f64) -> S,
) -> bool {
    march_in(s, t0, t1, None, acc, source)
}

/// [`march`], where only the parts of `[t0, t1]` inside `runs` (sorted, disjoint; None: all
/// of it) can be non-empty (empty-space skipping, [`crate::render::skip`]). The fixed-step integrators
/// keep the lattice of `[t0, t1]` and take only the segments whose sample may lie in a run, so
/// the result is bit-identical to marching everything; `adaptive` and `preintegrated` march
/// each run on its own.
pub fn march_in<S: Into<Sample>>(
    s: &MarchSettings,
    t0: f64,
    t1: f64,
    runs: Option<&[(f64, f64)]>,
    acc: &mut Accumulator,
    source: impl Fn(f64) -> S,
) -> bool {
    march_source(s, t0, t1, runs, acc, &FnSource(source))
}

/// A ray's integrand: the [`Sample`] at a ray distance, and optionally the segments of a
/// block of them.
pub trait Source {
    fn at(&self, t: f64) -> Sample;

    /// Whether [`Source::segments`] is cheaper than [`LANES`] calls of [`Source::at`]. Then
    /// the fixed-step integrators take their samples in blocks, up to `LANES - 1` of them
    /// past early termination (which composites none of them, so no pixel changes).
    fn batched(&self) -> bool {
        false
    }

    /// A split frame's part ([`crate::render::brick`]): of the `n` samples at the ray
    /// distances `at(k)`, the run whose points its brick owns (None: all of them).
    #[inline(always)]
    fn owned_run(&self, _n: u64, _at: &dyn Fn(u64) -> f64) -> Option<std::ops::Range<u64>> {
        None
    }

    /// Whether the point at ray distance `t` (a surface's) is this part's.
    #[inline(always)]
    fn owns(&self, _t: f64) -> bool {
        true
    }

    /// The segment of `model` of the sample at each distance `ts[j]`, `dts[j]` long (lanes
    /// whose length is not > 0 are not used), bit-identical to [`segment_for`] of
    /// [`Source::at`].
    #[inline(always)]
    fn segments(
        &self,
        ts: &[f64; LANES],
        dts: &[f64; LANES],
        model: OpticalModel,
        tabulated: Option<f64>,
        out: &mut [Segment; LANES],
    ) {
        segments_left(self, 0, out, ts, dts, model, tabulated)
    }
}

/// A block's segments `out` with the lanes not `done` (bit j for lane j) and of a length > 0
/// filled in from [`segment_for`] of [`Source::at`]: what a [`Source::segments`] leaves to
/// the scalar path.
#[inline(always)]
pub fn segments_left<S: Source + ?Sized>(
    source: &S,
    done: u32,
    out: &mut [Segment; LANES],
    ts: &[f64; LANES],
    dts: &[f64; LANES],
    model: OpticalModel,
    tabulated: Option<f64>,
) {
    for j in lanes_in(!done & ((1 << LANES) - 1)) {
        if dts[j] > 0.0 {
            out[j] = segment_for(model, source.at(ts[j]), dts[j], tabulated);
        }
    }
}

/// A closure as a [`Source`] (not batched).
struct FnSource<F>(F);

impl<S: Into<Sample>, F: Fn(f64) -> S> Source for FnSource<F> {
    #[inline(always)]
    fn at(&self, t: f64) -> Sample {
        (self.0)(t).into()
    }
}

/// [`march_in`] of a [`Source`]. The fixed-step integrators' march is always inlined, so
/// that a renderer's per-ray loop compiled for AVX2 takes it with it; the others are
/// [`march_variable`].
#[inline(always)]
pub fn march_source(
    s: &MarchSettings,
    t0: f64,
    t1: f64,
    runs: Option<&[(f64, f64)]>,
    acc: &mut Accumulator,
    source: &impl Source,
) -> bool {
    if !(t1 > t0) {
        return true;
    }
    // The step and the sample's place in each segment: one inlined `march_fixed` for all.
    let (step, at) = match s.integrator {
        Integrator::Exact => (s.step, 0.5),
        Integrator::Reference => (s.step / REFERENCE_SUBSTEPS as f64, 0.5),
        Integrator::Riemann => (s.step, 0.0),
        Integrator::Preintegrated if s.table.is_none() => (s.step, 0.5),
        _ => return march_variable(s, (t0, t1), runs, acc, source),
    };
    march_fixed(s, step, at, t0, t1, runs, acc, source)
}

/// [`march_source`] of the adaptive and preintegrated integrators (`t1 > t0`); with `runs`,
/// each run on its own.
fn march_variable(
    s: &MarchSettings,
    (t0, t1): (f64, f64),
    runs: Option<&[(f64, f64)]>,
    acc: &mut Accumulator,
    source: &impl Source,
) -> bool {
    match (s.integrator, s.order) {
        _ if runs.is_some() => {
            let clipped = runs
                .into_iter()
                .flatten()
                .map(|&(a, b)| (a.max(t0), b.min(t1)))
                .filter(|(a, b)| b > a);
            // Each run gets its share of the error budget (all of it goes to the runs: the
            // rest of the interval is empty).
            let visible: f64 = clipped.clone().map(|(a, b)| b - a).sum();
            let part = |a: f64, b: f64| s.part(a, b, 0.0, visible);
            match s.order {
                Order::FrontToBack => {
                    for (a, b) in clipped {
                        if !march_source(&part(a, b), a, b, None, acc, source) {
                            return false;
                        }
                    }
                }
                Order::BackToFront => {
                    for (a, b) in clipped.rev() {
                        march_source(&part(a, b), a, b, None, acc, source);
                    }
                }
            }
            true
        }
        (_, Order::FrontToBack) => match s.integrator {
            Integrator::Preintegrated => march_preintegrated(s, t0, t1, acc, source),
            _ => march_adaptive(s, t0, t1, acc, source),
        },
        (_, Order::BackToFront) => {
            // Integrated front to back on its own, then put in front of what is behind.
            let local_settings = MarchSettings {
                early_termination: 0.0,
                order: Order::FrontToBack,
                ..*s
            };
            let mut local = Accumulator::default();
            match s.integrator {
                Integrator::Preintegrated => {
                    march_preintegrated(&local_settings, t0, t1, &mut local, source)
                }
                _ => march_adaptive(&local_settings, t0, t1, &mut local, source),
            };
            acc.push_front_all(&local);
            true
        }
    }
}

/// The length the sources' tabulated opacity ([`Sample::step_opacity`]) is for, with
/// `integrator` at `step`: the step of the fixed-step integrators, a third of it for
/// `adaptive` (the pieces of a full step); None for the others.
pub fn tabulated_length(integrator: Integrator, step: f64) -> Option<f64> {
    match integrator {
        Integrator::Exact | Integrator::Riemann => Some(step),
        Integrator::Adaptive => Some(step / 3.0),
        Integrator::Preintegrated | Integrator::Reference => None,
    }
}

/// Whether a segment of length `dt` takes its sample's tabulated opacity: `dt` is within
/// 1e-9 of the `tabulated` length and the model is emission-absorption.
#[inline]
fn tabulates(model: OpticalModel, dt: f64, tabulated: Option<f64>) -> bool {
    tabulated.is_some_and(|l| (dt - l).abs() <= 1e-9 * l)
        && matches!(
            model,
            OpticalModel::EmissionAbsorption | OpticalModel::SingleScattering
        )
}

/// The segment of `model` of sample `x` over `dt`, from its tabulated opacity where `dt` is
/// the `tabulated` length (`tabulates`, `segment_of`).
#[inline(always)]
pub fn segment_for(model: OpticalModel, x: Sample, dt: f64, tabulated: Option<f64>) -> Segment {
    segment_of(model, x, dt, tabulates(model, dt, tabulated))
}

/// The segment of sample `x` over `dt`: from its tabulated opacity where [`tabulates`]
/// says so (and the sample has one), else [`Segment::new`].
#[inline]
fn segment_of(model: OpticalModel, x: Sample, dt: f64, table: bool) -> Segment {
    if table && x.step_opacity >= 0.0 {
        Segment::absorbing(x.color, x.step_opacity as f64)
    } else {
        Segment::new(model, x.color, x.sigma_t, dt)
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    pub(super) const EA: OpticalModel = OpticalModel::EmissionAbsorption;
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
            assert!(
                (acc.radiance - want).length() < 1e-7,
                "{n}: {:?} vs {want:?}",
                acc.radiance
            );
        }
    }

    #[test]
    fn front_to_back_equals_back_to_front() {
        let segs: Vec<Segment> = (0..50)
            .map(|k| {
                Segment::new(
                    EA,
                    Vec3::new(0.1 * (k % 7) as f32, 0.5, 1.0),
                    0.3 * (k % 5) as f32,
                    0.2,
                )
            })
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
        assert_eq!(
            (a.radiance, a.transmittance),
            (DVec3::ZERO, (-0.5f64).exp())
        );
    }

    #[test]
    fn extreme_extinctions_stay_finite() {
        for sigma in [0.0, 1e-30, 1e-8, 1.0, 1e3, 1e30, f32::INFINITY, f32::NAN] {
            for model in [EA, OpticalModel::Absorption] {
                let mut acc = Accumulator::default();
                acc.push_back(Segment::new(model, Vec3::ONE, sigma, 0.5), 0.0);
                let (rgba, _) = acc.finish(Vec3::splat(0.25));
                assert!(
                    rgba.iter().all(|v| v.is_finite() && *v >= 0.0),
                    "{sigma}: {rgba:?}"
                );
                assert!(acc.transmittance >= 0.0 && acc.transmittance <= 1.0);
            }
        }
        let tiny = Segment::new(EA, Vec3::ONE, 1e-8, 2.0);
        assert!((tiny.radiance.x / 2e-8 - 1.0).abs() < 1e-7);
    }

    /// The `reference` integral (emission-absorption, front to back) of `source` over
    /// `[t0, t1]` at `step`.
    pub(super) fn reference<S: Into<Sample>>(
        step: f64,
        t0: f64,
        t1: f64,
        source: impl Fn(f64) -> S,
    ) -> Accumulator {
        let mut acc = Accumulator::default();
        let s = MarchSettings {
            integrator: Integrator::Reference,
            ..MarchSettings::exact(EA, Order::FrontToBack, step, 0.0)
        };
        march(&s, t0, t1, &mut acc, source);
        acc
    }

    pub(super) fn tf(nodes: &[(f64, f64)]) -> TransferFunction {
        use crate::transfer::{Opacity, Piecewise};
        let color: Vec<(f64, [f64; 3])> = nodes
            .iter()
            .map(|&(x, _)| (x, [x.clamp(0.0, 1.0), 0.5, 1.0 - x.clamp(0.0, 1.0)]))
            .collect();
        let opacity: Vec<(f64, [f64; 1])> = nodes.iter().map(|&(x, a)| (x, [a])).collect();
        TransferFunction::new(
            Piecewise::new(&color).unwrap(),
            Opacity::PerUnitDistance {
                opacity: Piecewise::new(&opacity).unwrap(),
                unit_distance: 1.0,
            },
        )
    }
}
