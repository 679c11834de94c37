//! Plan + frame number -> [`FrameParams`]: every per-frame value, evaluated from the scene's
//! camera motion (`[camera.orbit]` or `[camera.path]`), its `[[track]]`s (src/track.rs) and
//! its time-varying volume source (src/sequence.rs). Pure and cheap, so `--dry-run` and
//! tests call it freely; the renderer reads only these for anything that varies.
//!
//! Order of evaluation at frame f: the base camera of `[camera]`; then the orbit or path
//! moves it; then each track writes its target; then the transfer function is remapped by
//! `transfer.scale` / `transfer.shift`.

pub mod sequence;
pub mod track;

use crate::anim::track::{catmull_rom, Ease};
use crate::error::Result;
use crate::plan::LightSpec;
use crate::plan::Plan;
use crate::render::camera::Camera;
use crate::render::clip::Clipping;
use crate::render::overlay::Overlays;
use crate::render::shade::Light;
use crate::scene::Scene;
use crate::transfer::TransferFunction;
use glam::{DQuat, DVec3};
use serde::Deserialize;
use std::path::PathBuf;
use toml::Spanned;

/// Everything that may vary from frame to frame; the renderer reads these, not the plan's
/// static values.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameParams {
    pub frame: i64,
    pub camera: Camera,
    /// Segment length in world units.
    pub step: f64,
    /// The transfer function with `transfer_scale` / `transfer_shift` applied.
    pub transfer: TransferFunction,
    /// Transfer-function node values v are drawn at v * scale + shift (1 and 0: unchanged).
    pub transfer_scale: f64,
    pub transfer_shift: f64,
    /// The volume file this frame shows (time-varying sources only).
    pub volume_file: Option<PathBuf>,
    /// Lights in world space (headlights follow this frame's camera).
    pub lights: Vec<Light>,
    /// Clip planes, crop box and clipping range of this frame.
    pub clipping: Clipping,
    /// Scalar clipping, slices and isosurfaces of this frame.
    pub overlays: Overlays,
}

/// Evaluates frame `frame` of the plan.
pub fn frame_params(plan: &Plan, frame: i64) -> FrameParams {
    let mut p = FrameParams {
        frame,
        camera: plan.camera.motion.camera_at(&plan.camera.base, frame),
        step: plan.settings.step,
        transfer: plan.transfer.clone(),
        transfer_scale: 1.0,
        transfer_shift: 0.0,
        volume_file: plan
            .volume_sequence
            .as_ref()
            .and_then(|s| s.path_of_frame(frame)),
        lights: Vec::new(),
        clipping: Clipping::default(),
        overlays: plan.overlays.clone(),
    };
    for track in &plan.tracks {
        track.apply(frame as f64, &mut p);
    }
    if p.transfer_scale != 1.0 || p.transfer_shift != 0.0 {
        p.transfer = plan.transfer.remapped(p.transfer_scale, p.transfer_shift);
    }
    p.lights = resolve_lights(&plan.lights, &p.camera);
    p.clipping = resolve_clipping(plan, &p.camera);
    p
}

/// World-space lights of a frame: a headlight travels along the camera's view direction.
fn resolve_lights(specs: &[LightSpec], camera: &Camera) -> Vec<Light> {
    let forward = (camera.focal_point - camera.position).normalize().as_vec3();
    specs
        .iter()
        .map(|l| match *l {
            LightSpec::Headlight { radiance } => Light::Directional {
                direction: forward,
                radiance,
            },
            LightSpec::Fixed(light) => light,
        })
        .collect()
}

fn resolve_clipping(plan: &Plan, camera: &Camera) -> Clipping {
    let forward = (camera.focal_point - camera.position).normalize();
    Clipping {
        planes: plan.clip.planes.clone(),
        crop: plan.clip.crop,
        range: plan
            .clip
            .clipping_range
            .map(|(near, far)| (near, far, forward)),
    }
}

/// Checks the evaluated parameters of a frame (tracks may overshoot between keys).
pub fn check_frame(p: &FrameParams) -> Result<(), String> {
    p.camera.validate()?;
    if !(p.step > 0.0 && p.step.is_finite()) {
        return Err(format!("step {} must be positive", p.step));
    }
    if !(p.transfer_scale > 0.0 && p.transfer_scale.is_finite() && p.transfer_shift.is_finite()) {
        return Err(format!(
            "transfer scale {} must be positive (shift {})",
            p.transfer_scale, p.transfer_shift
        ));
    }
    Ok(())
}

