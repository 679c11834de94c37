//! The vector width of the renderer's kernels and the one check of whether they run: the
//! CPU has AVX2 and `VOLBATCH_SIMD` does not force the scalar path.
//!
//! Every AVX2 path is a second implementation of the scalar path's arithmetic, held to its
//! bits by tests, so forcing the scalar path (`VOLBATCH_SIMD=scalar`) changes the speed of
//! a frame, never its pixels; CI runs the suite once that way so the scalar path stays
//! tested on AVX2 machines.

use std::sync::atomic::{AtomicU8, Ordering};

/// How many samples a block of the vector kernels holds (eight f32 lanes of AVX2).
pub const LANES: usize = 8;

/// The environment variable that picks the code path: `scalar` forces the scalar path,
/// `auto` (or unset) uses AVX2 where the CPU has it.
pub const ENV: &str = "VOLBATCH_SIMD";

/// The lanes whose bit is set in `mask` (bit j for lane j), in increasing order: one step
/// per set bit, not one test per lane.
#[inline(always)]
pub fn lanes_in(mask: u32) -> impl Iterator<Item = usize> {
    let mut m = mask;
    std::iter::from_fn(move || {
        (m != 0).then(|| {
            let j = m.trailing_zeros() as usize;
            m &= m - 1;
            j
        })
    })
}

/// Why the AVX2 paths do not run on this process, or None when they do.
pub fn scalar_reason() -> Option<&'static str> {
    match state() {
        AVX2 => None,
        FORCED => Some("VOLBATCH_SIMD=scalar forces the scalar path"),
        _ => Some("this CPU has no AVX2"),
    }
}

/// Whether the AVX2 paths run (decided once per process).
#[inline(always)]
pub fn avx2() -> bool {
    state() == AVX2
}

/// Checks `VOLBATCH_SIMD`: an unknown value is an error naming the valid ones.
pub fn check_env() -> Result<(), String> {
    match std::env::var(ENV) {
        Ok(v) if !matches!(v.as_str(), "" | "auto" | "scalar") => Err(format!(
            "{ENV}={v}: use `scalar` (force the scalar path) or `auto` (AVX2 where the CPU has it)"
        )),
        _ => Ok(()),
    }
}

/// For tests of an AVX2 path against the scalar one: whether they can run here. They are
/// skipped (false, with the reason printed) when the scalar path is forced or the CPU has
/// no AVX2 -- except under `CI=true`, where a CPU without AVX2 fails the test instead of
/// letting it pass unchecked.
#[doc(hidden)]
pub fn vector_tests_run(test: &str) -> bool {
    match scalar_reason() {
        None => true,
        Some(why) if state() == NO_AVX2 && std::env::var("CI").is_ok_and(|v| v == "true") => {
            panic!("{test}: {why}, and CI=true needs the AVX2 path tested")
        }
        Some(why) => {
            eprintln!("{test}: skipped: {why}");
            false
        }
    }
}

const UNKNOWN: u8 = 0;
const AVX2: u8 = 1;
const FORCED: u8 = 2;
const NO_AVX2: u8 = 3;

static STATE: AtomicU8 = AtomicU8::new(UNKNOWN);

#[inline(always)]
fn state() -> u8 {
    match STATE.load(Ordering::Relaxed) {
        UNKNOWN => detect(),
        s => s,
    }
}

#[cold]
fn detect() -> u8 {
    let s = if std::env::var(ENV).is_ok_and(|v| v == "scalar") {
        FORCED
    } else if cpu_has_avx2() {
        AVX2
    } else {
        NO_AVX2
    };
    STATE.store(s, Ordering::Relaxed);
    s
}

fn cpu_has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_in_lists_the_set_bits_in_order() {
        assert_eq!(lanes_in(0).count(), 0);
        assert_eq!(lanes_in(0b1010_0101).collect::<Vec<_>>(), vec![0, 2, 5, 7]);
        assert_eq!(
            lanes_in(0xff).collect::<Vec<_>>(),
            (0..8).collect::<Vec<_>>()
        );
    }

    #[test]
    fn the_reason_agrees_with_the_choice() {
        assert_eq!(avx2(), scalar_reason().is_none());
    }
}
