//! Per-frame parameters: an [`Animation`] (the scene's camera motion, `[[track]]`s and
//! time-varying volume source, resolved by the planner) evaluated at a frame number into
//! the renderer's [`FrameParams`]. Pure and cheap, so `--dry-run` and tests call it freely,
//! and it needs no volume.
//!
//! Order of evaluation at frame f: the base camera of `[camera]`; then the orbit or path
//! moves it; then each track writes its target; then the transfer function is remapped by
//! `transfer.scale` / `transfer.shift`.

pub mod camera;
pub mod frames;
pub mod sequence;
pub mod track;

pub use camera::{CameraMotion, CameraPath, CameraRig, Orbit, PathCurve};

use crate::render::camera::{Camera, Projection};
use crate::render::clip::{ClipPlane, Clipping};
use crate::render::frame::FrameParams;
use crate::render::overlay::Overlays;
use crate::render::shade::Light;
use crate::transfer::TransferFunction;
use glam::{DVec3, Vec3};
use sequence::VolumeSequence;
use track::Track;

/// What varies over the frames of a scene, and the values it varies from.
#[derive(Clone, Debug)]
pub struct Animation {
    pub camera: CameraRig,
    /// Segment length in world units (before tracks).
    pub step: f64,
    /// The transfer function (before `transfer.scale` / `transfer.shift`).
    pub transfer: TransferFunction,
    /// Keyframe tracks, applied in order.
    pub tracks: Vec<Track>,
    /// The scene's lights (one headlight when it names none).
    pub lights: Vec<LightSpec>,
    pub clip: ClipSpec,
    /// Scalar clipping, slices and isosurfaces (tracks may move them per frame).
    pub overlays: Overlays,
    /// Time-varying volume files, when the source is a sequence.
    pub sequence: Option<VolumeSequence>,
}

impl Animation {
    /// Evaluates frame `frame`.
    pub fn frame(&self, frame: i64) -> FrameParams {
        let mut p = FrameParams {
            frame,
            camera: self.camera.motion.camera_at(&self.camera.base, frame),
            step: self.step,
            transfer: self.transfer.clone(),
            transfer_scale: 1.0,
            transfer_shift: 0.0,
            volume_file: self.sequence.as_ref().and_then(|s| s.path_of_frame(frame)),
            lights: Vec::new(),
            clipping: Clipping::default(),
            overlays: self.overlays.clone(),
        };
        for track in &self.tracks {
            track.apply(frame as f64, &mut p);
        }
        if p.transfer_scale != 1.0 || p.transfer_shift != 0.0 {
            p.transfer = self.transfer.remapped(p.transfer_scale, p.transfer_shift);
        }
        p.lights = resolve_lights(&self.lights, &p.camera);
        p.clipping = self.clip.at(&p.camera);
        p
    }
}

/// A light as the scene gives it; headlights are resolved per frame from the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightSpec {
    Headlight { radiance: Vec3 },
    Fixed(Light),
}

/// Static geometric clipping; the clipping range follows each frame's view direction.
#[derive(Clone, Debug, Default)]
pub struct ClipSpec {
    pub planes: Vec<ClipPlane>,
    pub crop: Option<(DVec3, DVec3)>,
    pub clipping_range: Option<(f64, f64)>,
}

impl ClipSpec {
    /// The clipping of a frame seen by `camera`.
    fn at(&self, camera: &Camera) -> Clipping {
        let forward = (camera.focal_point - camera.position).normalize();
        Clipping {
            planes: self.planes.clone(),
            crop: self.crop,
            range: self.clipping_range.map(|(near, far)| (near, far, forward)),
        }
    }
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
                Projection::Perspective => "perspective",
                Projection::Orthographic => "orthographic",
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
