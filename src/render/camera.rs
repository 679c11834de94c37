//! Cameras: perspective (vertical field of view) and orthographic (VTK's parallel scale),
//! placed by position, focal point and view-up as in VTK; primary rays in world space (f64).
//!
//! Pixel (0, 0) is the top-left corner of the image (EXR's order); rays pass through pixel
//! centres.

use glam::DVec3;
use serde::Deserialize;

#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    pub projection: Projection,
    pub position: DVec3,
    pub focal_point: DVec3,
    pub up: DVec3,
    /// Vertical field of view, degrees (perspective).
    pub fov_degrees: f64,
    /// Half the view height in world units (orthographic).
    pub parallel_scale: f64,
}

/// A ray `origin + t * direction`, with `direction` of unit length so `t` is world distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: DVec3,
    pub direction: DVec3,
}

/// Precomputed camera frame for one image size.
#[derive(Clone, Debug)]
pub struct RayGenerator {
    projection: Projection,
    position: DVec3,
    forward: DVec3,
    /// Image-plane axes scaled to half the view width and height.
    right: DVec3,
    up: DVec3,
    width: f64,
    height: f64,
}

impl Camera {
    /// Checks that the camera defines a view; the message says what to change.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("position", self.position),
            ("focal_point", self.focal_point),
            ("up", self.up),
        ] {
            if !(v.is_finite() && v.abs().max_element() <= MAX_COORDINATE) {
                return Err(format!(
                    "camera {name} {:?} must be finite and within 1e30",
                    v.to_array()
                ));
            }
        }
        let forward = self.focal_point - self.position;
        if !(forward.length() > 0.0) || !forward.is_finite() {
            return Err("camera position and focal_point must differ (and be finite)".into());
        }
        if forward.normalize().cross(self.up).length() < 1e-9 {
            return Err("camera up is parallel to the view direction; choose another up".into());
        }
        match self.projection {
            Projection::Perspective if !(self.fov_degrees > 0.0 && self.fov_degrees < 180.0) => {
                Err(format!(
                    "fov {} must be in (0, 180) degrees",
                    self.fov_degrees
                ))
            }
            Projection::Orthographic
                if !(self.parallel_scale > 0.0 && self.parallel_scale.is_finite()) =>
            {
                Err(format!(
                    "parallel_scale {} must be positive",
                    self.parallel_scale
                ))
            }
            _ => Ok(()),
        }
    }

    /// The ray generator for a `width` x `height` image; call [`Camera::validate`] first.
    pub fn rays(&self, width: u32, height: u32) -> RayGenerator {
        let forward = (self.focal_point - self.position).normalize();
        let right = forward.cross(self.up).normalize();
        let up = right.cross(forward);
        let aspect = width as f64 / height as f64;
        let half_height = match self.projection {
            Projection::Perspective => (self.fov_degrees.to_radians() * 0.5).tan(),
            Projection::Orthographic => self.parallel_scale,
        };
        RayGenerator {
            projection: self.projection,
            position: self.position,
            forward,
            right: right * half_height * aspect,
            up: up * half_height,
            width: width as f64,
            height: height as f64,
        }
    }
}

impl RayGenerator {
    /// The eye, when every ray starts there (perspective), as [`RayGenerator::ray`] gives
    /// it.
    pub fn eye(&self) -> Option<DVec3> {
        (self.projection == Projection::Perspective).then_some(self.position)
    }

    /// The ray through the centre of pixel (`x`, `y`).
    #[inline]
    pub fn ray(&self, x: u32, y: u32) -> Ray {
        self.ray_at(x as f64 + 0.5, y as f64 + 0.5)
    }

    /// The ray through film position (`px`, `py`), in pixels from the top-left corner of
    /// the image (pixel (x, y) spans [x, x + 1] x [y, y + 1]).
    #[inline]
    pub fn ray_at(&self, px: f64, py: f64) -> Ray {
        let sx = 2.0 * px / self.width - 1.0;
        let sy = 1.0 - 2.0 * py / self.height;
        let offset = self.right * sx + self.up * sy;
        match self.projection {
            Projection::Perspective => Ray {
                origin: self.position,
                direction: (self.forward + offset).normalize(),
            },
            Projection::Orthographic => Ray {
                origin: self.position + offset,
                direction: self.forward,
            },
        }
    }
}

/// The largest camera coordinate (the ray setup squares distances in f64).
pub const MAX_COORDINATE: f64 = 1e30;

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Projection {
    #[default]
    Perspective,
    Orthographic,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam(projection: Projection) -> Camera {
        Camera {
            projection,
            position: DVec3::new(0.0, 0.0, 10.0),
            focal_point: DVec3::ZERO,
            up: DVec3::Y,
            fov_degrees: 90.0,
            parallel_scale: 2.0,
        }
    }

    #[test]
    fn perspective_corner_rays_span_the_field_of_view() {
        let g = cam(Projection::Perspective).rays(2, 2);
        // Pixel (1, 0) is right and up; with fov 90 its centre is at half the half-extent.
        let r = g.ray(1, 0);
        let want = DVec3::new(0.5, 0.5, -1.0).normalize();
        assert!((r.direction - want).length() < 1e-12);
        assert_eq!(r.origin, DVec3::new(0.0, 0.0, 10.0));
    }

    #[test]
    fn orthographic_rays_are_parallel_and_offset() {
        let g = cam(Projection::Orthographic).rays(4, 2);
        let r = g.ray(0, 1);
        assert_eq!(r.direction, DVec3::new(0.0, 0.0, -1.0));
        // x: (2 * 0.5 / 4 - 1) * 2 * aspect 2 = -3; y: (1 - 2 * 1.5 / 2) * 2 = -1.
        assert!((r.origin - DVec3::new(-3.0, -1.0, 10.0)).length() < 1e-12);
    }

    #[test]
    fn degenerate_cameras_are_rejected() {
        let mut c = cam(Projection::Perspective);
        c.up = DVec3::Z;
        assert!(c.validate().unwrap_err().contains("parallel"));
        c.up = DVec3::Y;
        c.focal_point = c.position;
        assert!(c.validate().is_err());
    }
}
