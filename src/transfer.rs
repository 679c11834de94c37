//! Transfer functions: piecewise-linear colour and opacity over the scalar value, turned
//! into emission colour and extinction coefficient `sigma_t` per world unit.
//!
//! Opacity is given as VTK gives it: the opacity `a` of a slab `unit_distance` thick, so
//! `sigma_t = -ln(1 - a) / unit_distance` and a segment of length `dt` has opacity
//! `1 - (1 - a)^(dt / unit_distance) = 1 - exp(-sigma_t dt)`. Values outside the nodes
//! clamp to the end nodes; two nodes at the same value make a vertical step.

use crate::render::integrate::opacity;
use glam::Vec3;
use std::sync::{Arc, Mutex};

/// A piecewise-linear function of the scalar value with `N` outputs.
#[derive(Clone, Debug, PartialEq)]
pub struct Piecewise<const N: usize> {
    xs: Vec<f32>,
    ys: Vec<[f32; N]>,
}

impl<const N: usize> Piecewise<N> {
    /// Nodes must be non-empty, finite, with non-decreasing values.
    pub fn new(nodes: &[(f64, [f64; N])]) -> Result<Self, String> {
        if nodes.is_empty() {
            return Err("needs at least one node".to_string());
        }
        for (i, (x, y)) in nodes.iter().enumerate() {
            if !x.is_finite() || y.iter().any(|v| !v.is_finite()) {
                return Err(format!("node {i} is not finite"));
            }
            if i > 0 && *x < nodes[i - 1].0 {
                return Err(format!(
                    "node values must not decrease, but node {i} has {x} after {}",
                    nodes[i - 1].0
                ));
            }
        }
        Ok(Piecewise {
            xs: nodes.iter().map(|n| n.0 as f32).collect(),
            ys: nodes.iter().map(|n| n.1.map(|v| v as f32)).collect(),
        })
    }

    #[inline]
    pub fn eval(&self, v: f32) -> [f32; N] {
        // First node strictly above v; at a vertical step, v itself takes the upper value.
        let i = self.xs.partition_point(|&x| x <= v);
        if i == 0 {
            return self.ys[0];
        }
        if i == self.xs.len() {
            return self.ys[i - 1];
        }
        let (x0, x1) = (self.xs[i - 1], self.xs[i]);
        let t = (v - x0) / (x1 - x0);
        let (a, b) = (self.ys[i - 1], self.ys[i]);
        std::array::from_fn(|k| a[k] + (b[k] - a[k]) * t)
    }

    pub fn nodes(&self) -> impl Iterator<Item = (f32, [f32; N])> + '_ {
        self.xs.iter().copied().zip(self.ys.iter().copied())
    }

    /// The same function drawn over a remapped value axis: node values v become
    /// v * scale + shift (`scale` > 0 keeps the nodes in order).
    pub fn remapped(&self, scale: f64, shift: f64) -> Self {
        Piecewise {
            xs: self
                .xs
                .iter()
                .map(|&x| (x as f64 * scale + shift) as f32)
                .collect(),
            ys: self.ys.clone(),
        }
    }
}

/// How the opacity nodes are to be read.
#[derive(Clone, Debug, PartialEq)]
pub enum Opacity {
    /// Opacity of a slab `unit_distance` thick, in [0, 1] (VTK's convention).
    PerUnitDistance {
        opacity: Piecewise<1>,
        unit_distance: f32,
    },
    /// Extinction coefficient per world unit, >= 0.
    Extinction(Piecewise<1>),
    /// Levoy's isovalue contours (opacity per `unit_distance`), from value and gradient.
    Levoy {
        contours: Vec<LevoyContour>,
        unit_distance: f32,
    },
}

/// One isovalue contour of Levoy 1988 (eq. 3): opacity `opacity` at `value`, falling
/// linearly to 0 at a world distance `width` from the contour (estimated by |f - f_v| / |grad f|).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevoyContour {
    pub value: f32,
    pub width: f32,
    pub opacity: f32,
}

impl LevoyContour {
    #[inline]
    fn opacity_at(&self, v: f32, grad: f32) -> f32 {
        let off = (self.value - v).abs();
        if grad > 0.0 {
            let d = off / (self.width * grad);
            if d <= 1.0 {
                return self.opacity * (1.0 - d);
            }
            0.0
        } else if off == 0.0 {
            self.opacity
        } else {
            0.0
        }
    }
}

/// Colour and extinction over the scalar value (and, optionally, the gradient magnitude).
#[derive(Clone, Debug, PartialEq)]
pub struct TransferFunction {
    pub color: Piecewise<3>,
    pub opacity: Opacity,
    /// Factor on the opacity (or extinction) over the world gradient magnitude.
    pub gradient_opacity: Option<Piecewise<1>>,
}

impl TransferFunction {
    /// A transfer function of the value alone.
    pub fn new(color: Piecewise<3>, opacity: Opacity) -> Self {
        TransferFunction {
            color,
            opacity,
            gradient_opacity: None,
        }
    }

