//! `[camera]`, `[camera.orbit]` and `[camera.path]` -> the base camera and its motion.

use crate::anim::{CameraMotion, CameraPath, CameraRig, Orbit};
use crate::error::Result;
use crate::render::camera::Camera;
use crate::scene::Scene;
use glam::DVec3;

/// Resolves `[camera.orbit]` / `[camera.path]` for the base camera over the scene's frames.
fn camera_motion(scene: &Scene, base: &Camera, frames: &[i64]) -> Result<CameraMotion> {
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

pub(super) fn camera_rig(scene: &Scene, frames: &[i64]) -> Result<CameraRig> {
    let c = &scene.file.camera;
    let base = Camera {
        projection: c.projection,
        position: DVec3::from_array(*c.position.get_ref()),
        focal_point: DVec3::from_array(c.focal_point),
        up: DVec3::from_array(*c.up.get_ref()),
        fov_degrees: *c.fov.get_ref(),
        parallel_scale: *c.parallel_scale.get_ref(),
    };
    base.validate()
        .map_err(|m| scene.error_at(c.position.span(), m))?;
    let motion = camera_motion(scene, &base, frames)?;
    Ok(CameraRig { base, motion })
}
