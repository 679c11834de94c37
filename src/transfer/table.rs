//! The per-frame classification table: a transfer function of the value alone tabulated in
//! bins (exact at nodes and steps, within 1e-6 elsewhere), with each bin's opacity for the
//! frame's step, and the cache that keeps it across frames.

use super::{opacity, TransferFunction};
use glam::Vec3;
use std::sync::{Arc, Mutex};

/// Bins of a [`ClassTable`] over the transfer function's node range.
pub const CLASS_TABLE_BINS: usize = 4096;

/// Sub-bins of a refined [`ClassTable`] bin (a power of two, so that the sub-bin position
/// `(u - bin) FINE_BINS` is exact).
pub const FINE_BINS: usize = 16;

/// At most this many bins of a [`ClassTable`] are refined (in value order), which bounds
/// its size at `(CLASS_TABLE_BINS + MAX_REFINED FINE_BINS)` rows.
const MAX_REFINED: usize = 1024;

/// Largest relative error a [`ClassTable`] bin may make (checked at the bin's midpoint,
/// where linear interpolation of a smooth function errs most); other bins are exact.
pub const CLASS_TABLE_TOLERANCE: f32 = 1e-6;

/// A transfer function of the value alone, tabulated for the per-sample path: the node range
/// cut into [`CLASS_TABLE_BINS`] bins, each either interpolated linearly between colour and
/// extinction at its ends, or marked exact and evaluated by [`TransferFunction::classify`].
/// A bin is exact when a node lies in it or within 1e-3 bin of it (so kinks and vertical steps
/// are never smeared), when an end is opaque (infinite extinction), or when interpolation
/// errs by more than [`CLASS_TABLE_TOLERANCE`] (relative) at its midpoint. Colour is linear
/// between nodes, so only `-ln(1 - a)` of per-unit-distance opacity is ever approximated.
///
/// An exact bin is refined into [`FINE_BINS`] sub-bins under the same rules (up to
/// [`MAX_REFINED`] bins), when some of them interpolate: a steep opacity ramp, whose
/// extinction curves too much for a whole bin, then interpolates in all but the sub-bins at
/// its nodes, instead of being evaluated exactly at every sample.
///
/// Built for a nominal step `dt`, the table also interpolates the opacity `1 - exp(-sigma_t
/// dt)` of a segment `dt` long (what [`crate::render::integrate::Segment::new`] computes with an
/// `exp`), in the interpolated bins whose midpoint it meets within
/// [`CLASS_TABLE_TOLERANCE`] (relative); elsewhere that opacity is unknown (NaN).
#[derive(Clone, Debug)]
pub struct ClassTable<'a> {
    transfer: &'a TransferFunction,
    bins: Arc<Bins>,
}

/// A [`ClassTable`]'s bins, shared by the frames that use the same table
/// ([`ClassTableCache`]).
#[derive(Debug)]
struct Bins {
    lo: f64,
    per_bin: f64,
    /// Per bin, then per sub-bin of the refined bins ([`FINE_BINS`] each, in bin order):
    /// colour and extinction at its start, then their change over the bin, then the
    /// nominal step's opacity at its start and its change; a NaN change of extinction marks
    /// an exact bin, a NaN opacity one without it.
    bins: Vec<[f32; 10]>,
    /// Per bin: where its sub-bins start in `bins` (0: not refined).
    refined: Vec<u32>,
}

/// The last [`ClassTable`] built, reused while the transfer function and the step stay the
/// same (the frames of an animation whose transfer function is not keyframed, and a bench's
/// repeated renders); clones share it.
#[derive(Clone, Debug, Default)]
pub struct ClassTableCache(Arc<Mutex<Option<CachedTable>>>);

/// A [`ClassTableCache`] entry: what the table was built for (the step by its bits), and the
/// bins (None: no table).
type CachedTable = (TransferFunction, Option<u64>, Option<Arc<Bins>>);

impl ClassTableCache {
    /// [`ClassTable::build`] of `transfer` and `step`, from the cache when it was the last
    /// one built.
    pub fn table<'a>(
        &self,
        transfer: &'a TransferFunction,
        step: Option<f64>,
    ) -> Option<ClassTable<'a>> {
        let key = step.map(f64::to_bits);
        let lock = || self.0.lock().unwrap_or_else(|e| e.into_inner());
        let hit = match &*lock() {
            Some((t, s, bins)) if t == transfer && *s == key => Some(bins.clone()),
            _ => None,
        };
        // Built outside the lock: frames rendered at once do not wait for each other.
        let bins = hit.unwrap_or_else(|| {
            let bins = ClassTable::build(transfer, step).map(|t| t.bins);
            *lock() = Some((transfer.clone(), key, bins.clone()));
            bins
        });
        Some(ClassTable {
            transfer,
            bins: bins?,
        })
    }
}

