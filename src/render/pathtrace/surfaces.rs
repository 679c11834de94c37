//! The surfaces a path meets besides the medium. Isosurfaces are Lambertian reflectors
//! (albedo: the isosurface's colour; two-sided; translucent with probability 1 - opacity)
//! that camera rays, scattered paths and shadow rays all meet. Slices are cards of
//! colour-mapped values that only camera rays see, composited in depth order as the other
//! models draw them: they neither reflect nor shadow light.

use super::majorant::Majorants;
use super::medium::Interval;
use super::rng::PathRng;
use crate::render::camera::Ray;
use crate::render::overlay::{crossings, Isosurface, ScalarClip, Slice};
use crate::render::scatter::orthonormal_basis;
use crate::volume::grid::Field;
use crate::volume::macrocells::Macrocells;
use glam::{DVec3, Mat3, Vec3};

/// How far (in voxels) a ray leaving a surface goes before it can meet a surface again:
/// far above the roots' precision (1e-9 of the ray's length), far below any feature.
const LEAVE_VOXELS: f64 = 1e-5;

/// The surfaces of one frame.
pub(super) struct Surfaces<'a, F> {
    pub(super) field: &'a F,
    /// Per macrocell, 1 where its value range holds an isovalue, else 0: the parts of a ray
    /// to search (None: all of it).
    pub(super) candidates: Option<Majorants>,
    /// Index-space gradients to world-space ones.
    pub(super) grad_world: Mat3,
    pub(super) isosurfaces: &'a [Isosurface],
    /// The isosurfaces' values.
    pub(super) values: Vec<f64>,
    pub(super) slices: &'a [Slice],
    /// The scalar clip, where it applies to slices.
    pub(super) slice_clip: Option<&'a ScalarClip>,
}

/// An isosurface a path reflects from: its distance, the unit world normal facing the
/// path, and its albedo.
#[derive(Clone, Copy, Debug)]
pub(super) struct Reflector {
    pub(super) t: f64,
    pub(super) normal: DVec3,
    pub(super) albedo: DVec3,
}

/// A slice a camera ray crosses: its distance, colour and opacity.
#[derive(Clone, Copy, Debug)]
pub(super) struct Card {
    pub(super) t: f64,
    pub(super) color: DVec3,
    pub(super) alpha: f64,
}