    /// Whether classification needs the gradient magnitude.
    pub fn needs_gradient(&self) -> bool {
        self.gradient_opacity.is_some() || matches!(self.opacity, Opacity::Levoy { .. })
    }

    /// The values at which the classification may not be smooth (colour and opacity node
    /// values, Levoy contour values), sorted, without repeats.
    pub fn kinks(&self) -> Vec<f32> {
        let opacity: Vec<f32> = match &self.opacity {
            Opacity::PerUnitDistance { opacity: o, .. } | Opacity::Extinction(o) => {
                o.nodes().map(|n| n.0).collect()
            }
            Opacity::Levoy { contours, .. } => contours.iter().map(|c| c.value).collect(),
        };
        let mut xs: Vec<f32> = opacity
            .into_iter()
            .chain(self.color.nodes().map(|n| n.0))
            .collect();
        xs.sort_by(f32::total_cmp);
        xs.dedup();
        xs
    }

    /// The values at which the classification jumps: repeated colour or opacity node values
    /// (vertical steps), sorted, without repeats.
    pub fn steps(&self) -> Vec<f32> {
        let repeated = |xs: Vec<f32>| -> Vec<f32> {
            xs.windows(2)
                .filter(|w| w[0] == w[1])
                .map(|w| w[0])
                .collect()
        };
        let mut steps = repeated(self.color.nodes().map(|n| n.0).collect());
        if let Opacity::PerUnitDistance { opacity: o, .. } | Opacity::Extinction(o) = &self.opacity
        {
            steps.extend(repeated(o.nodes().map(|n| n.0).collect()));
        }
        steps.sort_by(f32::total_cmp);
        steps.dedup();
        steps
    }

    /// The distance over which the opacity nodes are given (1 world unit for extinction).
    pub fn unit_distance(&self) -> f32 {
        match &self.opacity {
            Opacity::PerUnitDistance { unit_distance, .. }
            | Opacity::Levoy { unit_distance, .. } => *unit_distance,
            Opacity::Extinction(_) => 1.0,
        }
    }

    /// Emission colour and extinction `sigma_t` (per world unit) of the value `v`, for
    /// transfer functions that do not need the gradient (see [`Self::needs_gradient`]).
    /// Non-finite values (NaN voxels, or interpolation touching them) are transparent.
    #[inline]
    pub fn classify(&self, v: f32) -> (Vec3, f32) {
        self.classify_with_gradient(v, 0.0)
    }

    /// Colour and extinction of value `v` where the world gradient magnitude is `grad`.
    #[inline]
    pub fn classify_with_gradient(&self, v: f32, grad: f32) -> (Vec3, f32) {
        if !v.is_finite() {
            return (Vec3::ZERO, 0.0);
        }
        let factor = self
            .gradient_opacity
            .as_ref()
            .map_or(1.0, |g| g.eval(grad)[0].max(0.0));
        let from_opacity = |a: f32, d: f32| -(-(a * factor).min(1.0)).ln_1p() / d;
        let sigma = match &self.opacity {
            Opacity::PerUnitDistance {
                opacity,
                unit_distance,
            } => from_opacity(opacity.eval(v)[0], *unit_distance),
            Opacity::Extinction(e) => e.eval(v)[0] * factor,
            Opacity::Levoy {
                contours,
                unit_distance,
            } => {
                let clear: f32 = contours
                    .iter()
                    .map(|c| 1.0 - c.opacity_at(v, grad))
                    .product();
                from_opacity(1.0 - clear, *unit_distance)
            }
        };
        (Vec3::from_array(self.color.eval(v)), sigma)
    }