/// The bin of bin position `u` (from bin `i`, `i <= u < i + 1`): `i`, or its sub-bin where
/// it is refined (`refined` as in [`ClassTable`]), and the fraction of it where `u` lies;
/// the scalar path and [`crate::render::kernel`] both take it, for the same bits.
#[inline(always)]
pub fn refine(refined: &[u32], i: usize, u: f64) -> (usize, f32) {
    match refined[i] as usize {
        0 => (i, (u - i as f64) as f32),
        at => {
            // Exact: u - i is (Sterbenz), and so is the product by a power of two.
            let w = (u - i as f64) * FINE_BINS as f64;
            let k = (w as usize).min(FINE_BINS - 1);
            (at + k, (w - k as f64) as f32)
        }
    }
}

/// A bin of a [`ClassTable`], for [`tabulate`].
type Bin = [f32; 10];

/// The bins of `[start, start + n h]`, `h` wide, as [`ClassTable`] lays them out: `xs` are
/// the kinks, `eval` the colour and extinction of a value, `alpha` the step opacity of an
/// extinction. Exact bins have a NaN extinction change.
fn tabulate(
    xs: &[f32],
    eval: &impl Fn(f32) -> [f32; 4],
    alpha: &impl Fn(f32) -> f32,
    (start, h, n): (f64, f64, usize),
) -> Vec<Bin> {
    let at = |i: f64| (start + i * h) as f32;
    let ends: Vec<[f32; 4]> = (0..=n).map(|i| eval(at(i as f64))).collect();
    let mids: Vec<[f32; 4]> = (0..n).map(|i| eval(at(i as f64 + 0.5))).collect();
    let mut exact = vec![false; n];
    for &x in xs {
        let u = (x as f64 - start) / h;
        let (a, b) = ((u - 1e-3).floor(), (u + 1e-3).floor());
        for i in [a, b] {
            if i >= 0.0 && (i as usize) < n {
                exact[i as usize] = true;
            }
        }
    }
    (0..n)
        .map(|i| {
            let (a, b, mid) = (ends[i], ends[i + 1], mids[i]);
            let e = exact[i]
                || (0..4).any(|k| {
                    let lin = 0.5 * (a[k] + b[k]);
                    !(a[k].is_finite() && b[k].is_finite())
                        || (lin - mid[k]).abs() > CLASS_TABLE_TOLERANCE * mid[k].abs()
                });
            let mut bin = [0.0; 10];
            for k in 0..4 {
                bin[k] = a[k];
                bin[4 + k] = b[k] - a[k];
            }
            let (a0, a1) = (alpha(a[3]), alpha(b[3]));
            let mid = alpha(mid[3]);
            let lin = 0.5 * (a0 + a1);
            (bin[8], bin[9]) = if (lin - mid).abs() <= CLASS_TABLE_TOLERANCE * mid {
                (a0, a1 - a0)
            } else {
                (f32::NAN, f32::NAN)
            };
            if e {
                bin[7] = f32::NAN;
            }
            bin
        })
        .collect()
}

