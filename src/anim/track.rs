//! Keyframe tracks: one syntax for every animated numeric parameter.
//!
//! ```toml
//! [[track]]
//! target = "camera.fov"            # which parameter (see [`Target::ALL`])
//! keys = [[0, 30.0], [24, 45.0]]   # [frame, value]; a vector target takes [frame, [x, y, z]]
//! interpolation = "linear"         # "linear" (default) | "catmull-rom" | "hold"
//! ease = "in-out"                  # "none" (default) | "in" | "out" | "in-out"
//! ```
//!
//! The scene's `[[track]]` tables are resolved by the planner into [`Track`]s: the target a
//! [`Target`] (a closed enum), the keys a [`Curve`]. [`Track::apply`] writes the value at a
//! frame into [`FrameParams`]. Nothing here does I/O.
//!
//! Adding a target: one [`Target`] variant (with its name in [`Target::ALL`] and its
//! dimension in [`Target::dim`]), one arm in [`Target::apply`], one field in
//! [`FrameParams`] that the renderer reads. See docs/animation.md.

use crate::render::frame::FrameParams;
use serde::Deserialize;

/// How values between keys are computed.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum KeyInterpolation {
    /// Straight lines between keys.
    #[default]
    Linear,
    /// Centripetal Catmull-Rom (alpha = 1/2): passes through every key, C1, no cusps or
    /// self-intersections; end segments use reflected phantom keys.
    CatmullRom,
    /// The value of the last key at or before the frame (a step function).
    Hold,
}

/// A remapping of time over the whole span of a track (or orbit, or path):
/// with u = (f - first) / (last - first) in [0, 1], the curve is evaluated at
/// first + (last - first) * ease(u).
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Ease {
    /// ease(u) = u.
    #[default]
    None,
    /// ease(u) = u^2: starts at rest.
    In,
    /// ease(u) = 1 - (1 - u)^2: ends at rest.
    Out,
    /// ease(u) = 3u^2 - 2u^3 (smoothstep): starts and ends at rest.
    InOut,
}

impl Ease {
    pub fn apply(self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        match self {
            Ease::None => u,
            Ease::In => u * u,
            Ease::Out => 1.0 - (1.0 - u) * (1.0 - u),
            Ease::InOut => u * u * (3.0 - 2.0 * u),
        }
    }

    /// Eases `f` over the span [first, last] (identity outside it or for an empty span).
    pub fn remap(self, f: f64, first: f64, last: f64) -> f64 {
        if self == Ease::None || !(last > first) || f <= first || f >= last {
            return f;
        }
        first + (last - first) * self.apply((f - first) / (last - first))
    }
}

/// A parameter a track can animate. A closed set, matched exhaustively.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Target {
    CameraPosition,
    CameraFocalPoint,
    CameraUp,
    CameraFov,
    CameraParallelScale,
    /// `render.step`, in the scene's `step_unit` (converted to world units when planned).
    RenderStep,
    /// Transfer-function node values v become v * scale + shift (scale > 0).
    TransferScale,
    TransferShift,
}

impl Target {
    /// Every target with its scene-file name.
    pub const ALL: &'static [(&'static str, Target)] = &[
        ("camera.position", Target::CameraPosition),
        ("camera.focal_point", Target::CameraFocalPoint),
        ("camera.up", Target::CameraUp),
        ("camera.fov", Target::CameraFov),
        ("camera.parallel_scale", Target::CameraParallelScale),
        ("render.step", Target::RenderStep),
        ("transfer.scale", Target::TransferScale),
        ("transfer.shift", Target::TransferShift),
    ];

    pub fn from_name(name: &str) -> Option<Target> {
        Target::ALL
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, t)| *t)
    }

    pub fn name(self) -> &'static str {
        Target::ALL
            .iter()
            .find(|(_, t)| *t == self)
            .map(|(n, _)| *n)
            .expect("every target is in ALL")
    }

    /// Number of components of a value.
    pub fn dim(self) -> usize {
        match self {
            Target::CameraPosition | Target::CameraFocalPoint | Target::CameraUp => 3,
            Target::CameraFov
            | Target::CameraParallelScale
            | Target::RenderStep
            | Target::TransferScale
            | Target::TransferShift => 1,
        }
    }

    /// Writes `v` (of length [`Target::dim`]) into the frame's parameters.
    pub fn apply(self, v: &[f64], p: &mut FrameParams) {
        let v3 = || glam::DVec3::new(v[0], v[1], v[2]);
        match self {
            Target::CameraPosition => p.camera.position = v3(),
            Target::CameraFocalPoint => p.camera.focal_point = v3(),
            Target::CameraUp => p.camera.up = v3(),
            Target::CameraFov => p.camera.fov_degrees = v[0],
            Target::CameraParallelScale => p.camera.parallel_scale = v[0],
            Target::RenderStep => p.step = v[0],
            Target::TransferScale => p.transfer_scale = v[0],
            Target::TransferShift => p.transfer_shift = v[0],
        }
    }
}

