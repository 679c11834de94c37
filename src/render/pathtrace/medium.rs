//! The participating medium a path travels through: the classified volume inside its box
//! and the frame's clipping, with free-flight sampling by delta tracking and transmittance
//! by ratio tracking, both against the majorants of the macrocells a ray crosses.

use super::majorant::Majorants;
use super::rng::PathRng;
use crate::render::camera::Ray;
use crate::render::classify::Classifier;
use crate::render::clip::Clipping;
use crate::render::ray_interval;
use crate::volume::grid::Field;
use glam::{DAffine3, DVec3, Vec3};

/// Ratio tracking's transmittance below which Russian roulette decides whether the shadow
/// ray goes on (at this value) or ends in shadow.
const ROULETTE_TRANSMITTANCE: f64 = 0.1;

/// The medium of one frame.
pub(super) struct Medium<'a, F> {
    pub(super) classifier: &'a Classifier<'a, F>,
    pub(super) majorants: Majorants,
    pub(super) index_from_world: DAffine3,
    pub(super) index_max: DVec3,
    /// The clip planes and crop box, and the camera's clipping range as two planes (the
    /// slab it keeps, for rays from anywhere).
    pub(super) clipping: Clipping,
    /// The largest extinction, per world unit: larger is taken as this.
    pub(super) cap: f32,
}

/// The index-space ray `o + t d` and its interval `[t0, t1]` in the medium (t: world
/// distance along the world ray).
pub(super) type Interval = (DVec3, DVec3, f64, f64);

/// A real collision: its distance along the ray and the transfer function's colour there.
pub(super) struct Collision {
    pub(super) t: f64,
    pub(super) color: Vec3,
}

impl<F: Field> Medium<'_, F> {
    /// The index-space ray and its interval `[t0, t1]` in the medium, up to `reach`.
    #[inline]
    pub(super) fn interval(&self, ray: &Ray, reach: f64) -> Option<Interval> {
        let (o, d, t0, t1) =
            ray_interval(&self.index_from_world, self.index_max, &self.clipping, ray)?;
        let t1 = t1.min(reach);
        (t0 < t1).then_some((o, d, t0, t1))
    }

    /// Colour and (capped) extinction at index position `p`.
    #[inline]
    fn classify(&self, p: DVec3) -> (Vec3, f64) {
        let c = self.classifier.classify(p.as_vec3());
        (c.color, c.sigma_t.min(self.cap) as f64)
    }

    /// Whether the ray has a part in the medium at all.
    pub(super) fn crosses(&self, ray: &Ray) -> bool {
        self.interval(ray, f64::INFINITY).is_some()
    }

    /// Visits the tentative collisions of `[t0, t1]` along the index-space ray `o + t d` in
    /// order, at exponential distances of each piece's majorant, with their distance,
    /// colour, extinction and majorant, until `visit` returns false. `lookups` counts them.
    #[inline]
    fn tentative(
        &self,
        (o, d, t0, t1): Interval,
        rng: &mut PathRng,
        lookups: &mut u64,
        mut visit: impl FnMut(f64, Vec3, f64, f64, &mut PathRng) -> bool,
    ) {
        for piece in self.majorants.pieces(o, d, t0, t1) {
            if !(piece.sigma > 0.0) {
                continue;
            }
            let mut t = piece.t0;
            loop {
                t += rng.exponential(piece.sigma);
                if !(t < piece.t1) {
                    break;
                }
                *lookups += 1;
                let (color, sigma) = self.classify(o + d * t);
                if !visit(t, color, sigma, piece.sigma, rng) {
                    return;
                }
            }
        }
    }

    /// The first real collision on `interval` by delta tracking (Woodcock): each tentative
    /// collision is real with probability `sigma_t / majorant`. None: the ray leaves the
    /// medium. `lookups` counts the extinction lookups.
    pub(super) fn collide(
        &self,
        interval: Interval,
        rng: &mut PathRng,
        lookups: &mut u64,
    ) -> Option<Collision> {
        let mut hit = None;
        self.tentative(interval, rng, lookups, |t, color, sigma, majorant, rng| {
            let real = rng.uniform() * majorant < sigma;
            if real {
                hit = Some(Collision { t, color });
            }
            !real
        });
        hit
    }

    /// Transmittance over `interval` by ratio tracking: the product of
    /// `1 - sigma_t / majorant` over tentative collisions, with Russian roulette once it
    /// falls below [`ROULETTE_TRANSMITTANCE`] (unbiased; 0 when the roulette ends it).
    pub(super) fn transmittance(
        &self,
        interval: Interval,
        rng: &mut PathRng,
        lookups: &mut u64,
    ) -> f64 {
        let mut tr = 1.0f64;
        self.tentative(interval, rng, lookups, |_, _, sigma, majorant, rng| {
            tr *= (1.0 - sigma / majorant).max(0.0);
            if tr < ROULETTE_TRANSMITTANCE {
                if !(rng.uniform() * ROULETTE_TRANSMITTANCE < tr) {
                    tr = 0.0;
                    return false;
                }
                tr = ROULETTE_TRANSMITTANCE;
            }
            true
        });
        tr
    }
}
