//! How the camera moves over the frames: still, an orbit about an axis, or a path through
//! points (polyline or centripetal Catmull-Rom) at constant speed.

use crate::anim::track::{catmull_rom, Ease};
use crate::render::camera::Camera;
use glam::{DQuat, DVec3};
use serde::Deserialize;

/// The camera of the scene and how it moves over the frames.
#[derive(Clone, Debug)]
pub struct CameraRig {
    pub base: Camera,
    pub motion: CameraMotion,
}

/// What moves the camera's position (tracks come on top).
#[derive(Clone, Debug)]
pub enum CameraMotion {
    Still,
    Orbit(Orbit),
    Path(CameraPath),
}

impl CameraMotion {
    /// The name of the scene table that moves the camera, if any.
    pub fn table(&self) -> Option<&'static str> {
        match self {
            CameraMotion::Still => None,
            CameraMotion::Orbit(_) => Some("[camera.orbit]"),
            CameraMotion::Path(_) => Some("[camera.path]"),
        }
    }

    pub fn camera_at(&self, base: &Camera, frame: i64) -> Camera {
        let mut cam = base.clone();
        match self {
            CameraMotion::Still => {}
            CameraMotion::Orbit(o) => {
                let last = (o.first_frame + o.frame_count) as f64;
                let f = o.ease.remap(frame as f64, o.first_frame as f64, last);
                let phase = (f - o.first_frame as f64) / o.frame_count as f64;
                let rotation =
                    DQuat::from_axis_angle(o.axis, std::f64::consts::TAU * o.turns * phase);
                cam.position = o.center + rotation * o.offset;
                cam.up = rotation * cam.up;
            }
            CameraMotion::Path(p) => cam.position = p.position_at(frame as f64),
        }
        cam
    }
}

/// Rotation of the camera position about an axis through `center`.
#[derive(Clone, Debug)]
pub struct Orbit {
    pub center: DVec3,
    /// Unit axis.
    pub axis: DVec3,
    pub turns: f64,
    /// Camera position relative to `center` at phase 0.
    pub offset: DVec3,
    /// The scene's first frame and the number of frames one period of `turns` spans
    /// (last - first + 1, so a looping turn does not repeat its first frame).
    pub first_frame: i64,
    pub frame_count: i64,
    pub ease: Ease,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum PathCurve {
    /// Straight segments between the points.
    #[default]
    Polyline,
    /// A centripetal Catmull-Rom spline through the points.
    CatmullRom,
}

/// A camera path parametrised by arc length.
#[derive(Clone, Debug)]
pub struct CameraPath {
    points: Vec<DVec3>,
    curve: PathCurve,
    /// (curve parameter, arc length) at increasing samples; the parameter is
    /// segment index + local parameter in [0, 1].
    table: Vec<(f64, f64)>,
    pub start: f64,
    pub end: f64,
    pub ease: Ease,
}

/// Samples per spline segment for the arc-length table.
const PATH_SAMPLES: usize = 256;

impl CameraPath {
    pub fn new(points: Vec<DVec3>, curve: PathCurve, start: f64, end: f64, ease: Ease) -> Self {
        let mut path = CameraPath {
            points,
            curve,
            table: Vec::new(),
            start,
            end,
            ease,
        };
        let segments = path.points.len() - 1;
        let per = match curve {
            PathCurve::Polyline => 1,
            PathCurve::CatmullRom => PATH_SAMPLES,
        };
        let mut s = 0.0;
        let mut prev = path.point(0.0);
        path.table.push((0.0, 0.0));
        for k in 1..=segments * per {
            let u = k as f64 / per as f64;
            let p = path.point(u);
            s += (p - prev).length();
            path.table.push((u, s));
            prev = p;
        }
        path
    }

    pub fn length(&self) -> f64 {
        self.table.last().map_or(0.0, |t| t.1)
    }