impl<'a> ClassTable<'a> {
    /// None when the transfer function needs the gradient or has no value range to tabulate.
    /// With `step`, the bins also hold the opacity of a segment `step` long.
    pub fn build(transfer: &'a TransferFunction, step: Option<f64>) -> Option<ClassTable<'a>> {
        Some(ClassTable {
            transfer,
            bins: Arc::new(Bins::tabulate(transfer, step)?),
        })
    }

    /// The bin of `v` and the fraction of it where `v` lies: a sub-bin where the bin is
    /// refined; None outside the table (and for NaN).
    #[inline(always)]
    fn locate(&self, v: f32) -> Option<(usize, f32)> {
        let t = &*self.bins;
        // In f64: an f32 bin position would be off by up to 1/2048 of a bin.
        let u = (v as f64 - t.lo) * t.per_bin;
        // Also false for NaN; values outside the nodes go to the exact path.
        if !(u >= 0.0 && u < CLASS_TABLE_BINS as f64) {
            return None;
        }
        // SAFETY: 0 <= u < CLASS_TABLE_BINS (not NaN), so truncation is exact.
        let i = unsafe { u.to_int_unchecked::<u32>() } as usize;
        Some(refine(&t.refined, i, u))
    }
}

impl Bins {
    /// [`ClassTable::build`]'s bins.
    fn tabulate(transfer: &TransferFunction, step: Option<f64>) -> Option<Bins> {
        if transfer.needs_gradient() {
            return None;
        }
        let xs = transfer.kinks();
        let (lo, hi) = (xs[0] as f64, xs[xs.len() - 1] as f64);
        let n = CLASS_TABLE_BINS;
        let h = (hi - lo) / n as f64;
        if !(h > 0.0) || !((lo + h) as f32 > lo as f32) {
            return None;
        }
        let eval = |v: f32| {
            let (c, s) = transfer.classify(v);
            [c.x, c.y, c.z, s]
        };
        let alpha = |sigma: f32| step.map_or(f32::NAN, |dt| opacity(sigma as f64 * dt) as f32);
        let mut bins = tabulate(&xs, &eval, &alpha, (lo, h, n));
        let mut refined = vec![0u32; n];
        let fine_h = h / FINE_BINS as f64;
        for i in 0..n {
            if bins.len() >= n + MAX_REFINED * FINE_BINS {
                break;
            }
            // Sub-bins of a bin too narrow for f32 values would repeat its ends.
            let start = lo + i as f64 * h;
            if bins[i][7].is_nan() && (start + fine_h) as f32 > start as f32 {
                let fine = tabulate(&xs, &eval, &alpha, (start, fine_h, FINE_BINS));
                if fine.iter().any(|b| !b[7].is_nan()) {
                    refined[i] = bins.len() as u32;
                    bins.extend(fine);
                }
            }
        }
        Some(Bins {
            lo,
            per_bin: 1.0 / h,
            bins,
            refined,
        })
    }
}

impl ClassTable<'_> {
    /// [`TransferFunction::classify`] of `v`, within [`CLASS_TABLE_TOLERANCE`], and the
    /// opacity of a segment of the table's step (NaN when unknown: no step, or not
    /// tabulated for `v`), within [`CLASS_TABLE_TOLERANCE`] (relative).
    #[inline(always)]
    pub fn classify(&self, v: f32) -> (Vec3, f32, f32) {
        if let Some((i, f)) = self.locate(v) {
            let b = &self.bins.bins[i];
            if !b[7].is_nan() {
                let lerp = |start: usize, change: usize| b[start] + b[change] * f;
                let color = Vec3::new(lerp(0, 4), lerp(1, 5), lerp(2, 6));
                return (color, lerp(3, 7), lerp(8, 9));
            }
        }
        let (c, s) = self.transfer.classify(v);
        (c, s, f32::NAN)
    }

    /// The transfer function, the bins' first value, bins per value unit, the bins and
    /// sub-bins, and where each bin's sub-bins start (their layout is in [`ClassTable`]),
    /// for [`crate::render::kernel`].
    pub(crate) fn parts(&self) -> (&TransferFunction, f64, f64, &[Bin], &[u32]) {
        let t = &*self.bins;
        (self.transfer, t.lo, t.per_bin, &t.bins, &t.refined)
    }

