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
/// the `exp` of their full-length segments. A `(colour, sigma_t)` pair converts into one
/// with an unknown value and opacity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    pub color: Vec3,
    pub sigma_t: f32,
    pub value: f32,
    pub step_opacity: f32,
}

impl From<(Vec3, f32)> for Sample {
    #[inline]
    fn from((color, sigma_t): (Vec3, f32)) -> Self {
        Sample {
            color,
            sigma_t,
            value: f32::NAN,
            step_opacity: f32::NAN,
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
fn segment(t0: f64, t1: f64, step: f64, k: u64) -> Option<(f64, f64)> {
    let (tm, dt) = segment_or_empty(t0, t1, step, k as f64);
    (dt > 0.0).then_some((tm, dt))
}

/// Segment `k` (a whole number) as [`segment`] cuts it, also when it is empty (a length
/// that is not > 0).
#[inline(always)]
fn segment_or_empty(t0: f64, t1: f64, step: f64, k: f64) -> (f64, f64) {
    let ta = t0 + k * step;
    let tb = (ta + step).min(t1);
    (0.5 * (ta + tb), tb - ta)
}

/// The numbers of the segments of `[t0, t1]` whose sample may lie in one of `runs` (sorted,
/// disjoint), as merged ranges; one segment of slack on each side of a run.
#[inline(always)]
fn lattice_ranges(
    t0: f64,
    t1: f64,
    step: f64,
    runs: &[(f64, f64)],
) -> smallvec::SmallVec<[std::ops::Range<u64>; 8]> {
    let n = segment_count(t0, t1, step);
    let mut out: smallvec::SmallVec<[std::ops::Range<u64>; 8]> = smallvec::SmallVec::new();
    for &(ra, rb) in runs {
        if !(rb >= t0 && ra <= t1) {
            continue;
        }
        let k = |t: f64| ((t - t0) / step).floor().clamp(0.0, n as f64) as u64;
        let (a, b) = (k(ra).saturating_sub(1), (k(rb) + 2).min(n));
        match out.last_mut() {
            Some(last) if last.end >= a => last.end = last.end.max(b),
            _ if a < b => out.push(a..b),
            _ => {}
        }
    }
    out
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
/// of it) can be non-empty (empty-space skipping, src/accel.rs). The fixed-step integrators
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

/// Fixed steps of `step` with the sample at `at` (0 = front, 0.5 = midpoint) of each; with
/// `runs`, only the segments [`lattice_ranges`] picks.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn march_fixed(
    s: &MarchSettings,
    step: f64,
    at: f64,
    t0: f64,
    t1: f64,
    runs: Option<&[(f64, f64)]>,
    acc: &mut Accumulator,
    source: &impl Source,
) -> bool {
    let tabulated = tabulated_step(s, step);
    let segment = |k: u64| {
        let (tm, dt) = segment(t0, t1, step, k)?;
        let ts = sample_distance(tm, dt, at);
        Some((segment_for(s.model, source.at(ts), dt, tabulated), ts))
    };
    match s.order {
        Order::FrontToBack => {
            let batched = source.batched();
            let mut front = |range: std::ops::Range<u64>| {
                if batched {
                    // The loop around the source's vector kernel, compiled for the CPU's
                    // vector instructions too.
                    #[cfg(target_arch = "x86_64")]
                    if crate::simd::avx2() {
                        // SAFETY: the CPU has AVX2.
                        return unsafe {
                            march_blocks_avx2(s, step, at, (t0, t1), range, acc, source)
                        };
                    }
                    return march_blocks(
                        s,
                        step,
                        at,
                        (t0, t1),
                        range,
                        acc,
                        source,
                        composite_block,
                    );
                }
                for k in range {
                    if let Some((seg, ts)) = segment(k) {
                        acc.push_back(seg, ts);
                        if acc.transmittance < s.early_termination {
                            return false;
                        }
                    }
                }
                true
            };
            // Without runs, one range: no list of ranges to build and walk.
            match runs {
                None => front(0..segment_count(t0, t1, step)),
                Some(runs) => lattice_ranges(t0, t1, step, runs).into_iter().all(front),
            }
        }
        Order::BackToFront => {
            let ranges = match runs {
                None => smallvec::smallvec![0..segment_count(t0, t1, step)],
                Some(runs) => lattice_ranges(t0, t1, step, runs),
            };
            for range in ranges.into_iter().rev() {
                for (seg, ts) in range.rev().filter_map(segment) {
                    acc.push_front(seg, ts);
                }
            }
            true
        }
    }
}

/// Where the sample of the segment of midpoint `tm` and length `dt` sits, at `at` of it (0 =
/// front, 0.5 = midpoint); one formula for both of [`march_fixed`]'s walks, so the blocks take
/// the same samples.
#[inline(always)]
fn sample_distance(tm: f64, dt: f64, at: f64) -> f64 {
    tm + (at - 0.5) * dt
}

/// The length whose segments take the source's tabulated opacity, marching at `step`: the
/// nominal step's full-length segments.
#[inline]
fn tabulated_step(s: &MarchSettings, step: f64) -> Option<f64> {
    (step == s.step).then_some(step)
}

/// [`march_blocks`] compiled for AVX2 (no FMA, so the same IEEE operations as without:
/// Rust never fuses a multiply and an add on its own).
///
/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn march_blocks_avx2(
    s: &MarchSettings,
    step: f64,
    at: f64,
    interval: (f64, f64),
    range: std::ops::Range<u64>,
    acc: &mut Accumulator,
    source: &impl Source,
) -> bool {
    let composite = |acc: &mut Accumulator, block: &Block, et| {
        // SAFETY: the CPU has AVX2.
        unsafe { composite_block_avx2(acc, block, et) }
    };
    march_blocks(s, step, at, interval, range, acc, source, composite)
}

/// [`march_fixed`]'s segments `range` of `[t0, t1]` front to back, in blocks of [`LANES`]
/// from [`Source::segments`]; past the range's end a block repeats the last sample with no
/// length, which the source need not take and which is not composited. `composite` is
/// [`composite_block`] or a vector version of it.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn march_blocks(
    s: &MarchSettings,
    step: f64,
    at: f64,
    (t0, t1): (f64, f64),
    range: std::ops::Range<u64>,
    acc: &mut Accumulator,
    source: &impl Source,
    composite: impl Fn(&mut Accumulator, &Block, f64) -> bool,
) -> bool {
    let tabulated = tabulated_step(s, step);
    let mut k = range.start;
    let mut block = Block {
        segments: [Segment::EMPTY; LANES],
        ts: [0.0; LANES],
        dts: [0.0; LANES],
        n: 0,
    };
    // Lane j's offset from the block's first segment, as f64: the sums with the first's
    // number are the whole numbers `(k + j) as f64` is (below 2^53), without converting
    // a u64 per lane.
    const OFFSETS: [f64; LANES] = {
        let mut o = [0.0; LANES];
        let mut j = 0;
        while j < LANES {
            o[j] = j as f64;
            j += 1;
        }
        o
    };
    while k < range.end {
        let n = (range.end - k).min(LANES as u64) as usize;
        let (first, last) = (k as f64, (n - 1) as f64);
        let Block {
            segments,
            ts,
            dts,
            n: count,
        } = &mut block;
        for j in 0..LANES {
            let (tm, dt) = segment_or_empty(t0, t1, step, first + OFFSETS[j].min(last));
            (ts[j], dts[j]) = (sample_distance(tm, dt, at), dt);
        }
        // Past the range: the last sample again, of no length (so not used).
        dts[n..].fill(0.0);
        *count = n;
        source.segments(ts, dts, s.model, tabulated, segments);
        if !composite(acc, &block, s.early_termination) {
            return false;
        }
        k += n as u64;
    }
    true
}

/// One of [`march_blocks`]' blocks: the segments of the samples at the ray distances `ts`,
/// `dts` long, of which the first `n` are the range's.
struct Block {
    segments: [Segment; LANES],
    ts: [f64; LANES],
    dts: [f64; LANES],
    n: usize,
}

/// Composites `block` behind `acc`, one segment at a time, those of a length > 0 (what
/// `segment` keeps); false where the transmittance falls below `early_termination` (the
/// segments after it are left).
#[inline(always)]
fn composite_block(acc: &mut Accumulator, block: &Block, early_termination: f64) -> bool {
    let Block {
        segments,
        ts,
        dts,
        n,
    } = block;
    for (j, &segment) in segments[..*n].iter().enumerate() {
        if dts[j] > 0.0 {
            acc.push_back(segment, ts[j]);
            if acc.transmittance < early_termination {
                return false;
            }
        }
    }
    true
}

/// [`composite_block`] with the radiance in one AVX2 register and the transmittance in
/// another (broadcast) where every segment is long, once the ray's depth is known: per segment
/// one multiply of the whole segment by the transmittance, one add, one multiply of the
/// transmittance and its test. Per channel the same IEEE operations as
/// [`Accumulator::push_back`]; an empty segment (radiance 0, transmittance 1), which
/// `push_back` passes over, adds 0 to a radiance that is never -0 and multiplies the
/// transmittance by 1, so the bits are the same.
///
/// # Safety
/// The CPU has AVX2. Always inlined, without a target feature of its own (which would let
/// the compiler leave it out of line): its caller is compiled for AVX2
/// ([`march_blocks_avx2`]).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn composite_block_avx2(
    acc: &mut Accumulator,
    block: &Block,
    early_termination: f64,
) -> bool {
    use std::arch::x86_64::*;
    let Block {
        segments,
        ts,
        dts,
        n,
    } = block;
    let segments = &segments[..*n];
    // The lanes of a length > 0, by two vector compares (the per-lane fold of
    // `TableLanes::with_extinction`, which is cold, costs the dense frame 4% more here).
    // SAFETY: `dts` holds 8 f64.
    let long = unsafe {
        let zero = _mm256_setzero_pd();
        let lo = _mm256_cmp_pd::<_CMP_GT_OQ>(_mm256_loadu_pd(dts.as_ptr()), zero);
        let hi = _mm256_cmp_pd::<_CMP_GT_OQ>(_mm256_loadu_pd(dts.as_ptr().add(4)), zero);
        (_mm256_movemask_pd(hi) << 4 | _mm256_movemask_pd(lo)) as u32
    };
    let all = (1u32 << segments.len()) - 1;
    if long & all != all {
        return composite_block(acc, block, early_termination);
    }
    // Before the ray's depth is known (the transmittance is still 1), the empty segments,
    // which `push_back` passes over ([`Segment::is_empty`]: radiance 0, transmittance 1),
    // are found by one vector compare each; the first other one
    // gives the depth. (A loop, not `position` with a closure: a library function the
    // compiler may leave out of line, compiled without AVX2.)
    let mut first = 0;
    if acc.depth == f64::INFINITY {
        let empty = _mm256_setr_pd(0.0, 0.0, 0.0, 1.0);
        let mut j = 0;
        loop {
            let Some(segment) = segments.get(j) else {
                return true;
            };
            // SAFETY: a Segment is four f64 (`Segment::as_f64s`).
            let s = unsafe { _mm256_loadu_pd(segment.as_f64s().as_ptr()) };
            if _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_EQ_OQ>(s, empty)) != 0b1111 {
                break;
            }
            j += 1;
        }
        acc.push_back(segments[j], ts[j]);
        if acc.transmittance < early_termination {
            return false;
        }
        first = j + 1;
    }
    let r = acc.radiance;
    let mut radiance = _mm256_setr_pd(r.x, r.y, r.z, 0.0);
    let mut transmittance = _mm256_set1_pd(acc.transmittance);
    let mut alive = true;
    for segment in &segments[first..] {
        // SAFETY: a Segment is four f64 (`Segment::as_f64s`).
        let s = unsafe { _mm256_loadu_pd(segment.as_f64s().as_ptr()) };
        radiance = _mm256_add_pd(radiance, _mm256_mul_pd(s, transmittance));
        transmittance = _mm256_mul_pd(transmittance, _mm256_permute4x64_pd::<0xff>(s));
        if _mm256_cvtsd_f64(transmittance) < early_termination {
            alive = false;
            break;
        }
    }
    let mut out = [0.0; 4];
    // SAFETY: 4 f64.
    unsafe { _mm256_storeu_pd(out.as_mut_ptr(), radiance) };
    acc.radiance = DVec3::new(out[0], out[1], out[2]);
    acc.transmittance = _mm256_cvtsd_f64(transmittance);
    alive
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

/// Pre-integrated segments between the lattice points `t0 + k step`, front to back.
fn march_preintegrated(
    s: &MarchSettings,
    t0: f64,
    t1: f64,
    acc: &mut Accumulator,
    source: &impl Source,
) -> bool {
    let table = s.table.expect("checked by march");
    let mut front = source.at(t0).value;
    for (tm, dt) in segments(t0, t1, s.step) {
        let tb = tm + 0.5 * dt;
        let back = source.at(tb).value;
        let seg = if (dt - s.step).abs() <= 1e-9 * s.step {
            table.lookup(front, back)
        } else {
            table.ramp(front, back, dt)
        };
        acc.push_back(seg, tm);
        if acc.transmittance < s.early_termination {
            return false;
        }
        front = back;
    }
    true
}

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
fn march_adaptive(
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
                acc.push_back(
                    Segment::new(s.model, x.color, x.sigma_t, rest),
                    t + 0.5 * rest,
                );
                let cube = (rest / last_h).powi(3);
                acc.add_step_error(before, e_radiance * cube, e_depth * cube);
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
            OpticalModel::EmissionAbsorption | OpticalModel::SingleScattering => {
                Segment::absorbing(color, opacity(tau))
            }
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
fn visible(color: Vec3) -> DVec3 {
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
    /// scales all light from behind it by (1 - d).
    pub fn error_estimate(&self, background: Vec3) -> f32 {
        let total = self.radiance + background.as_dvec3() * self.transmittance;
        let d_color = self.err_radiance - total * self.err_depth + self.err_depth_radiance;
        let d_alpha = self.transmittance * self.err_depth;
        let e = d_color.abs().max_element().max(d_alpha.abs());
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

/// Value nodes of the pre-integration table (the table has this many squared entries).
pub const TABLE_RESOLUTION: usize = 512;

/// Optical depths at or above this are taken as infinite.
const TAU_MAX: f64 = 1e30;

/// A pre-integrated transfer function (Engel, Kraus, Ertl 2001) for one segment length and
/// optical model: entry (i, j) is the segment of length `step` along which the value goes
/// linearly from node `s_i` to node `s_j`, with emission and self-attenuation inside it.
///
/// The value axis spans the transfer function's nodes in `n` equally spaced nodes; between
/// two nodes, extinction and colour are linear (so a vertical step of the transfer
/// function becomes a ramp one node spacing wide). A ramp over `d` value bins crosses each
/// bin in `step / d`, so the entries of one `d` are compositions of a sliding window of
/// `d` bin pieces; each window is two precomputed block folds (van Herk / Gil-Werman),
/// which builds the table incrementally in O(n^2) (Lum, Wilson, Ma 2004 build it
/// incrementally too, with an approximation of the attenuation this does not need).
/// A lookup's optical depth is exact for the table's transfer function, from the integral
/// of the extinction over the value (`step (F(back) - F(front)) / (back - front)`); its
/// radiance is the bilinear interpolation of the entries' radiance, scaled by that exact
/// opacity over the interpolated opacity (for emission-absorption: the interpolated
/// opacity-weighted colour), since opacity is far from linear between entries where the
/// optical depth changes steeply. Segments with a value outside the nodes, shorter than
/// `step`, or with infinite extinction are integrated directly over the same bin pieces.
#[derive(Clone, Debug, PartialEq)]
pub struct PreintegrationTable {
    model: OpticalModel,
    step: f64,
    lo: f64,
    spacing: f64,
    n: usize,
    sigma: Vec<f64>,
    color: Vec<DVec3>,
    /// The integral of the extinction over the value from the first node to each node
    /// (infinite from an infinite extinction on).
    depth: Vec<f64>,
    /// `n * n` entries, front value major: premultiplied radiance and opacity.
    entries: Vec<[f32; 4]>,
}

/// A segment's radiance and optical depth, composed front to back.
#[derive(Clone, Copy, Debug)]
struct Piece {
    radiance: DVec3,
    tau: f64,
}

/// `front` then `back`.
#[inline]
fn over(model: OpticalModel, front: Piece, back: Piece) -> Piece {
    let through = match model {
        OpticalModel::Emission => {
            if front.tau == f64::INFINITY {
                0.0
            } else {
                1.0
            }
        }
        _ => (-front.tau).exp(),
    };
    Piece {
        radiance: front.radiance + back.radiance * through,
        tau: front.tau + back.tau,
    }
}

impl PreintegrationTable {
    /// Builds the table of `transfer` for segments of length `step` (world units).
    pub fn build(
        transfer: &TransferFunction,
        model: OpticalModel,
        step: f64,
        n: usize,
    ) -> PreintegrationTable {
        let n = n.max(2);
        // The transfer function's nodes, each with where it is best put between two table
        // nodes: a kink on a node (offset 0), a vertical step (a repeated node value) in
        // the middle of a bin (offset 1/2), so that its one-bin ramp is centred on it.
        let mut targets: Vec<(f64, f64)> = Vec::new();
        let mut add = |xs: &mut dyn Iterator<Item = f64>| {
            let xs: Vec<f64> = xs.collect();
            for (k, &x) in xs.iter().enumerate() {
                let step = (k > 0 && xs[k - 1] == x) || xs.get(k + 1) == Some(&x);
                targets.push((x, if step { 0.5 } else { 0.0 }));
            }
        };
        add(&mut transfer.color.nodes().map(|(x, _)| x as f64));
        match &transfer.opacity {
            crate::transfer::Opacity::PerUnitDistance { opacity, .. }
            | crate::transfer::Opacity::Extinction(opacity) => {
                add(&mut opacity.nodes().map(|(x, _)| x as f64))
            }
            crate::transfer::Opacity::Levoy { contours, .. } => {
                add(&mut contours.iter().map(|c| c.value as f64))
            }
        }
        let lo = targets.iter().map(|t| t.0).fold(f64::INFINITY, f64::min);
        let hi = targets
            .iter()
            .map(|t| t.0)
            .fold(f64::NEG_INFINITY, f64::max);
        let hi = if hi > lo { hi } else { lo + 1.0 };
        // The node count, from 7/8 n to n, that puts the targets where they are best put,
        // or nearest to it (the largest count on a tie).
        let misalignment = |m: usize| {
            let worst = targets
                .iter()
                .map(|&(x, offset)| {
                    let p = (x - lo) / (hi - lo) * m as f64 - offset;
                    (p - p.round()).abs()
                })
                .fold(0.0, f64::max);
            (worst * 1e6).round() as u64
        };
        let n = 1
            + ((n - 1) - (n - 1) / 8..n)
                .rev()
                .min_by_key(|&m| misalignment(m))
                .unwrap_or(n - 1);
        let spacing = (hi - lo) / (n - 1) as f64;
        let (mut sigma, mut color) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for k in 0..n {
            let (c, s) = transfer.classify((lo + k as f64 * spacing) as f32);
            sigma.push(s as f64);
            color.push(c.as_dvec3());
        }
        let mut depth = vec![0.0; n];
        for k in 1..n {
            depth[k] = depth[k - 1] + 0.5 * (sigma[k - 1] + sigma[k]) * spacing;
        }
        let mut t = PreintegrationTable {
            model,
            step,
            lo,
            spacing,
            n,
            sigma,
            color,
            depth,
            entries: vec![[0.0; 4]; n * n],
        };
        t.fill();
        t
    }

    /// The value range the table spans.
    pub fn range(&self) -> (f64, f64) {
        (self.lo, self.lo + self.spacing * (self.n - 1) as f64)
    }

    /// The number of value nodes (equally spaced over `range()`, both ends included).
    pub fn node_count(&self) -> usize {
        self.n
    }

    /// The segment length the table is for.
    pub fn step(&self) -> f64 {
        self.step
    }

    /// The piece of length `h` whose ends have (sigma, colour) `a` and `b`, linear between.
    /// Emission is the exact integral of the product of the two lines; with absorption,
    /// integrating by parts, `R = c_b alpha - (c_b - c_a) mean(alpha(s))` with `alpha(s)`
    /// the opacity of the first `s` of the piece, its mean by Simpson's rule (exact for
    /// small optical depth, and always between the end colours' `c alpha`, however stiff).
    fn piece(&self, (sa, ca): (f64, DVec3), (sb, cb): (f64, DVec3), h: f64) -> Piece {
        if sa == f64::INFINITY || sb == f64::INFINITY {
            let c = match (sa == f64::INFINITY, sb == f64::INFINITY) {
                (true, true) => 0.5 * (ca + cb),
                (true, false) => ca,
                _ => cb,
            };
            let radiance = match self.model {
                OpticalModel::Absorption => DVec3::ZERO,
                _ => c,
            };
            return Piece {
                radiance,
                tau: f64::INFINITY,
            };
        }
        let tau = 0.5 * (sa + sb) * h;
        let radiance = match self.model {
            OpticalModel::Absorption => DVec3::ZERO,
            OpticalModel::Emission => (ca * (2.0 * sa + sb) + cb * (sa + 2.0 * sb)) * (h / 6.0),
            _ => {
                let alpha = -(-tau).exp_m1();
                let half = -(-(3.0 * sa + sb) * h / 8.0).exp_m1();
                cb * alpha - (cb - ca) * ((4.0 * half + alpha) / 6.0)
            }
        };
        Piece { radiance, tau }
    }

    #[inline]
    fn over(&self, front: Piece, back: Piece) -> Piece {
        over(self.model, front, back)
    }

    fn node(&self, k: usize) -> (f64, DVec3) {
        (self.sigma[k], self.color[k])
    }

    fn store(&mut self, i: usize, j: usize, p: Piece) {
        let r = p.radiance;
        self.entries[i * self.n + j] = [
            r.x as f32,
            r.y as f32,
            r.z as f32,
            -(-p.tau).exp_m1() as f32,
        ];
    }

    fn fill(&mut self) {
        let n = self.n;
        for i in 0..n {
            let p = self.piece(self.node(i), self.node(i), self.step);
            self.store(i, i, p);
        }
        let m = n - 1; // bin pieces
        let (mut pre, mut suf) = (
            vec![
                Piece {
                    radiance: DVec3::ZERO,
                    tau: 0.0
                };
                m
            ],
            vec![
                Piece {
                    radiance: DVec3::ZERO,
                    tau: 0.0
                };
                m
            ],
        );
        for d in 1..n {
            let h = self.step / d as f64;
            // Rising values (front i, back i + d): pieces i, ..., i + d - 1 in that order;
            // falling (front i + d, back i): the bins crossed downward, in the reverse order.
            for rising in [true, false] {
                let pieces: Vec<Piece> = (0..m)
                    .map(|k| {
                        let (lower, upper) = (self.node(k), self.node(k + 1));
                        if rising {
                            self.piece(lower, upper, h)
                        } else {
                            self.piece(upper, lower, h)
                        }
                    })
                    .collect();
                let model = self.model;
                let op = |a: Piece, b: Piece| {
                    if rising {
                        over(model, a, b)
                    } else {
                        over(model, b, a)
                    }
                };
                for k in 0..m {
                    pre[k] = if k % d == 0 {
                        pieces[k]
                    } else {
                        op(pre[k - 1], pieces[k])
                    };
                }
                for k in (0..m).rev() {
                    suf[k] = if (k + 1) % d == 0 || k + 1 == m {
                        pieces[k]
                    } else {
                        op(pieces[k], suf[k + 1])
                    };
                }
                for (i, &front) in suf.iter().enumerate().take(m - d + 1) {
                    let last = i + d - 1;
                    let p = if i % d == 0 {
                        pre[last]
                    } else {
                        op(front, pre[last])
                    };
                    if rising {
                        self.store(i, i + d, p);
                    } else {
                        self.store(i + d, i, p);
                    }
                }
            }
        }
    }

    fn to_segment(&self, radiance: DVec3, tau: f64) -> Segment {
        let infinite = tau >= 0.5 * TAU_MAX;
        let transmittance = match self.model {
            OpticalModel::Emission => {
                if infinite {
                    0.0
                } else {
                    1.0
                }
            }
            _ if infinite => 0.0,
            _ => (-tau).exp(),
        };
        Segment {
            radiance,
            transmittance,
        }
    }

    /// The segment of length `step` from value `front` to value `back`.
    #[inline]
    pub fn lookup(&self, front: f32, back: f32) -> Segment {
        if !(front.is_finite() && back.is_finite()) {
            return Segment::EMPTY;
        }
        let x = (front as f64 - self.lo) / self.spacing;
        let y = (back as f64 - self.lo) / self.spacing;
        let top = (self.n - 1) as f64;
        if !(x >= 0.0 && x <= top && y >= 0.0 && y <= top) {
            return self.ramp(front, back, self.step);
        }
        let Some(tau) = self.optical_depth(x, y) else {
            return self.ramp(front, back, self.step);
        };
        let (i, j) = ((x as usize).min(self.n - 2), (y as usize).min(self.n - 2));
        let (fx, fy) = (x - i as f64, y - j as f64);
        let e = |a: usize, b: usize| self.entries[a * self.n + b];
        let (e00, e01, e10, e11) = (e(i, j), e(i, j + 1), e(i + 1, j), e(i + 1, j + 1));
        let w = [
            (1.0 - fx) * (1.0 - fy),
            (1.0 - fx) * fy,
            fx * (1.0 - fy),
            fx * fy,
        ];
        let mut v = [0.0f64; 4];
        for (k, out) in v.iter_mut().enumerate() {
            *out = w[0] * e00[k] as f64
                + w[1] * e01[k] as f64
                + w[2] * e10[k] as f64
                + w[3] * e11[k] as f64;
        }
        let radiance = DVec3::new(v[0], v[1], v[2]);
        match self.model {
            OpticalModel::EmissionAbsorption | OpticalModel::SingleScattering => {
                let alpha = -(-tau).exp_m1();
                Segment {
                    radiance: if v[3] > 0.0 {
                        radiance * (alpha / v[3])
                    } else {
                        radiance
                    },
                    transmittance: 1.0 - alpha,
                }
            }
            _ => self.to_segment(radiance, tau),
        }
    }

    /// The optical depth of the segment of length `step` along which the value goes
    /// linearly from node position `x` to `y` (in node spacings, inside the nodes): the
    /// mean of the extinction over the values crossed, from its integral (exact for the
    /// extinction linear between nodes). None when an infinite extinction is crossed.
    fn optical_depth(&self, x: f64, y: f64) -> Option<f64> {
        let integral = |x: f64| {
            let i = (x as usize).min(self.n - 2);
            let f = x - i as f64;
            let (s0, s1) = (self.sigma[i], self.sigma[i + 1]);
            self.depth[i] + self.spacing * f * (s0 + 0.5 * (s1 - s0) * f)
        };
        let tau = if (y - x).abs() > 1e-3 {
            self.step * (integral(y) - integral(x)) / ((y - x) * self.spacing)
        } else {
            self.step * self.at(self.lo + 0.5 * (x + y) * self.spacing).0
        };
        tau.is_finite().then_some(tau.max(0.0))
    }

    /// Extinction and colour at value `v` (linear between nodes, clamped outside).
    fn at(&self, v: f64) -> (f64, DVec3) {
        let x = ((v - self.lo) / self.spacing).clamp(0.0, (self.n - 1) as f64);
        let i = (x as usize).min(self.n - 2);
        let f = x - i as f64;
        let (s0, s1) = (self.sigma[i], self.sigma[i + 1]);
        let sigma = if f == 0.0 {
            s0
        } else if f == 1.0 {
            s1
        } else if s0.is_infinite() || s1.is_infinite() {
            f64::INFINITY
        } else {
            s0 + (s1 - s0) * f
        };
        (
            sigma,
            self.color[i] + (self.color[i + 1] - self.color[i]) * f,
        )
    }

    /// The segment of any length `d` from value `front` to `back`, integrated over the
    /// bins it crosses (exact for the table's piecewise-linear transfer function up to the
    /// per-bin quadrature; values outside the nodes hold the end nodes' classification).
    pub fn ramp(&self, front: f32, back: f32, d: f64) -> Segment {
        if !(front.is_finite() && back.is_finite() && d > 0.0) {
            return Segment::EMPTY;
        }
        let (a, b) = (front as f64, back as f64);
        let span = (b - a).abs();
        if span <= 1e-9 * self.spacing {
            let p = self.piece(self.at(a), self.at(a), d);
            return self.to_segment(p.radiance, p.tau);
        }
        let per_value = d / span;
        let top = (self.n - 1) as f64;
        // Node positions strictly between a and b, in the order the ray meets them.
        let (xa, xb) = ((a - self.lo) / self.spacing, (b - self.lo) / self.spacing);
        let (k0, k1) = (
            xa.min(xb).max(-1.0).floor() + 1.0,
            xb.max(xa).min(top + 1.0).ceil() - 1.0,
        );
        let mut cuts: Vec<f64> = Vec::new();
        let mut k = k0;
        while k <= k1 {
            if k >= 0.0 && k <= top {
                cuts.push(self.lo + k * self.spacing);
            }
            k += 1.0;
        }
        if b < a {
            cuts.reverse();
        }
        let mut acc = Piece {
            radiance: DVec3::ZERO,
            tau: 0.0,
        };
        let mut u = a;
        for &c in cuts.iter().chain(std::iter::once(&b)) {
            if c != u {
                let p = self.piece(self.at(u), self.at(c), per_value * (c - u).abs());
                acc = self.over(acc, p);
            }
            u = c;
        }
        self.to_segment(acc.radiance, acc.tau)
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    const EA: OpticalModel = OpticalModel::EmissionAbsorption;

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
    fn reference<S: Into<Sample>>(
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

    fn tf(nodes: &[(f64, f64)]) -> TransferFunction {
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

    #[test]
    fn incremental_table_equals_direct_integration_at_the_nodes() {
        let t = tf(&[(0.0, 0.0), (0.3, 0.6), (0.3, 0.1), (0.7, 0.9), (1.0, 0.2)]);
        for model in [EA, OpticalModel::Emission, OpticalModel::Absorption] {
            let table = PreintegrationTable::build(&t, model, 0.8, 33);
            let (lo, hi) = table.range();
            let m = table.n - 1;
            let node = |k: usize| (lo + (hi - lo) * k as f64 / m as f64) as f32;
            for i in (0..=m).step_by(3) {
                for j in 0..=m {
                    let (a, b) = (
                        table.lookup(node(i), node(j)),
                        table.ramp(node(i), node(j), 0.8),
                    );
                    assert!(
                        (a.radiance - b.radiance).abs().max_element() < 1e-6,
                        "{model:?} {i} {j}: {a:?} {b:?}"
                    );
                    assert!(
                        (a.transmittance - b.transmittance).abs() < 1e-6,
                        "{model:?} {i} {j}: {a:?} {b:?}"
                    );
                }
            }
        }
    }

    /// The table's error against a 16x finer value axis (the integral of the true
    /// piecewise-linear transfer function), over random (front, back) pairs; and its build
    /// time. Stated in docs/accuracy.md.
    #[test]
    fn table_resolution_error_is_small() {
        let t = tf(&[
            (0.0, 0.0),
            (0.2, 0.05),
            (0.5, 0.5),
            (0.5, 0.1),
            (0.8, 0.95),
            (1.0, 0.3),
        ]);
        for n in [128, 256, TABLE_RESOLUTION] {
            let start = std::time::Instant::now();
            let table = PreintegrationTable::build(&t, EA, 1.0, n);
            let build = start.elapsed().as_secs_f64();
            let fine = PreintegrationTable::build(&t, EA, 1.0, 16 * TABLE_RESOLUTION.min(256));
            let mut worst = 0.0f64;
            let mut x = 0.123f64;
            for _ in 0..2000 {
                x = (x * 997.0 + 0.317).fract();
                let y = (x * 131.0 + 0.71).fract();
                let (a, b) = (
                    table.lookup(x as f32, y as f32),
                    fine.ramp(x as f32, y as f32, 1.0),
                );
                worst = worst
                    .max((a.radiance - b.radiance).abs().max_element())
                    .max((a.transmittance - b.transmittance).abs());
            }
            eprintln!("table {n}: build {build:.4} s, largest error {worst:.2e}");
            if n == TABLE_RESOLUTION {
                assert!(worst < 5e-3, "{worst}");
            }
        }
    }

    #[test]
    fn preintegrated_is_exact_for_linear_values_and_adaptive_estimates_its_error() {
        // Value linear along the ray: pre-integration is exact up to the table.
        let t = tf(&[(0.0, 0.1), (1.0, 0.8)]);
        let table = PreintegrationTable::build(&t, EA, 0.25, TABLE_RESOLUTION);
        let src = |x: f64| {
            let v = (x / 4.0) as f32;
            let (c, s) = t.classify(v);
            Sample {
                color: c,
                sigma_t: s,
                value: v,
                step_opacity: f32::NAN,
            }
        };
        let truth = reference(0.001, 0.0, 4.0, src);
        let mut pre = Accumulator::default();
        let s = MarchSettings {
            integrator: Integrator::Preintegrated,
            table: Some(&table),
            ..MarchSettings::exact(EA, Order::FrontToBack, 0.25, 0.0)
        };
        march(&s, 0.0, 4.0, &mut pre, src);
        assert!(
            (pre.radiance - truth.radiance).abs().max_element() < 2e-3,
            "{pre:?} {truth:?}"
        );
        assert!((pre.transmittance - truth.transmittance).abs() < 2e-3);
        // Adaptive, on a smooth non-linear extinction: estimate against the true error.
        let src = |x: f64| {
            (
                Vec3::new(1.0, 0.5, 0.2),
                (2.0 + 1.5 * (1.3 * x).sin()) as f32,
            )
        };
        let truth = reference(1e-3, 0.0, 3.0, src);
        let mut ad = Accumulator::default();
        let s = MarchSettings {
            integrator: Integrator::Adaptive,
            tolerance: 1e-4,
            ..MarchSettings::exact(EA, Order::FrontToBack, 1.0, 0.0)
        };
        march(&s, 0.0, 3.0, &mut ad, src);
        let bg = Vec3::splat(0.3);
        let (a, b) = (ad.finish(bg).0, truth.finish(bg).0);
        let err = (0..4).map(|k| (a[k] - b[k]).abs()).fold(0.0f32, f32::max);
        let est = ad.error_estimate(bg);
        assert!(
            err < 1e-4 && est > err / 3.0 && est < 3.0 * err,
            "error {err} estimate {est}"
        );
    }

    /// The node count puts kinks on table nodes and vertical steps mid-bin.
    #[test]
    fn table_nodes_follow_the_transfer_function() {
        let t = tf(&[
            (0.0, 0.0),
            (0.3, 0.6),
            (0.5, 0.6),
            (0.75, 0.1),
            (0.75, 0.9),
            (1.0, 0.2),
        ]);
        let table = PreintegrationTable::build(&t, EA, 1.0, TABLE_RESOLUTION);
        let at = |x: f64| (x - table.lo) / table.spacing;
        assert!(table.n <= TABLE_RESOLUTION && table.n > TABLE_RESOLUTION * 7 / 8);
        for kink in [0.3, 0.5] {
            assert!((at(kink) - at(kink).round()).abs() < 1e-6, "{}", at(kink));
        }
        assert!(
            (at(0.75) - at(0.75).floor() - 0.5).abs() < 1e-6,
            "{}",
            at(0.75)
        );
    }

    /// Emission of a piece is the exact integral of colour times extinction, both linear.
    #[test]
    fn emission_pieces_are_exact_for_linear_colour_and_extinction() {
        let t = tf(&[(0.0, 0.1), (1.0, 0.9)]);
        let table = PreintegrationTable::build(&t, OpticalModel::Emission, 1.0, 64);
        let (a, b) = (
            (2.0, DVec3::new(0.1, 0.5, 1.0)),
            (6.0, DVec3::new(0.9, 0.5, 0.0)),
        );
        let p = table.piece(a, b, 0.5);
        // integral over s in [0, 1] of (ca + (cb - ca) s)(sa + (sb - sa) s) * 0.5
        let want = |ca: f64, cb: f64| {
            0.5 * (ca * a.0
                + (ca * (b.0 - a.0) + (cb - ca) * a.0) / 2.0
                + (cb - ca) * (b.0 - a.0) / 3.0)
        };
        for k in 0..3 {
            assert!(
                (p.radiance[k] - want(a.1[k], b.1[k])).abs() < 1e-12,
                "{p:?}"
            );
        }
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
            }
        };
        let (blind, _) = adaptive_against_reference(&[], 1e-4, src);
        let (err, est) = adaptive_against_reference(&[0.3], 1e-4, src);
        assert!(blind > 1e-2, "without kinks: error {blind}");
        assert!(err < 1e-4, "with kinks: error {err}");
        assert!(est < 3.0 * err.max(1e-6), "estimate {est}, error {err}");
    }

    /// A batched source is asked only for the samples the ray composites: a block past the
    /// end of the ray takes no sample of its padding lanes, and the image is the scalar
    /// walk's.
    #[test]
    fn blocks_take_no_sample_past_the_ray() {
        use std::cell::Cell;
        struct Counting<'a>(&'a Cell<usize>);
        impl Source for Counting<'_> {
            fn at(&self, t: f64) -> Sample {
                self.0.set(self.0.get() + 1);
                (Vec3::new(0.5, 0.2, t as f32), 0.3 + 0.1 * t as f32).into()
            }
            fn batched(&self) -> bool {
                true
            }
        }
        let taken = Cell::new(0);
        let s = MarchSettings::exact(EA, Order::FrontToBack, 0.5, 0.0);
        // 9.8 / 0.5: 19 full segments and a short one, in three blocks (4 lanes of padding).
        let mut blocks = Accumulator::default();
        march_source(&s, 0.1, 9.9, None, &mut blocks, &Counting(&taken));
        assert_eq!(taken.get(), 20);
        let mut scalar = Accumulator::default();
        march(&s, 0.1, 9.9, &mut scalar, |t| Counting(&taken).at(t));
        assert_eq!(blocks.finish(Vec3::ZERO), scalar.finish(Vec3::ZERO));
    }

    /// The vector compositing of a block gives the bits of `push_back` one segment at a
    /// time: blocks with empty segments (which `push_back` passes over), segments of no
    /// length, a depth not yet known and the transmittance falling below the threshold
    /// inside the block.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn vector_compositing_is_push_back_bit_for_bit() {
        if !crate::simd::vector_tests_run("vector_compositing_is_push_back_bit_for_bit") {
            return;
        }
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut vector_runs, mut terminated) = (0, 0);
        for round in 0..4000 {
            let mut block = Block {
                segments: [Segment::EMPTY; LANES],
                ts: [0.0; LANES],
                dts: [0.5; LANES],
                n: 1 + round % LANES,
            };
            for j in 0..LANES {
                block.ts[j] = 1.0 + j as f64;
                let u = next();
                if u < 0.2 {
                    continue; // empty
                }
                // Segments that are not empty with one part of the empty one: black and
                // absorbing (no radiance), emitting and clear (transmittance 1).
                block.segments[j] = if u < 0.3 {
                    Segment::absorbing(Vec3::ZERO, next())
                } else if u < 0.4 {
                    Segment {
                        radiance: DVec3::new(0.0, next(), 0.0),
                        transmittance: 1.0,
                    }
                } else {
                    let c = Vec3::new(next() as f32, next() as f32 * 3.0, next() as f32);
                    Segment::absorbing(c, next() * next())
                };
                if round % 7 == 0 && u > 0.9 {
                    block.dts[j] = 0.0;
                }
            }
            let mut start = Accumulator::default();
            if round % 3 != 0 {
                start.radiance = DVec3::new(next(), next(), next());
                start.transmittance = 0.05 + next();
                start.depth = 0.5;
            }
            let early_termination = [0.0, 0.01, 0.3][round % 3];
            let (mut one, mut vector) = (start, start);
            let alive = composite_block(&mut one, &block, early_termination);
            // SAFETY: AVX2 is available (checked above).
            let vector_alive =
                unsafe { composite_block_avx2(&mut vector, &block, early_termination) };
            assert_eq!(alive, vector_alive, "round {round}");
            let bits = |a: &Accumulator| {
                let r = a.radiance;
                [r.x, r.y, r.z, a.transmittance, a.depth].map(f64::to_bits)
            };
            assert_eq!(bits(&one), bits(&vector), "round {round}");
            vector_runs += usize::from(block.dts[..block.n].iter().all(|&d| d > 0.0));
            terminated += usize::from(!alive);
        }
        // Both kinds of block, and terminations, were seen.
        assert!(
            vector_runs > 2000 && terminated > 200,
            "{vector_runs} {terminated}"
        );
    }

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
