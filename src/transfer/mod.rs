//! Transfer functions: piecewise-linear colour and opacity over the scalar value, turned
//! into emission colour and extinction coefficient `sigma_t` per world unit.
//!
//! Opacity is given as VTK gives it: the opacity `a` of a slab `unit_distance` thick, so
//! `sigma_t = -ln(1 - a) / unit_distance` and a segment of length `dt` has opacity
//! `1 - (1 - a)^(dt / unit_distance) = 1 - exp(-sigma_t dt)`. Values outside the nodes
//! clamp to the end nodes; two nodes at the same value make a vertical step.

mod table;
mod visible;

pub use table::{
    refine, ClassTable, ClassTableCache, CLASS_TABLE_BINS, CLASS_TABLE_TOLERANCE, FINE_BINS,
};
pub use visible::VisibleRanges;

use glam::Vec3;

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

    /// The largest output `k` over the values in `[lo, hi]` (infinite bounds allowed):
    /// at the ends or at a node between them, the function being linear in between.
    pub fn max_over(&self, lo: f32, hi: f32, k: usize) -> f32 {
        let inside = self
            .nodes()
            .filter(|&(x, _)| x >= lo && x <= hi)
            .map(|(_, y)| y[k]);
        inside.fold(self.eval(lo)[k].max(self.eval(hi)[k]), f32::max)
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

    /// An upper bound of the extinction [`Self::classify_with_gradient`] gives any value in
    /// `[lo, hi]` (at any gradient): the majorant of a macrocell of that value range (0 when
    /// the range is empty, `lo > hi`; infinite where the opacity reaches 1).
    pub fn max_extinction(&self, lo: f32, hi: f32) -> f32 {
        if !(lo <= hi) {
            return 0.0;
        }
        let factor = self.gradient_opacity.as_ref().map_or(1.0, |g| {
            g.max_over(f32::NEG_INFINITY, f32::INFINITY, 0).max(0.0)
        });
        let from_opacity = |a: f32, d: f32| -(-(a * factor).min(1.0)).ln_1p() / d;
        match &self.opacity {
            Opacity::PerUnitDistance {
                opacity,
                unit_distance,
            } => from_opacity(opacity.max_over(lo, hi, 0), *unit_distance),
            Opacity::Extinction(e) => e.max_over(lo, hi, 0) * factor,
            Opacity::Levoy {
                contours,
                unit_distance,
            } => {
                let clear: f32 = contours.iter().map(|c| 1.0 - c.opacity).product();
                from_opacity(1.0 - clear, *unit_distance)
            }
        }
    }

    /// Premultiplied colour and opacity of a single value, as a projection blend (MIP,
    /// MinIP, average) shows it: the opacity of one `unit_distance`.
    pub fn classify_projection(&self, v: f32) -> (Vec3, f32) {
        let (c, sigma) = self.classify(v);
        let a = -(-sigma * self.unit_distance()).exp_m1();
        (c * a, a)
    }
}

/// `-expm1(-tau)` for `tau > 0` (1 for infinity), faster than `expm1`: a series below 1e-3
/// (relative error below 1e-14), else `1 - exp(-tau)` (relative error below 2e-13).
#[inline]
pub fn opacity(tau: f64) -> f64 {
    if tau < 1e-3 {
        tau * (1.0 - tau * (0.5 - tau * (1.0 / 6.0 - tau * (1.0 / 24.0))))
    } else {
        1.0 - (-tau).exp()
    }
}

/// Animation of the value axis (tracks `transfer.scale` / `transfer.shift`).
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
    fn max_extinction_bounds_every_value_of_the_range() {
        let tf = TransferFunction::new(
            Piecewise::new(&[(0.0, [1.0; 3])]).unwrap(),
            Opacity::PerUnitDistance {
                opacity: Piecewise::new(&[
                    (0.0, [0.0]),
                    (0.3, [0.6]),
                    (0.5, [0.6]),
                    (0.5, [0.1]),
                    (1.0, [0.2]),
                ])
                .unwrap(),
                unit_distance: 0.5,
            },
        );
        for (lo, hi) in [
            (0.0, 0.1),
            (0.1, 0.4),
            (0.45, 0.9),
            (0.6, 0.8),
            (-5.0, -1.0),
            (2.0, 3.0),
        ] {
            let m = tf.max_extinction(lo, hi);
            let brute = (0..=1000)
                .map(|i| tf.classify(lo + (hi - lo) * i as f32 / 1000.0).1)
                .fold(0.0f32, f32::max);
            assert!(
                m >= brute && m <= brute * 1.0001 + 1e-9,
                "[{lo}, {hi}]: {m} vs {brute}"
            );
        }
        assert_eq!(tf.max_extinction(1.0, 0.0), 0.0);
        let all = tf.max_extinction(f32::NEG_INFINITY, f32::INFINITY);
        assert_eq!(all, tf.classify(0.3).1);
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
    fn opacity_matches_expm1() {
        let mut worst = 0.0f64;
        for k in 0..=4000 {
            let tau = 10f64.powf(-35.0 + 38.0 * k as f64 / 4000.0);
            let want = -(-tau).exp_m1();
            worst = worst.max((opacity(tau) - want).abs() / want);
        }
        assert!(worst < 2e-13, "worst relative error {worst}");
        assert_eq!(opacity(f64::INFINITY), 1.0);
    }
}