    /// The share of the value range interpolated (not exact), for tests and docs.
    pub fn interpolated_share(&self) -> f64 {
        let n = CLASS_TABLE_BINS;
        let interpolated = |b: &[Bin]| b.iter().filter(|b| !b[7].is_nan()).count() as f64;
        let t = &*self.bins;
        let fine = |i: usize| match t.refined[i] as usize {
            0 => 0.0,
            at => interpolated(&t.bins[at..at + FINE_BINS]) / FINE_BINS as f64,
        };
        (interpolated(&t.bins[..n]) + (0..n).map(fine).sum::<f64>()) / n as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transfer::{steep_ramp, Opacity, Piecewise};

    #[test]
    fn class_table_agrees_with_the_transfer_function() {
        // Smooth pieces, vertical steps (one to opaque), colour nodes between opacity nodes.
        // (Opacity stays <= 0.9 on the smooth pieces: closer to 1, the f32 `1 - a` of the
        // exact path itself is off by more than the tolerance.)
        let tf = TransferFunction::new(
            Piecewise::new(&[
                (-2.0, [0.0, 0.2, 1.0]),
                (0.37, [1.0, 0.5, 0.0]),
                (3.0, [0.1, 0.9, 0.3]),
            ])
            .unwrap(),
            Opacity::PerUnitDistance {
                opacity: Piecewise::new(&[
                    (-1.0, [0.0]),
                    (0.5, [0.3]),
                    (0.5, [0.9]),
                    (2.0, [0.9]),
                    (2.0, [1.0]),
                ])
                .unwrap(),
                unit_distance: 0.7,
            },
        );
        let table = ClassTable::build(&tf, None).unwrap();
        // Exact: the opaque fifth of the range, and the bins at nodes.
        assert!(
            table.interpolated_share() > 0.75,
            "{}",
            table.interpolated_share()
        );
        let mut worst = 0.0f32;
        for k in 0..200_001 {
            let v = -3.0 + 7.0 * k as f32 / 200_000.0;
            let (c0, s0) = tf.classify(v);
            let (c1, s1, a1) = table.classify(v);
            assert!(a1.is_nan(), "no step, no opacity");
            if s0.is_infinite() {
                assert_eq!(s1, s0, "at {v}");
                continue;
            }
            let rel = |a: f32, b: f32| (a - b).abs() / b.abs().max(1e-30);
            worst = worst.max(rel(s1, s0));
            assert!((c1 - c0).abs().max_element() < 1e-6, "colour at {v}");
        }
        // Interpolation errs most at bin midpoints, where the build checked it.
        assert!(
            worst <= 1.5 * CLASS_TABLE_TOLERANCE,
            "worst relative error {worst}"
        );
        // Exactly at and around the vertical step, and outside the nodes: exact.
        for v in [0.5, 0.5 - 1e-7, 0.5 + 1e-7, -9.0, 9.0, 2.0, 2.0 - 1e-7] {
            let (c, s, _) = table.classify(v);
            assert_eq!((c, s), tf.classify(v), "at {v}");
        }
        let (c, s, a) = table.classify(f32::NAN);
        assert_eq!((c, s), (Vec3::ZERO, 0.0));
        assert!(a.is_nan());
        // Gradient-dependent classification is not tabulated.
        let mut g = tf.clone();
        g.gradient_opacity = Some(Piecewise::new(&[(0.0, [1.0])]).unwrap());
        assert!(ClassTable::build(&g, None).is_none());
    }

    #[test]
    fn class_table_cache_rebuilds_only_for_a_new_function_or_step() {
        let tf = steep_ramp(0.02);
        let cache = ClassTableCache::default();
        let bins = |t: Option<ClassTable>| t.map(|t| t.bins);
        let first = bins(cache.table(&tf, Some(0.5))).unwrap();
        // The same function (an equal copy) and step: the same bins, not built again.
        let again = bins(cache.table(&tf.clone(), Some(0.5))).unwrap();
        assert!(Arc::ptr_eq(&first, &again));
        // Another step, another function, no step: built again, as a fresh build.
        let moved = tf.remapped(1.0, 0.25);
        for (f, step) in [(&tf, Some(0.25)), (&moved, Some(0.5)), (&tf, None)] {
            let got = bins(cache.table(f, step)).unwrap();
            assert!(!Arc::ptr_eq(&first, &got), "{step:?}");
            let want = bins(ClassTable::build(f, step)).unwrap();
            assert_eq!(got.bins.len(), want.bins.len());
            let same = |a: &[f32; 10], b: &[f32; 10]| {
                a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
            };
            assert!(got.bins.iter().zip(&want.bins).all(|(a, b)| same(a, b)));
            assert_eq!(got.refined, want.refined);
        }
        // A function with no table (gradient opacity): none, and then none from the cache.
        let mut g = tf.clone();
        g.gradient_opacity = Some(Piecewise::new(&[(0.0, [1.0])]).unwrap());
        assert!(cache.table(&g, Some(0.5)).is_none());
        assert!(cache.table(&g, Some(0.5)).is_none());
        // Shared by clones: a clone's lookup of the last table hits.
        let shared = cache.clone();
        let first = bins(shared.table(&tf, Some(0.5))).unwrap();
        let again = bins(cache.table(&tf, Some(0.5))).unwrap();
        assert!(Arc::ptr_eq(&first, &again));
    }

    #[test]
    fn steep_ramps_are_refined_not_left_exact() {
        // Its extinction -ln(1 - a) / u curves too much for whole bins within the tolerance.
        let tf = steep_ramp(0.02);
        let dt = 2.0 / 255.0 * 0.5;
        let table = ClassTable::build(&tf, Some(dt)).unwrap();
        let ramp = |k: usize| 0.84 + 0.02 * k as f32 / 100_000.0;
        let (mut known, mut worst) = (0, 0.0f64);
        for v in (0..=100_000).map(ramp) {
            let (c, s, a) = table.classify(v);
            let (c0, s0) = tf.classify(v);
            let rel = |x: f64, y: f64| (x - y).abs() / y.abs().max(1e-300);
            worst = worst.max(rel(s as f64, s0 as f64));
            assert!((c - c0).abs().max_element() < 1e-6, "colour at {v}");
            if a.is_nan() {
                continue;
            }
            known += 1;
            let want = opacity(s0 as f64 * dt);
            worst = worst.max(rel(a as f64, want));
        }
        // Only the sub-bins at the ramp's ends (and where a -ln(1 - a) still curves too
        // much for a sixteenth of a bin) are evaluated exactly.
        assert!(known > 95_000, "{known} of 100001 tabulated");
        assert!(worst <= 2.5 * CLASS_TABLE_TOLERANCE as f64, "{worst:e}");
        assert!(
            table.interpolated_share() > 0.999,
            "{}",
            table.interpolated_share()
        );
    }
}
