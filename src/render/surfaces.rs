//! Surfaces met by a primary ray, composited with the volume in depth order: slices,
//! isosurfaces (the exact roots of the trilinear cubic in every cell the ray crosses) and
//! the boundaries of hard scalar-clip ranges and transfer-function steps, which split the
//! volume integral so that no segment straddles one.

use super::trace::{FrameSetup, March};
use crate::render::camera::Ray;
use crate::render::integrate::{march_source, Accumulator, MarchSettings, Segment, Source};
use crate::render::overlay::{crossings, Isosurface};
use crate::render::settings::Order;
use crate::render::shade::{Shading, ShadingModel};
use crate::volume::grid::Field;
use glam::Vec3;

/// A surface met by a ray: its distance and what it does to the light.
#[derive(Clone, Copy, Debug)]
pub(super) struct SurfaceHit {
    t: f64,
    segment: Segment,
}

/// The volume integral of `[t0, t1]` (visible only inside `runs`, when given) with the
/// surface hits (sorted by distance) composited in depth order, in the settings' order;
/// front to back stops at early termination.
pub(super) fn march_around_surfaces(
    settings: &MarchSettings,
    t0: f64,
    t1: f64,
    runs: Option<&[(f64, f64)]>,
    hits: &[SurfaceHit],
    acc: &mut Accumulator,
    source: &impl Source,
) {
    match settings.order {
        Order::FrontToBack => {
            let mut cursor = t0;
            let part = |a: f64, b: f64| settings.part(a, b, t0, t1);
            for h in hits {
                if !march_source(&part(cursor, h.t), cursor, h.t, runs, acc, source) {
                    return;
                }
                if source.owns(h.t) {
                    acc.push_back(h.segment, h.t);
                }
                cursor = h.t;
                if acc.transmittance < settings.early_termination {
                    return;
                }
            }
            march_source(&part(cursor, t1), cursor, t1, runs, acc, source);
        }
        Order::BackToFront => {
            let mut cursor = t1;
            let part = |a: f64, b: f64| settings.part(a, b, t0, t1);
            for h in hits.iter().rev() {
                march_source(&part(h.t, cursor), h.t, cursor, runs, acc, source);
                if source.owns(h.t) {
                    acc.push_front(h.segment, h.t);
                }
                cursor = h.t;
            }
            march_source(&part(t0, cursor), t0, cursor, runs, acc, source);
        }
    }
}

/// Phong coefficients for isosurfaces when the scene has no `[shading]`.
const SURFACE_SHADING: Shading = Shading {
    ambient: 0.1,
    diffuse: 0.7,
    specular: 0.2,
    specular_power: 10.0,
    model: ShadingModel::BlinnPhong,
    two_sided: true,
};

impl<F: Field> FrameSetup<'_, F> {
    /// Slice and isosurface hits on the ray's interval, sorted by distance.
    pub(super) fn surface_hits(&self, ray: &Ray, m: &March, to_eye: Vec3) -> Vec<SurfaceHit> {
        let field = self.classifier.field;
        let mut hits = Vec::new();
        let surface = |color: Vec3, alpha: f32| Segment {
            radiance: (color * alpha).as_dvec3(),
            transmittance: 1.0 - alpha as f64,
        };
        for slice in &self.overlays.slices {
            let Some(t) = slice.hit(ray.origin, ray.direction) else {
                continue;
            };
            if !(t >= m.t0 && t <= m.t1) {
                continue;
            }
            let p = m.at(t);
            let v = field.sample(p);
            if !v.is_finite() {
                continue;
            }
            let g = if slice.contours.is_some() {
                self.classifier.grad_world * field.gradient(p)
            } else {
                Vec3::ZERO
            };
            let (color, mut alpha) = slice.shade(v, g);
            if let Some(clip) = self.overlays.scalar_clip.as_ref().filter(|c| c.slices) {
                alpha *= clip.weight(v);
            }
            if alpha > 0.0 {
                hits.push(SurfaceHit {
                    t,
                    segment: surface(color, alpha),
                });
            }
        }
        // Isosurfaces, and the boundaries of hard scalar clip ranges: transparent split
        // points, so that no segment straddles a boundary and clipping is exact.
        let mut targets: Vec<(f64, Option<&Isosurface>)> = self
            .overlays
            .isosurfaces
            .iter()
            .map(|i| (i.value as f64, Some(i)))
            .collect();
        targets.extend(self.splits.iter().map(|&k| (k as f64, None)));
        if let Some(clip) = self.overlays.scalar_clip.as_ref().filter(|c| c.soft == 0.0) {
            targets.extend(
                clip.ranges
                    .iter()
                    .flat_map(|&(lo, hi)| [(lo as f64, None), (hi as f64, None)]),
            );
        }
        if !targets.is_empty() {
            let shading = self.shading.unwrap_or(SURFACE_SHADING);
            let tolerance = 1e-9 * (m.t1 - m.t0).max(1e-300);
            let mut add = |t: f64, gradient_index: Vec3, iso: Option<&Isosurface>| {
                let Some(iso) = iso else {
                    hits.push(SurfaceHit {
                        t,
                        segment: Segment::EMPTY,
                    });
                    return;
                };
                let x = ray.origin + ray.direction * t;
                let g = self.classifier.grad_world * gradient_index;
                let color = shading.shade(iso.color, g, x.as_vec3(), to_eye, self.lights);
                hits.push(SurfaceHit {
                    t,
                    segment: surface(color, iso.opacity),
                });
            };
            let values: Vec<f64> = targets.iter().map(|&(value, _)| value).collect();
            let h = (0.5 / m.dir.length()).min(self.step);
            let ranges = self.skip.as_ref().map(|cells| cells.macrocells());
            let run = [(m.t0, m.t1)];
            crossings(
                field,
                ranges,
                (m.origin, m.dir),
                run,
                &values,
                h,
                tolerance,
                |t, k, g| {
                    add(t, g, targets[k].1);
                    true
                },
            );
        }
        hits.sort_by(|a, b| a.t.total_cmp(&b.t));
        // A root on a face shared by two cells is found in both.
        hits.dedup_by(|a, b| a.t == b.t && a.segment == b.segment);
        hits
    }
}
