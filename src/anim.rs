//! Plan + frame number -> FrameParams: the per-frame values (camera) evaluated from the
//! scene's animation. Pure and cheap, so `--dry-run`-style tools can call it freely.

use crate::camera::Camera;
use crate::plan::{CameraRig, Plan};
use crate::transfer::TransferFunction;
use glam::DQuat;

/// Everything that may vary from frame to frame; the renderer reads these, not the plan's
/// static values.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameParams {
    pub frame: i64,
    pub camera: Camera,
    /// Segment length in world units.
    pub step: f64,
    pub transfer: TransferFunction,
}

/// Evaluates frame `frame` of the plan.
pub fn frame_params(plan: &Plan, frame: i64) -> FrameParams {
    FrameParams {
        frame,
        camera: camera_at(&plan.camera, frame),
        step: plan.settings.step,
        transfer: plan.transfer.clone(),
    }
}

fn camera_at(rig: &CameraRig, frame: i64) -> Camera {
    let mut cam = rig.base.clone();
    if let Some(o) = &rig.orbit {
        let phase = (frame - o.first_frame) as f64 / o.frame_count as f64;
        let rotation = DQuat::from_axis_angle(o.axis, std::f64::consts::TAU * o.turns * phase);
        cam.position = cam.focal_point + rotation * (cam.position - cam.focal_point);
        cam.up = rotation * cam.up;
    }
    cam
}
