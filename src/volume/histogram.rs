//! A volume's values summarised for `volbatch info`, in one pass: a text histogram over
//! the finite range (at most [`BINS`] bins; for integer data, bins of a whole number of
//! values; bars on a log scale, so that a few voxels show beside millions of background),
//! the 1st, 5th, 50th, 95th and 99th percentiles, and the sum and mean.
//!
//! Percentiles come from a fine histogram of [`FINE_BINS`] bins over the range: exact for
//! integer data whose range has at most that many values (one bin per value), else the
//! lower edge of the bin holding the percentile, within (max - min) / [`FINE_BINS`].

use std::fmt::Write as _;

/// Most bins of the printed histogram.
pub const BINS: usize = 24;
/// Bins the percentiles are read from.
pub const FINE_BINS: usize = 1 << 16;
/// The percentiles printed.
pub const PERCENTILES: [f64; 5] = [1.0, 5.0, 50.0, 95.0, 99.0];

/// What `volbatch info` prints about one component's values.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    /// Finite range (min, max); None when no value is finite.
    pub range: Option<(f64, f64)>,
    /// Finite values counted.
    pub count: u64,
    pub sum: f64,
    /// Counts in bins of `bin_width` from the minimum; the last bin ends at the maximum.
    pub bins: Vec<u64>,
    pub bin_width: f64,
    /// Every value is a whole number (bins are closed ranges of whole numbers).
    pub integer: bool,
    /// (percent, value) for [`PERCENTILES`].
    pub percentiles: Vec<(f64, f64)>,
}

/// Summarises the values `each` feeds (NaN and infinities are left out) whose finite range
/// is `range`; `integer`: every value is a whole number.
pub fn summarize(
    range: Option<(f64, f64)>,
    integer: bool,
    each: impl FnOnce(&mut dyn FnMut(f64)),
) -> Summary {
    let mut summary = Summary {
        range,
        count: 0,
        sum: 0.0,
        bins: Vec::new(),
        bin_width: 0.0,
        integer,
        percentiles: Vec::new(),
    };
    let Some((lo, hi)) = range else {
        return summary;
    };
    let width = hi - lo;
    // Integer data: bins of a whole number of values (0..=239 in 24 bins of 10).
    let (n_bins, bin_width) = if integer && width < 1e15 {
        let values = width + 1.0;
        let w = (values / BINS as f64).ceil().max(1.0);
        ((values / w).ceil() as usize, w)
    } else {
        (BINS, width / BINS as f64)
    };
    // Integer data with few values: one fine bin per value (exact percentiles).
    let per_value = integer && width < FINE_BINS as f64;
    let fine_n = if per_value {
        width as usize + 1
    } else {
        FINE_BINS
    };
    let index = |v: f64, step: f64, n: usize| -> usize {
        if step > 0.0 {
            (((v - lo) / step) as usize).min(n - 1)
        } else {
            0
        }
    };
    let fine_step = if per_value {
        1.0
    } else {
        width / fine_n as f64
    };
    let mut bins = vec![0u64; n_bins];
    let mut fine = vec![0u64; fine_n];
    let (mut count, mut sum) = (0u64, 0.0f64);
    each(&mut |v: f64| {
        if !v.is_finite() {
            return;
        }
        count += 1;
        sum += v;
        bins[index(v, bin_width, n_bins)] += 1;
        fine[index(v, fine_step, fine_n)] += 1;
    });
    if count > 0 {
        let (mut below, mut at) = (0u64, 0usize);
        for p in PERCENTILES {
            // The smallest value with at least p % of the values at or below it.
            let need = ((p / 100.0 * count as f64).ceil() as u64).max(1);
            while below + fine[at] < need {
                below += fine[at];
                at += 1;
            }
            summary.percentiles.push((p, lo + fine_step * at as f64));
        }
    }
    summary.count = count;
    summary.sum = sum;
    summary.bins = bins;
    summary.bin_width = bin_width;
    summary
}