/// Keys resolved: frames strictly increasing, values of one dimension.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    pub frames: Vec<f64>,
    pub values: Vec<Vec<f64>>,
    pub interpolation: KeyInterpolation,
    pub ease: Ease,
}

impl Curve {
    /// Checks and builds a curve; values must all have `dim` components.
    pub fn new(
        frames: Vec<f64>,
        values: Vec<Vec<f64>>,
        interpolation: KeyInterpolation,
        ease: Ease,
    ) -> Result<Curve, String> {
        if frames.is_empty() || frames.len() != values.len() {
            return Err("a track needs at least one key".into());
        }
        for (i, w) in frames.windows(2).enumerate() {
            if !(w[1] > w[0]) {
                return Err(format!(
                    "key frames must increase, but key {} has frame {} after {}",
                    i + 1,
                    w[1],
                    w[0]
                ));
            }
        }
        if frames
            .iter()
            .chain(values.iter().flatten())
            .any(|x| !x.is_finite())
        {
            return Err("key frames and values must be finite".into());
        }
        Ok(Curve {
            frames,
            values,
            interpolation,
            ease,
        })
    }

    /// The value at (possibly fractional) frame `f`; before the first key and after the
    /// last the end values hold.
    pub fn eval(&self, f: f64) -> Vec<f64> {
        let n = self.frames.len();
        let (first, last) = (self.frames[0], self.frames[n - 1]);
        if n == 1 || f <= first {
            return self.values[0].clone();
        }
        if f >= last {
            return self.values[n - 1].clone();
        }
        let f = self.ease.remap(f, first, last);
        // Segment i: frames[i] <= f < frames[i + 1].
        let i = self.frames.partition_point(|&k| k <= f).clamp(1, n - 1) - 1;
        let u = (f - self.frames[i]) / (self.frames[i + 1] - self.frames[i]);
        let (p1, p2) = (&self.values[i], &self.values[i + 1]);
        match self.interpolation {
            KeyInterpolation::Hold => p1.clone(),
            KeyInterpolation::Linear => lerp(p1, p2, u),
            KeyInterpolation::CatmullRom => {
                let p0 = match i {
                    0 => reflect(p1, p2),
                    _ => self.values[i - 1].clone(),
                };
                let p3 = match self.values.get(i + 2) {
                    Some(p) => p.clone(),
                    None => reflect(p2, p1),
                };
                catmull_rom([&p0, p1, p2, &p3], u)
            }
        }
    }
}

fn lerp(a: &[f64], b: &[f64], u: f64) -> Vec<f64> {
    a.iter().zip(b).map(|(a, b)| a + (b - a) * u).collect()
}

/// The phantom key before `a` (or after it) mirroring `b`: 2a - b.
fn reflect(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(a, b)| 2.0 * a - b).collect()
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt()
}

/// Centripetal Catmull-Rom between p[1] (u = 0) and p[2] (u = 1), Barry-Goldman pyramid
/// with knot spacing |p_{i+1} - p_i|^(1/2). Coincident keys get a tiny knot interval, so
/// the segment between equal keys is constant and nothing divides by zero.
pub fn catmull_rom(p: [&[f64]; 4], u: f64) -> Vec<f64> {
    let d = [
        distance(p[0], p[1]),
        distance(p[1], p[2]),
        distance(p[2], p[3]),
    ];
    let floor = 1e-12 * d.iter().cloned().fold(1e-300, f64::max);
    let step = |d: f64| d.max(floor).sqrt();
    let t0 = 0.0;
    let t1 = t0 + step(d[0]);
    let t2 = t1 + step(d[1]);
    let t3 = t2 + step(d[2]);
    let t = t1 + (t2 - t1) * u;
    let mix = |a: &[f64], b: &[f64], ta: f64, tb: f64| -> Vec<f64> {
        let w = (t - ta) / (tb - ta);
        a.iter().zip(b).map(|(a, b)| a + (b - a) * w).collect()
    };
    let a1 = mix(p[0], p[1], t0, t1);
    let a2 = mix(p[1], p[2], t1, t2);
    let a3 = mix(p[2], p[3], t2, t3);
    let b1 = mix(&a1, &a2, t0, t2);
    let b2 = mix(&a2, &a3, t1, t3);
    mix(&b1, &b2, t1, t2)
}

