//! Everything that may vary from frame to frame, evaluated by the animation layer; the
//! renderer reads these, never the scene's static values.

use crate::render::camera::Camera;
use crate::render::clip::Clipping;
use crate::render::overlay::Overlays;
use crate::render::shade::Light;
use crate::transfer::TransferFunction;
use std::path::PathBuf;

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