    /// Premultiplied colour and opacity of a single value, as a projection blend (MIP,
    /// MinIP, average) shows it: the opacity of one `unit_distance`.
    pub fn classify_projection(&self, v: f32) -> (Vec3, f32) {
        let (c, sigma) = self.classify(v);
        let a = -(-sigma * self.unit_distance()).exp_m1();
        (c * a, a)
    }
}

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
pub(crate) fn refine(refined: &[u32], i: usize, u: f64) -> (usize, f32) {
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

/// Animation of the value axis (tracks `transfer.scale` / `transfer.shift`, src/track.rs).
impl TransferFunction {
    /// This function with every node value v (colour and opacity/extinction) moved to
    /// v * scale + shift; `scale` must be positive. Other fields are kept as they are.
    pub fn remapped(&self, scale: f64, shift: f64) -> TransferFunction {
        let mut t = self.clone();
        t.color = self.color.remapped(scale, shift);
        t.opacity = match &self.opacity {
            Opacity::PerUnitDistance {
                opacity,
                unit_distance,
            } => Opacity::PerUnitDistance {
                opacity: opacity.remapped(scale, shift),
                unit_distance: *unit_distance,
            },
            Opacity::Extinction(e) => Opacity::Extinction(e.remapped(scale, shift)),
            Opacity::Levoy {
                contours,
                unit_distance,
            } => Opacity::Levoy {
                contours: contours
                    .iter()
                    .map(|c| LevoyContour {
                        value: (c.value as f64 * scale + shift) as f32,
                        width: c.width,
                        opacity: c.opacity,
                    })
                    .collect(),
                unit_distance: *unit_distance,
            },
        };
        t
    }
}

/// The bench's sparse transfer function, for tests: opacity 0 to 0.5 per `unit_distance`
/// between values 0.84 and 0.86 (2% of the range), then 0.5.
#[cfg(test)]
pub(crate) fn steep_ramp(unit_distance: f32) -> TransferFunction {
    TransferFunction::new(
        Piecewise::new(&[(0.0, [0.1, 0.2, 0.8]), (1.0, [1.0, 1.0, 0.9])]).unwrap(),
        Opacity::PerUnitDistance {
            opacity: Piecewise::new(&[(0.0, [0.0]), (0.84, [0.0]), (0.86, [0.5]), (1.0, [0.5])])
                .unwrap(),
            unit_distance,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn piecewise_interpolates_clamps_and_steps() {
        let f = Piecewise::new(&[(0.0, [0.0]), (1.0, [1.0]), (1.0, [3.0]), (2.0, [5.0])]).unwrap();
        assert_eq!(f.eval(-5.0), [0.0]);
        assert_eq!(f.eval(0.25), [0.25]);
        assert_eq!(f.eval(1.0), [3.0]);
        assert_eq!(f.eval(1.5), [4.0]);
        assert_eq!(f.eval(9.0), [5.0]);
        assert!(Piecewise::<1>::new(&[(1.0, [0.0]), (0.0, [1.0])]).is_err());
        assert!(Piecewise::<1>::new(&[]).is_err());
        assert!(Piecewise::<1>::new(&[(f64::NAN, [0.0])]).is_err());
    }

    #[test]
    fn opacity_per_unit_distance_becomes_extinction() {
        let tf = TransferFunction::new(
            Piecewise::new(&[(0.0, [1.0, 0.5, 0.25])]).unwrap(),
            Opacity::PerUnitDistance {
                opacity: Piecewise::new(&[(0.0, [0.5]), (1.0, [1.0])]).unwrap(),
                unit_distance: 2.0,
            },
        );
        let (c, sigma) = tf.classify(0.0);
        assert_eq!(c, Vec3::new(1.0, 0.5, 0.25));
        // A slab of unit_distance has opacity 0.5: exp(-sigma * 2) = 0.5.
        assert!(((-sigma * 2.0).exp() - 0.5).abs() < 1e-6);
        assert_eq!(tf.classify(1.0).1, f32::INFINITY);
        assert_eq!(tf.classify(f32::NAN), (Vec3::ZERO, 0.0));
        let (c, a) = tf.classify_projection(0.0);
        assert!((a - 0.5).abs() < 1e-6 && (c.x - 0.5).abs() < 1e-6);
    }

    #[test]
    fn gradient_opacity_scales_the_opacity() {
        let mut tf = TransferFunction::new(
            Piecewise::new(&[(0.0, [1.0, 1.0, 1.0])]).unwrap(),
            Opacity::PerUnitDistance {
                opacity: Piecewise::new(&[(0.0, [0.5])]).unwrap(),
                unit_distance: 1.0,
            },
        );
        tf.gradient_opacity = Some(Piecewise::new(&[(0.0, [0.0]), (2.0, [1.0])]).unwrap());
        assert!(tf.needs_gradient());
        assert_eq!(tf.classify_with_gradient(0.0, 0.0).1, 0.0);
        // Half the opacity at |grad| = 1: 1 - exp(-sigma) = 0.25.
        let s = tf.classify_with_gradient(0.0, 1.0).1;
        assert!(((-s).exp() - 0.75).abs() < 1e-6);
    }

    #[test]
    fn levoy_contour_opacity_falls_off_over_its_width() {
        let c = LevoyContour {
            value: 10.0,
            width: 2.0,
            opacity: 0.8,
        };
        assert_eq!(c.opacity_at(10.0, 3.0), 0.8);
        // |f - fv| / |grad| = 3 / 3 = 1 world unit from the contour: half of width 2.
        assert!((c.opacity_at(13.0, 3.0) - 0.4).abs() < 1e-6);
        assert_eq!(c.opacity_at(17.0, 3.0), 0.0);
        assert_eq!(c.opacity_at(10.0, 0.0), 0.8);
        assert_eq!(c.opacity_at(10.5, 0.0), 0.0);
    }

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
        use crate::render::integrate::Segment;
        use crate::scene::OpticalModel::EmissionAbsorption as EA;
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
            let want = 1.0 - Segment::new(EA, c0, s0, dt).transmittance;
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

    #[test]
    fn class_table_step_opacity_agrees_with_segment_new() {
        use crate::render::integrate::Segment;
        use crate::scene::OpticalModel::EmissionAbsorption as EA;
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