impl Summary {
    /// The lines `volbatch info` prints, each starting with `indent`.
    pub fn to_text(&self, indent: &str) -> String {
        let mut s = String::new();
        let Some((lo, hi)) = self.range else {
            return s;
        };
        let list: Vec<String> = self
            .percentiles
            .iter()
            .map(|(p, v)| format!("{p}% {}", short(*v)))
            .collect();
        let _ = writeln!(s, "{indent}percentiles: {}", list.join(", "));
        let mean = self.sum / self.count.max(1) as f64;
        let _ = writeln!(
            s,
            "{indent}sum {} over {} finite values (mean {})",
            short(self.sum),
            self.count,
            short(mean)
        );
        let unit = if self.integer {
            format!("{} value(s)", short(self.bin_width))
        } else {
            format!("width {}", short(self.bin_width))
        };
        let _ = writeln!(
            s,
            "{indent}histogram ({} bins of {unit}; count, and a bar on a log scale):",
            self.bins.len()
        );
        let n = self.bins.len();
        let edge = |i: usize| lo + self.bin_width * i as f64;
        // Integer bins are closed ranges [a, b]; float bins [a, b), the last one closed.
        let ranges: Vec<(String, String, char)> = (0..n)
            .map(|i| {
                let last = i + 1 == n;
                let end = match (last, self.integer) {
                    (true, _) => hi,
                    (false, true) => edge(i + 1) - 1.0,
                    (false, false) => edge(i + 1),
                };
                let close = if last || self.integer { ']' } else { ')' };
                (short(edge(i)), short(end), close)
            })
            .collect();
        let w = ranges
            .iter()
            .map(|(a, b, _)| a.len().max(b.len()))
            .max()
            .unwrap_or(1);
        let most = (self.bins.iter().copied().max().unwrap_or(0) as f64).ln_1p();
        for (&count, (a, b, close)) in self.bins.iter().zip(&ranges) {
            let bar = (40.0 * (count as f64).ln_1p() / most.max(f64::MIN_POSITIVE)).ceil();
            let _ = writeln!(
                s,
                "{indent}  [{a:>w$}, {b:>w$}{close} {count:>12} {}",
                "#".repeat(bar as usize)
            );
        }
        s
    }
}

/// A value with at most 6 significant digits.
fn short(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if (1e-4..1e9).contains(&a) {
        let digits = (5 - a.log10().floor() as i32).max(0) as usize;
        let t = format!("{v:.digits$}");
        if t.contains('.') {
            t.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            t
        }
    } else {
        format!("{v:.5e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_values_have_exact_percentiles_and_whole_bins() {
        // 0..=99 once each, plus 900 values of 0.
        let values: Vec<f64> = (0..100).map(f64::from).chain([0.0; 900]).collect();
        let s = summarize(Some((0.0, 99.0)), true, |f| {
            values.iter().for_each(|&v| f(v))
        });
        assert_eq!((s.count, s.sum), (1000, 4950.0));
        // 100 values in 20 bins of 5.
        assert_eq!((s.bins.len(), s.bin_width), (20, 5.0));
        assert_eq!(s.bins.iter().sum::<u64>(), 1000);
        assert_eq!(s.bins[0], 905, "0..=4 holds 0, 1, 2, 3, 4 and the zeros");
        let p: Vec<f64> = s.percentiles.iter().map(|x| x.1).collect();
        // 901 values are 0, then 1..=99: 950 values are <= 49, 990 are <= 89.
        assert_eq!(p, [0.0, 0.0, 0.0, 49.0, 89.0]);
        let text = s.to_text("  ");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "  percentiles: 1% 0, 5% 0, 50% 0, 95% 49, 99% 89");
        assert_eq!(lines[1], "  sum 4950 over 1000 finite values (mean 4.95)");
        assert!(
            lines[2].contains("histogram (20 bins of 5 value(s)"),
            "{text}"
        );
        let bar = |n: usize| "#".repeat(n);
        assert_eq!(lines[3], format!("    [ 0,  4]          905 {}", bar(40)));
        // 5 values against 905: ln 6 / ln 906 of 40 columns, rounded up.
        assert_eq!(lines[4], format!("    [ 5,  9]            5 {}", bar(11)));
        assert_eq!(lines[22], format!("    [95, 99]            5 {}", bar(11)));
    }

    #[test]
    fn float_percentiles_are_within_a_fine_bin_and_nan_is_left_out() {
        let values: Vec<f64> = (0..10001)
            .map(|i| i as f64 / 10000.0)
            .chain([f64::NAN])
            .collect();
        let s = summarize(Some((0.0, 1.0)), false, |f| {
            values.iter().for_each(|&v| f(v))
        });
        assert_eq!(s.count, 10001);
        for (p, v) in &s.percentiles {
            assert!(
                (v - p / 100.0).abs() <= 1.0 / FINE_BINS as f64 + 1e-4,
                "{p}: {v}"
            );
        }
        let text = s.to_text("");
        assert!(
            text.lines()
                .any(|l| l.contains("0.958333,") && l.contains(" 1] ")),
            "the last bin is closed at the maximum: {text}"
        );
        let constant = summarize(Some((3.0, 3.0)), false, |f| f(3.0));
        assert_eq!(constant.percentiles[2], (50.0, 3.0));
        assert!(constant.to_text("").contains("histogram (24 bins"));
    }
}
