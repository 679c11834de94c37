//! `[camera]`, `[camera.orbit]` and `[camera.path]` -> the base camera and its motion.

use crate::anim::{CameraMotion, CameraPath, CameraRig, Orbit};
use crate::error::Result;
use crate::render::camera::Camera;
use crate::scene::Scene;
use crate::volume::Geometry;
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

/// The base camera and its motion; `[camera] fit` frames the volume's box (`geometry`) in
/// an image of `size` pixels first.
pub(super) fn camera_rig(
    scene: &Scene,
    frames: &[i64],
    geometry: &Geometry,
    size: (u32, u32),
) -> Result<CameraRig> {
    let c = &scene.file.camera;
    let mut base = Camera {
        projection: c.projection,
        position: DVec3::from_array(*c.position.get_ref()),
        focal_point: DVec3::from_array(c.focal_point),
        up: DVec3::from_array(*c.up.get_ref()),
        fov_degrees: *c.fov.get_ref(),
        parallel_scale: *c.parallel_scale.get_ref(),
    };
    base.validate()
        .map_err(|m| scene.error_at(c.position.span(), m))?;
    if c.fit {
        base = fit(&base, geometry.world_bounds(), size);
    }
    let motion = camera_motion(scene, &base, frames)?;
    Ok(CameraRig { base, motion })
}

/// `camera` moved along its view direction so that the bounding sphere of the box `(lo,
/// hi)` fits the view, looking at the box's centre, as VTK's `vtkRenderer::ResetCamera`
/// (ParaView's reset camera) does: the sphere's radius is half the box's diagonal, the
/// distance `radius / sin(angle / 2)` with the vertical view angle (the horizontal one
/// when the image is taller than wide), the parallel scale the radius (divided by the
/// aspect ratio then). The view direction and `up` are kept.
pub fn fit(camera: &Camera, (lo, hi): (DVec3, DVec3), (w, h): (u32, u32)) -> Camera {
    let center = 0.5 * (lo + hi);
    let radius = 0.5 * (hi - lo).length();
    let radius = if radius > 0.0 { radius } else { 0.5 };
    let aspect = w as f64 / h as f64;
    let mut angle = camera.fov_degrees.to_radians();
    let mut parallel_scale = radius;
    if aspect < 1.0 {
        angle = 2.0 * ((angle * 0.5).tan() * aspect).atan();
        parallel_scale /= aspect;
    }
    let distance = radius / (angle * 0.5).sin();
    let back = (camera.position - camera.focal_point).normalize();
    Camera {
        focal_point: center,
        position: center + distance * back,
        parallel_scale,
        ..camera.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::camera::Projection;

    #[test]
    fn fit_frames_the_bounding_sphere_as_vtk_reset_camera() {
        let camera = Camera {
            projection: Projection::Perspective,
            position: DVec3::new(10.0, 0.0, 0.0),
            focal_point: DVec3::new(20.0, 0.0, 0.0),
            up: DVec3::Z,
            fov_degrees: 30.0,
            parallel_scale: 1.0,
        };
        let bounds = (DVec3::ZERO, DVec3::new(2.0, 2.0, 1.0));
        let c = fit(&camera, bounds, (400, 300));
        // VTK: radius = |diagonal| / 2 = 1.5, distance = 1.5 / sin(15 degrees).
        assert_eq!(c.focal_point, DVec3::new(1.0, 1.0, 0.5));
        let d = 1.5 / 15f64.to_radians().sin();
        assert!((c.position - DVec3::new(1.0 - d, 1.0, 0.5)).length() < 1e-12);
        assert_eq!((c.up, c.parallel_scale), (DVec3::Z, 1.5));
        // Taller than wide: the horizontal angle and the scale over the aspect ratio.
        let c = fit(&camera, bounds, (300, 600));
        let half = (15f64.to_radians().tan() * 0.5).atan();
        assert!(((c.focal_point - c.position).length() - 1.5 / half.sin()).abs() < 1e-12);
        assert_eq!(c.parallel_scale, 3.0);
    }
}
