//! Geometric clipping of a ray's parameter interval, analytically (no stair steps): clip
//! planes (each keeps `dot(x - origin, normal) >= 0`), an axis-aligned crop box and the
//! camera's near/far clipping range. All of them are convex, so a ray keeps one interval.

use crate::render::camera::Ray;
use glam::{DAffine3, DVec3};

/// A half-space kept: the points x with `dot(x - origin, normal) >= 0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClipPlane {
    pub origin: DVec3,
    pub normal: DVec3,
}

/// All geometric clipping of one frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Clipping {
    pub planes: Vec<ClipPlane>,
    /// World-space box kept (min, max).
    pub crop: Option<(DVec3, DVec3)>,
    /// Distances along the camera's forward axis kept, and that axis.
    pub range: Option<(f64, f64, DVec3)>,
}

impl Clipping {
    pub fn is_empty(&self) -> bool {
        self.planes.is_empty() && self.crop.is_none() && self.range.is_none()
    }

    /// The part of `[t0, t1]` of `ray` that every clip keeps.
    #[inline(always)]
    pub fn clip(&self, ray: &Ray, mut t0: f64, mut t1: f64) -> Option<(f64, f64)> {
        let (o, d) = (ray.origin, ray.direction);
        for p in &self.planes {
            let dist = (o - p.origin).dot(p.normal);
            let rate = d.dot(p.normal);
            if rate == 0.0 {
                if dist < 0.0 {
                    return None;
                }
                continue;
            }
            let t = -dist / rate;
            if rate > 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
        if let Some((lo, hi)) = self.crop {
            for a in 0..3 {
                if d[a] == 0.0 {
                    if o[a] < lo[a] || o[a] > hi[a] {
                        return None;
                    }
                    continue;
                }
                let (mut near, mut far) = ((lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]);
                if near > far {
                    std::mem::swap(&mut near, &mut far);
                }
                t0 = t0.max(near);
                t1 = t1.min(far);
            }
        }
        if let Some((near, far, forward)) = self.range {
            let rate = d.dot(forward);
            if rate <= 0.0 {
                return None;
            }
            t0 = t0.max(near / rate);
            t1 = t1.min(far / rate);
        }
        (t0 < t1).then_some((t0, t1))
    }
}

/// The ray in index space (origin, direction per world unit of `t`) and the interval
/// `[t0, t1]` of it inside the volume box `[0, index_max]` that `clipping` keeps.
#[inline(always)]
pub fn ray_interval(
    index_from_world: &DAffine3,
    index_max: DVec3,
    clipping: &Clipping,
    ray: &Ray,
) -> Option<(DVec3, DVec3, f64, f64)> {
    let origin = index_from_world.transform_point3(ray.origin);
    let dir = index_from_world.transform_vector3(ray.direction);
    ray_interval_in(origin, dir, index_max, clipping, ray)
}

/// [`ray_interval`] of `ray`, given in index space as `origin` and `dir`.
#[inline(always)]
pub(crate) fn ray_interval_in(
    origin: DVec3,
    dir: DVec3,
    index_max: DVec3,
    clipping: &Clipping,
    ray: &Ray,
) -> Option<(DVec3, DVec3, f64, f64)> {
    let (t0, t1) = clip_to_box(origin, dir, index_max)?;
    let (t0, t1) = clipping.clip(ray, t0, t1)?;
    Some((origin, dir, t0, t1))
}

/// The part `[t0, t1]` (t0 >= 0) of the ray `o + t d` inside the box `[0, hi]`, by slabs.
/// Rays parallel to a face count as inside when they lie within the slab, faces included.
#[inline(always)]
pub fn clip_to_box(o: DVec3, d: DVec3, hi: DVec3) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for a in 0..3 {
        if d[a] == 0.0 {
            if o[a] < 0.0 || o[a] > hi[a] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d[a];
        let (mut near, mut far) = ((0.0 - o[a]) * inv, (hi[a] - o[a]) * inv);
        if near > far {
            std::mem::swap(&mut near, &mut far);
        }
        t0 = t0.max(near);
        t1 = t1.min(far);
    }
    (t0 < t1 && t1.is_finite()).then_some((t0, t1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray() -> Ray {
        Ray {
            origin: DVec3::new(0.0, 0.0, 5.0),
            direction: -DVec3::Z,
        }
    }

    #[test]
    fn a_plane_keeps_its_positive_side() {
        let c = Clipping {
            planes: vec![ClipPlane {
                origin: DVec3::ZERO,
                normal: DVec3::Z,
            }],
            ..Default::default()
        };
        assert_eq!(c.clip(&ray(), 4.0, 6.0), Some((4.0, 5.0)));
        let flipped = Clipping {
            planes: vec![ClipPlane {
                origin: DVec3::ZERO,
                normal: -DVec3::Z,
            }],
            ..Default::default()
        };
        assert_eq!(flipped.clip(&ray(), 4.0, 6.0), Some((5.0, 6.0)));
        let parallel = Clipping {
            planes: vec![ClipPlane {
                origin: DVec3::new(1.0, 0.0, 0.0),
                normal: DVec3::X,
            }],
            ..Default::default()
        };
        assert_eq!(parallel.clip(&ray(), 4.0, 6.0), None);
    }

    #[test]
    fn crop_box_and_clipping_range() {
        let c = Clipping {
            crop: Some((DVec3::splat(-1.0), DVec3::new(1.0, 1.0, 0.5))),
            ..Default::default()
        };
        assert_eq!(c.clip(&ray(), 0.0, 100.0), Some((4.5, 6.0)));
        let r = Clipping {
            range: Some((4.8, 5.5, -DVec3::Z)),
            ..Default::default()
        };
        assert_eq!(r.clip(&ray(), 4.0, 6.0), Some((4.8, 5.5)));
    }

    #[test]
    fn box_clipping() {
        let hi = DVec3::splat(2.0);
        let (t0, t1) = clip_to_box(DVec3::new(-1.0, 1.0, 1.0), DVec3::X, hi).unwrap();
        assert_eq!((t0, t1), (1.0, 3.0));
        // Starting inside: t0 = 0.
        assert_eq!(
            clip_to_box(DVec3::splat(1.0), -DVec3::Z, hi),
            Some((0.0, 1.0))
        );
        // Parallel to a face, in its plane: inside; just outside: miss.
        assert!(clip_to_box(DVec3::new(-1.0, 0.0, 2.0), DVec3::X, hi).is_some());
        assert!(clip_to_box(DVec3::new(-1.0, 0.0, 2.0 + 1e-9), DVec3::X, hi).is_none());
        // Pointing away.
        assert!(clip_to_box(DVec3::new(-1.0, 1.0, 1.0), -DVec3::X, hi).is_none());
    }
}