impl<F: Field> Surfaces<'_, F> {
    /// Whether paths can meet an isosurface.
    pub(super) fn reflect(&self) -> bool {
        !self.isosurfaces.is_empty()
    }

    /// The isosurface crossings of `(o, d, t0, t1)` past `from` (and past a surface the ray
    /// leaves there) up to `reach`, in order: `visit(t, isosurface, index gradient)` until
    /// it returns false.
    fn crossings(
        &self,
        (o, d, t0, t1): Interval,
        from: f64,
        reach: f64,
        mut visit: impl FnMut(f64, &Isosurface, Vec3) -> bool,
    ) {
        let speed = d.length();
        let t0 = t0.max(from + LEAVE_VOXELS / speed);
        let t1 = t1.min(reach);
        if !(t0 < t1) {
            return;
        }
        let tolerance = 1e-9 * (t1 - t0).max(1e-300);
        // Only the macrocells that may hold an isovalue (all of the ray without them).
        let candidates = self.candidates.iter().flat_map(|c| c.pieces(o, d, t0, t1));
        let runs = candidates
            .filter(|piece| piece.sigma > 0.0)
            .map(|piece| (piece.t0, piece.t1))
            .chain(self.candidates.is_none().then_some((t0, t1)));
        crossings(
            self.field,
            None,
            (o, d),
            runs,
            &self.values,
            0.5 / speed,
            tolerance,
            |t, k, g| visit(t, &self.isosurfaces[k], g),
        );
    }

    /// The first isosurface the world ray along `direction` reflects from on its interval
    /// past `from`: each crossing reflects with probability its opacity (a uniform number
    /// is drawn for translucent ones only).
    pub(super) fn reflector(
        &self,
        interval: Interval,
        direction: DVec3,
        from: f64,
        rng: &mut PathRng,
    ) -> Option<Reflector> {
        let mut hit = None;
        self.crossings(interval, from, f64::INFINITY, |t, iso, g| {
            let opacity = iso.opacity as f64;
            if !(opacity > 0.0) || (opacity < 1.0 && !(rng.uniform() < opacity)) {
                return true;
            }
            let world = (self.grad_world * g).as_dvec3();
            let normal = if world.length_squared() > 0.0 && world.is_finite() {
                world.normalize()
            } else {
                -direction
            };
            hit = Some(Reflector {
                t,
                normal: if normal.dot(direction) > 0.0 {
                    -normal
                } else {
                    normal
                },
                albedo: iso.color.clamp(Vec3::ZERO, Vec3::ONE).as_dvec3(),
            });
            false
        });
        hit
    }

    /// The fraction of light that passes the isosurfaces on the interval between `from`
    /// and `reach`: the product of 1 - opacity over the crossings (0 at an opaque one).
    pub(super) fn transmittance(&self, interval: Interval, from: f64, reach: f64) -> f64 {
        let mut tr = 1.0;
        self.crossings(interval, from, reach, |_, iso, _| {
            tr *= (1.0 - iso.opacity as f64).clamp(0.0, 1.0);
            tr > 0.0
        });
        tr
    }

    /// The nearest slice the camera ray (`ray`, in index space `(o, d)` on `[t0, t1]`)
    /// crosses strictly after `from` and before `reach`, with its colour and opacity where
    /// it is crossed (the opacity weighted by the scalar clip where that applies to
    /// slices); slices of opacity 0 there are passed.
    pub(super) fn card(
        &self,
        ray: &Ray,
        (o, d, t0, t1): Interval,
        from: f64,
        reach: f64,
    ) -> Option<Card> {
        let mut best: Option<Card> = None;
        for slice in self.slices {
            let Some(t) = slice.hit(ray.origin, ray.direction) else {
                continue;
            };
            let nearer = best.is_none_or(|b| t < b.t);
            if !(t > from && t < reach && t >= t0 && t <= t1 && nearer) {
                continue;
            }
            let p = (o + d * t).as_vec3();
            let v = self.field.sample(p);
            if !v.is_finite() {
                continue;
            }
            let g = if slice.contours.is_some() {
                self.grad_world * self.field.gradient(p)
            } else {
                Vec3::ZERO
            };
            let (color, mut alpha) = slice.shade(v, g);
            if let Some(clip) = self.slice_clip {
                alpha *= clip.weight(v);
            }
            if alpha > 0.0 {
                best = Some(Card {
                    t,
                    color: color.as_dvec3(),
                    alpha: alpha.min(1.0) as f64,
                });
            }
        }
        best
    }
}

/// Per macrocell of `cells`, 1 where its value range holds the value of one of
/// `isosurfaces`, else 0 ([`Surfaces::candidates`]).
pub(super) fn candidates(cells: &Macrocells, isosurfaces: &[Isosurface]) -> Majorants {
    Majorants::per_range(cells, |(lo, hi)| {
        let holds = isosurfaces.iter().any(|i| i.value >= lo && i.value <= hi);
        if holds {
            1.0
        } else {
            0.0
        }
    })
}

/// A direction about the unit normal `n` drawn with density cos / pi (the Lambertian
/// reflector's importance sampling) from two uniform numbers in [0, 1).
pub(super) fn cosine_hemisphere(n: DVec3, u: [f64; 2]) -> DVec3 {
    let cos = u[0].sqrt();
    let sin = (1.0 - u[0]).max(0.0).sqrt();
    let (sp, cp) = (2.0 * std::f64::consts::PI * u[1]).sin_cos();
    let (t, b) = orthonormal_basis(n);
    (t * (sin * cp) + b * (sin * sp) + n * cos).normalize()
}