/// A resolved track.
#[derive(Clone, Debug, PartialEq)]
pub struct Track {
    pub target: Target,
    pub curve: Curve,
}

impl Track {
    pub fn apply(&self, frame: f64, p: &mut FrameParams) {
        self.target.apply(&self.curve.eval(frame), p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(keys: &[(f64, f64)], interpolation: KeyInterpolation) -> Curve {
        Curve::new(
            keys.iter().map(|k| k.0).collect(),
            keys.iter().map(|k| vec![k.1]).collect(),
            interpolation,
            Ease::None,
        )
        .unwrap()
    }

    #[test]
    fn linear_hold_and_clamping() {
        let c = curve(&[(0.0, 30.0), (24.0, 45.0)], KeyInterpolation::Linear);
        assert_eq!(c.eval(12.0), vec![37.5]);
        assert_eq!(c.eval(-5.0), vec![30.0]);
        assert_eq!(c.eval(100.0), vec![45.0]);
        let h = curve(
            &[(0.0, 1.0), (10.0, 2.0), (20.0, 3.0)],
            KeyInterpolation::Hold,
        );
        assert_eq!(h.eval(9.999), vec![1.0]);
        assert_eq!(h.eval(10.0), vec![2.0]);
        assert_eq!(h.eval(25.0), vec![3.0]);
    }

    #[test]
    fn catmull_rom_passes_through_keys_and_is_linear_on_lines() {
        let keys = [(0.0, 0.0), (10.0, 5.0), (20.0, -3.0), (30.0, 8.0)];
        let c = curve(&keys, KeyInterpolation::CatmullRom);
        for (f, v) in keys {
            assert!((c.eval(f)[0] - v).abs() < 1e-12, "at {f}");
        }
        // Collinear, equally spaced keys: the curve is the line itself.
        let line = curve(
            &[(0.0, 0.0), (1.0, 1.0), (2.0, 2.0), (3.0, 3.0)],
            KeyInterpolation::CatmullRom,
        );
        for k in 0..=30 {
            let f = k as f64 / 10.0;
            assert!((line.eval(f)[0] - f).abs() < 1e-12, "at {f}");
        }
        // Equal neighbouring keys stay constant between them, without NaN.
        let flat = curve(
            &[(0.0, 1.0), (1.0, 1.0), (2.0, 4.0)],
            KeyInterpolation::CatmullRom,
        );
        assert!((flat.eval(0.5)[0] - 1.0).abs() < 1e-9);
        assert!(flat.eval(1.5)[0].is_finite());
    }

    #[test]
    fn easing_closed_forms() {
        assert_eq!(Ease::InOut.apply(0.5), 0.5);
        assert_eq!(Ease::In.apply(0.5), 0.25);
        assert_eq!(Ease::Out.apply(0.5), 0.75);
        let mut c = curve(&[(0.0, 0.0), (10.0, 10.0)], KeyInterpolation::Linear);
        c.ease = Ease::InOut;
        assert!((c.eval(2.5)[0] - 10.0 * Ease::InOut.apply(0.25)).abs() < 1e-12);
        assert_eq!(c.eval(0.0), vec![0.0]);
        assert_eq!(c.eval(10.0), vec![10.0]);
    }

    #[test]
    fn bad_keys_are_rejected() {
        let bad = Curve::new(
            vec![0.0, 0.0],
            vec![vec![1.0], vec![2.0]],
            KeyInterpolation::Linear,
            Ease::None,
        );
        assert!(bad.unwrap_err().contains("must increase"));
        assert!(Curve::new(vec![], vec![], KeyInterpolation::Linear, Ease::None).is_err());
    }

    #[test]
    fn every_target_round_trips_its_name() {
        for (name, t) in Target::ALL {
            assert_eq!(Target::from_name(name), Some(*t));
            assert_eq!(t.name(), *name);
        }
        assert_eq!(Target::from_name("camera.zoom"), None);
    }
}