/// The frame's parameters as one JSON object (what `volbatch render --dry-run` prints).
pub fn to_json(p: &FrameParams) -> serde_json::Value {
    let v = |d: DVec3| serde_json::json!([d.x, d.y, d.z]);
    let c = &p.camera;
    serde_json::json!({
        "frame": p.frame,
        "camera": {
            "projection": match c.projection {
                crate::scene::Projection::Perspective => "perspective",
                crate::scene::Projection::Orthographic => "orthographic",
            },
            "position": v(c.position),
            "focal_point": v(c.focal_point),
            "up": v(c.up),
            "fov": c.fov_degrees,
            "parallel_scale": c.parallel_scale,
        },
        "step": p.step,
        "transfer": { "scale": p.transfer_scale, "shift": p.transfer_shift },
        "volume": p.volume_file.as_ref().map(|f| f.display().to_string()),
    })
}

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

/// `[camera.orbit]`: the position turns about `axis` through `center`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrbitSection {
    /// Rotation axis; defaults to the camera's `up`.
    pub axis: Option<Spanned<[f64; 3]>>,
    /// Full turns over the scene's frame range.
    #[serde(default = "one")]
    pub turns: f64,
    /// The point the camera turns about; default: the focal point.
    pub center: Option<[f64; 3]>,
    /// Distance from `center`; default: that of `position`.
    pub radius: Option<Spanned<f64>>,
    /// Degrees above the plane through `center` normal to `axis`; default: that of `position`.
    pub elevation: Option<Spanned<f64>>,
    #[serde(default)]
    pub ease: Ease,
}

fn one() -> f64 {
    1.0
}

/// `[camera.path]`: the position moves along a polyline or spline through `points` at
/// constant speed from frame `start` to frame `end`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathSection {
    pub points: Spanned<Vec<[f64; 3]>>,
    #[serde(default)]
    pub curve: PathCurve,
    /// Frame at the first point; default: the scene's first frame.
    pub start: Option<f64>,
    /// Frame at the last point; default: the scene's last frame.
    pub end: Option<f64>,
    #[serde(default)]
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

/// Resolves `[camera.orbit]` / `[camera.path]` for the base camera over the scene's frames.
pub fn camera_motion(scene: &Scene, base: &Camera, frames: &[i64]) -> Result<CameraMotion> {
    let c = &scene.file.camera;
    let first = *frames.iter().min().expect("frames are never empty");
    let last = *frames.iter().max().expect("frames are never empty");
    match (&c.orbit, &c.path) {
        (Some(_), Some(p)) => Err(scene.error_at(
            p.span(),
            "[camera.orbit] and [camera.path] both move the camera; keep one",
        )),
        (None, None) => Ok(CameraMotion::Still),
        (Some(o), None) => {
            let (axis, span) = match &o.axis {
                Some(a) => (DVec3::from_array(*a.get_ref()), a.span()),
                None => (base.up, c.up.span()),
            };
            if !(axis.length() > 0.0) || !axis.is_finite() {
                return Err(scene.error_at(span, "orbit axis must be a non-zero vector"));
            }
            let axis = axis.normalize();
            let center = o.center.map(DVec3::from_array).unwrap_or(base.focal_point);
            let mut offset = base.position - center;
            if o.radius.is_some() || o.elevation.is_some() {
                let h = offset.dot(axis);
                let radial = offset - h * axis;
                let dir = if radial.length() > 1e-12 * offset.length().max(1e-300) {
                    radial.normalize()
                } else {
                    axis.any_orthonormal_vector()
                };
                let radius = match &o.radius {
                    Some(r) if !(*r.get_ref() > 0.0 && r.get_ref().is_finite()) => {
                        return Err(scene.error_at(r.span(), "orbit radius must be positive"))
                    }
                    Some(r) => *r.get_ref(),
                    None => offset.length(),
                };
                let elevation = match &o.elevation {
                    Some(e) if !(e.get_ref().abs() < 90.0) => {
                        return Err(scene
                            .error_at(e.span(), "orbit elevation must be in (-90, 90) degrees"))
                    }
                    Some(e) => e.get_ref().to_radians(),
                    None => h.atan2(radial.length()),
                };
                offset = radius * (elevation.cos() * dir + elevation.sin() * axis);
            }
            Ok(CameraMotion::Orbit(Orbit {
                center,
                axis,
                turns: o.turns,
                offset,
                first_frame: first,
                frame_count: last - first + 1,
                ease: o.ease,
            }))
        }
        (None, Some(p)) => {
            let section = p.get_ref();
            let points: Vec<DVec3> = section
                .points
                .get_ref()
                .iter()
                .map(|&q| DVec3::from_array(q))
                .collect();
            if points.len() < 2 || points.iter().any(|q| !q.is_finite()) {
                return Err(scene.error_at(
                    section.points.span(),
                    "a camera path needs at least 2 finite points",
                ));
            }
            let start = section.start.unwrap_or(first as f64);
            let end = section.end.unwrap_or(last as f64);
            if !(end >= start) || !start.is_finite() || !end.is_finite() {
                return Err(scene.error_at(
                    p.span(),
                    format!("camera path: end {end} must not be before start {start}"),
                ));
            }
            Ok(CameraMotion::Path(CameraPath::new(
                points,
                section.curve,
                start,
                end,
                section.ease,
            )))
        }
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
