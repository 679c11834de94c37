//! The path tracer's counter-based random numbers: the n-th number of a path is a hash of
//! (seed, frame, pixel, sample, n), so a pixel's value depends on nothing but its own key,
//! whatever thread, tile order or shard traces it.

/// The 64-bit finaliser of SplitMix64 (Steele, Lea, Flood 2014): a bijection with full
/// avalanche, so consecutive counters give independent-looking outputs.
#[inline(always)]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Weyl increment between dimensions (2^64 / golden ratio, odd).
const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

/// The random numbers of one path: keyed by (seed, frame, pixel, sample), counted by
/// dimension.
#[derive(Clone, Debug)]
pub struct PathRng {
    key: u64,
    dimension: u64,
}

impl PathRng {
    /// The numbers of sample `sample` of pixel `pixel` (`y * width + x`) of frame `frame`.
    pub fn new(seed: u64, frame: i64, pixel: u64, sample: u64) -> PathRng {
        let mut key = mix(seed.wrapping_add(GOLDEN));
        for part in [frame as u64, pixel, sample] {
            key = mix(key ^ mix(part.wrapping_add(GOLDEN)));
        }
        PathRng { key, dimension: 0 }
    }

    /// The next dimension's 64 random bits.
    #[inline(always)]
    pub fn bits(&mut self) -> u64 {
        let d = self.dimension;
        self.dimension += 1;
        mix(self.key ^ mix(d.wrapping_mul(GOLDEN)))
    }

    /// The next dimension as a uniform number in [0, 1) (53 bits).
    #[inline(always)]
    pub fn uniform(&mut self) -> f64 {
        (self.bits() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// An exponential distance of rate `rate` > 0: `-ln(1 - u) / rate`.
    #[inline(always)]
    pub fn exponential(&mut self, rate: f64) -> f64 {
        -(-self.uniform()).ln_1p() / rate
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_uniform_and_keyed() {
        let mut r = PathRng::new(0, 0, 0, 0);
        let n = 100_000;
        let (mut sum, mut sq, mut bins) = (0.0, 0.0, [0usize; 10]);
        for _ in 0..n {
            let u = r.uniform();
            assert!((0.0..1.0).contains(&u));
            sum += u;
            sq += u * u;
            bins[(u * 10.0) as usize] += 1;
        }
        assert!((sum / n as f64 - 0.5).abs() < 0.005);
        assert!((sq / n as f64 - 1.0 / 3.0).abs() < 0.005);
        for b in bins {
            assert!((b as f64 - 10_000.0).abs() < 500.0, "{bins:?}");
        }
        // The same key gives the same numbers; any other key others.
        let first = |s, f, p, k| PathRng::new(s, f, p, k).bits();
        assert_eq!(first(1, 2, 3, 4), first(1, 2, 3, 4));
        let keys = [
            (1, 2, 3, 4),
            (0, 2, 3, 4),
            (1, 3, 3, 4),
            (1, 2, 4, 4),
            (1, 2, 3, 5),
            (1, -2, 3, 4),
        ];
        let mut seen: Vec<u64> = keys.iter().map(|&(s, f, p, k)| first(s, f, p, k)).collect();
        seen.sort();
        seen.dedup();
        assert_eq!(seen.len(), keys.len());
        // Neighbouring pixels' first numbers are uncorrelated.
        let (mut a, mut b, mut ab) = (0.0, 0.0, 0.0);
        for p in 0..n as u64 {
            let x = PathRng::new(0, 0, p, 0).uniform() - 0.5;
            let y = PathRng::new(0, 0, p + 1, 0).uniform() - 0.5;
            a += x * x;
            b += y * y;
            ab += x * y;
        }
        assert!((ab / (a * b).sqrt()).abs() < 0.02);
    }
}