    /// The point at curve parameter `u` (segment index + local parameter).
    fn point(&self, u: f64) -> DVec3 {
        let n = self.points.len();
        let i = (u.floor() as usize).min(n - 2);
        let t = u - i as f64;
        let (p1, p2) = (self.points[i], self.points[i + 1]);
        match self.curve {
            PathCurve::Polyline => p1 + (p2 - p1) * t,
            PathCurve::CatmullRom => {
                let p0 = if i == 0 {
                    2.0 * p1 - p2
                } else {
                    self.points[i - 1]
                };
                let p3 = self.points.get(i + 2).copied().unwrap_or(2.0 * p2 - p1);
                let a = [p0, p1, p2, p3].map(|p| p.to_array());
                let v = catmull_rom([&a[0], &a[1], &a[2], &a[3]], t);
                DVec3::new(v[0], v[1], v[2])
            }
        }
    }

    /// The point a distance `s` along the path.
    pub fn point_at_length(&self, s: f64) -> DVec3 {
        let total = self.length();
        if !(total > 0.0) || s <= 0.0 {
            return self.points[0];
        }
        if s >= total {
            return *self.points.last().expect("a path has points");
        }
        let k = self
            .table
            .partition_point(|t| t.1 <= s)
            .clamp(1, self.table.len() - 1);
        let ((u0, s0), (u1, s1)) = (self.table[k - 1], self.table[k]);
        let w = if s1 > s0 { (s - s0) / (s1 - s0) } else { 0.0 };
        self.point(u0 + (u1 - u0) * w)
    }

    /// The camera position at frame `f`: constant speed from `start` to `end` (eased).
    pub fn position_at(&self, f: f64) -> DVec3 {
        if !(self.end > self.start) {
            return self.points[0];
        }
        let f = self.ease.remap(f, self.start, self.end);
        let q = ((f - self.start) / (self.end - self.start)).clamp(0.0, 1.0);
        self.point_at_length(q * self.length())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polyline_path_moves_at_constant_speed() {
        let pts = vec![
            DVec3::ZERO,
            DVec3::new(3.0, 0.0, 0.0),
            DVec3::new(3.0, 4.0, 0.0),
        ];
        let path = CameraPath::new(pts, PathCurve::Polyline, 0.0, 7.0, Ease::None);
        assert_eq!(path.length(), 7.0);
        for f in 0..=7 {
            let want = if f <= 3 {
                DVec3::new(f as f64, 0.0, 0.0)
            } else {
                DVec3::new(3.0, (f - 3) as f64, 0.0)
            };
            assert!(
                (path.position_at(f as f64) - want).length() < 1e-12,
                "frame {f}"
            );
        }
    }

    #[test]
    fn spline_path_has_equal_steps_and_passes_through_its_points() {
        let pts = vec![
            DVec3::ZERO,
            DVec3::new(1.0, 2.0, 0.0),
            DVec3::new(4.0, 2.0, 1.0),
            DVec3::new(5.0, 0.0, 0.0),
        ];
        let path = CameraPath::new(pts.clone(), PathCurve::CatmullRom, 0.0, 40.0, Ease::None);
        let ps: Vec<DVec3> = (0..=40).map(|f| path.position_at(f as f64)).collect();
        // Arc length from frame to frame (fine chords between fractional frames).
        let arc = |f: usize| -> f64 {
            let q: Vec<DVec3> = (0..=50)
                .map(|k| path.position_at(f as f64 + k as f64 / 50.0))
                .collect();
            q.windows(2).map(|w| (w[1] - w[0]).length()).sum()
        };
        let mean = path.length() / 40.0;
        for f in 0..40 {
            let s = arc(f);
            assert!(
                (s - mean).abs() < 1e-4 * mean,
                "frame {f}: arc {s} vs {mean}"
            );
        }
        assert!((ps[0] - pts[0]).length() < 1e-12);
        assert!((ps[40] - pts[3]).length() < 1e-12);
        for p in &pts[1..3] {
            assert!(
                (path.point(pts.iter().position(|q| q == p).unwrap() as f64) - *p).length() < 1e-12
            );
        }
    }
}
