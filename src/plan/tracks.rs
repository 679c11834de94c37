//! `[[track]]` tables -> [`Track`]s: each target name checked against [`Target::ALL`], each
//! key against its target's dimension and range, `render.step` keys in world units.

use crate::anim::track::{Curve, Target, Track};
use crate::error::Result;
use crate::scene::{Key, KeyValue, Scene, StepUnit};

/// Resolves `[[track]]` tables. `step_scale` converts `render.step` keys to world units
/// (the smallest voxel spacing when `step_unit = "voxel"`). `moved_by` names the camera
/// motion (`[camera.orbit]` / `[camera.path]`) that already sets the position, if any.
pub fn plan_tracks(scene: &Scene, step_scale: f64, moved_by: Option<&str>) -> Result<Vec<Track>> {
    let mut tracks: Vec<Track> = Vec::new();
    for t in &scene.file.track {
        let span = t.target.span();
        let name = t.target.get_ref();
        let target = Target::from_name(name).ok_or_else(|| {
            let names: Vec<&str> = Target::ALL.iter().map(|(n, _)| *n).collect();
            scene.error_at(
                span.clone(),
                format!(
                    "unknown track target `{name}`; the targets are: {}",
                    names.join(", ")
                ),
            )
        })?;
        if tracks.iter().any(|o| o.target == target) {
            return Err(scene.error_at(span, format!("`{name}` has two tracks; merge their keys")));
        }
        if let (Target::CameraPosition, Some(motion)) = (target, moved_by) {
            return Err(scene.error_at(
                span,
                format!("`camera.position` is already animated by {motion}; use one or the other"),
            ));
        }
        let keys_span = t.keys.span();
        let dim = target.dim();
        let mut frames = Vec::new();
        let mut values = Vec::new();
        for (i, Key(frame, value)) in t.keys.get_ref().iter().enumerate() {
            let v = match value {
                KeyValue::Scalar(x) if dim == 1 => vec![*x],
                KeyValue::Vector(v) if v.len() == dim => v.clone(),
                _ => {
                    let want = match dim {
                        1 => "a number".to_string(),
                        n => format!("a vector of {n} numbers"),
                    };
                    return Err(scene.error_at(
                        keys_span,
                        format!("key {i} of `{name}`: the value must be {want}"),
                    ));
                }
            };
            let ok = match target {
                Target::CameraFov => v[0] > 0.0 && v[0] < 180.0,
                Target::CameraParallelScale | Target::RenderStep | Target::TransferScale => {
                    v[0] > 0.0
                }
                Target::CameraPosition
                | Target::CameraFocalPoint
                | Target::CameraUp
                | Target::TransferShift => true,
            };
            if !ok {
                let range = match target {
                    Target::CameraFov => "in (0, 180) degrees",
                    _ => "positive",
                };
                return Err(scene.error_at(
                    keys_span,
                    format!("key {i} of `{name}`: {} must be {range}", v[0]),
                ));
            }
            let v = match target {
                Target::RenderStep => vec![v[0] * step_scale],
                _ => v,
            };
            frames.push(*frame);
            values.push(v);
        }
        let curve = Curve::new(frames, values, t.interpolation, t.ease)
            .map_err(|m| scene.error_at(keys_span, format!("`{name}`: {m}")))?;
        tracks.push(Track { target, curve });
    }
    Ok(tracks)
}

/// The factor from `render.step` units to world units.
pub fn step_scale(unit: StepUnit, min_spacing: f64) -> f64 {
    match unit {
        StepUnit::Voxel => min_spacing,
        StepUnit::World => 1.0,
    }
}
