//! Transfer functions: piecewise-linear colour and opacity over the scalar value, turned
//! into emission colour and extinction coefficient `sigma_t` per world unit.
//!
//! Opacity is given as VTK gives it: the opacity `a` of a slab `unit_distance` thick, so
//! `sigma_t = -ln(1 - a) / unit_distance` and a segment of length `dt` has opacity
//! `1 - (1 - a)^(dt / unit_distance) = 1 - exp(-sigma_t dt)`. Values outside the nodes
//! clamp to the end nodes; two nodes at the same value make a vertical step.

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

    pub fn nodes(&self) -> impl Iterator<Item = (f32, [f32; N])> + '_ {
        self.xs.iter().copied().zip(self.ys.iter().copied())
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
    /// Extinction coefficient per world unit, >= 0 (may be +inf).
    Extinction(Piecewise<1>),
}

/// Colour and extinction over the scalar value.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferFunction {
    pub color: Piecewise<3>,
    pub opacity: Opacity,
}

impl TransferFunction {
    /// Emission colour and extinction `sigma_t` (per world unit) of the value `v`.
    /// Non-finite values (NaN voxels, or interpolation touching them) are transparent.
    #[inline]
    pub fn classify(&self, v: f32) -> (Vec3, f32) {
        if !v.is_finite() {
            return (Vec3::ZERO, 0.0);
        }
        let sigma = match &self.opacity {
            Opacity::PerUnitDistance {
                opacity,
                unit_distance,
            } => {
                let a = opacity.eval(v)[0];
                -(-a).ln_1p() / unit_distance
            }
            Opacity::Extinction(e) => e.eval(v)[0],
        };
        (Vec3::from_array(self.color.eval(v)), sigma)
    }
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
        let tf = TransferFunction {
            color: Piecewise::new(&[(0.0, [1.0, 0.5, 0.25])]).unwrap(),
            opacity: Opacity::PerUnitDistance {
                opacity: Piecewise::new(&[(0.0, [0.5]), (1.0, [1.0])]).unwrap(),
                unit_distance: 2.0,
            },
        };
        let (c, sigma) = tf.classify(0.0);
        assert_eq!(c, Vec3::new(1.0, 0.5, 0.25));
        // A slab of unit_distance has opacity 0.5: exp(-sigma * 2) = 0.5.
        assert!(((-sigma * 2.0).exp() - 0.5).abs() < 1e-6);
        assert_eq!(tf.classify(1.0).1, f32::INFINITY);
        assert_eq!(tf.classify(f32::NAN), (Vec3::ZERO, 0.0));
    }
}
