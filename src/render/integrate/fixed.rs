//! The fixed-step integrators' march (`exact`, `riemann`, `reference`): segments on the
//! lattice `t0 + k step`, only inside the visible runs when skipping, in blocks of
//! [`LANES`] that a vector [`Source`] classifies at once and that are composited in AVX2
//! registers where the CPU has them.

use super::*;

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

/// Fixed steps of `step` with the sample at `at` (0 = front, 0.5 = midpoint) of each; with
/// `runs`, only the segments [`lattice_ranges`] picks.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn march_fixed(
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
            let n = segment_count(t0, t1, step);
            let owned = owned_run(source, t0, t1, step, at, n);
            // Without runs, one range: no list of ranges to build and walk.
            match runs {
                None => front(owned),
                Some(runs) => lattice_ranges(t0, t1, step, runs)
                    .into_iter()
                    .map(|r| r.start.max(owned.start)..r.end.min(owned.end))
                    .filter(|r| !r.is_empty())
                    .all(front),
            }
        }
        Order::BackToFront => {
            let n = segment_count(t0, t1, step);
            let owned = owned_run(source, t0, t1, step, at, n);
            let ranges = match runs {
                None => smallvec::smallvec![owned.clone()],
                Some(runs) => lattice_ranges(t0, t1, step, runs),
            };
            let ranges = ranges
                .into_iter()
                .map(|r| r.start.max(owned.start)..r.end.min(owned.end));
            for range in ranges.rev() {
                for (seg, ts) in range.rev().filter_map(segment) {
                    acc.push_front(seg, ts);
                }
            }
            true
        }
    }
}

/// The segments of the lattice whose samples are the source's (all `n` but in a split
/// frame's part, [`Source::owned_run`]).
#[inline(always)]
fn owned_run(
    source: &impl Source,
    t0: f64,
    t1: f64,
    step: f64,
    at: f64,
    n: u64,
) -> std::ops::Range<u64> {
    let ts = |k: u64| {
        let (tm, dt) = segment_or_empty(t0, t1, step, k as f64);
        sample_distance(tm, dt, at)
    };
    source.owned_run(n, &ts).unwrap_or(0..n)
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
    // The lanes of a length > 0, by two vector compares (not by sharing the per-lane fold
    // of the cold `TableLanes::with_extinction`: docs/performance.md).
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::integrate::tests::EA;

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
}
