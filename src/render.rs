//! Film from Plan + FrameParams: primary rays over tiles (rayon), each ray clipped to the
//! volume's box in index space and integrated front to back in segments of the plan's step.
//!
//! The sampler is chosen once per frame and the ray loop is monomorphised over it, so the
//! per-sample path has no branch on voxel type or interpolation. Each pixel depends only on
//! its own ray, so the frame is bit-identical for any thread count.

use crate::anim::FrameParams;
use crate::camera::Ray;
use crate::film::{Film, Pixel};
use crate::integrate::Accumulator;
use crate::plan::{Plan, VolumeSource};
use crate::scene::Interpolation;
use crate::transfer::TransferFunction;
use crate::volume::grid::{Field, Nearest, Trilinear};
use crate::volume::procedural::Procedural;
use crate::with_grid;
use glam::{DAffine3, DVec3, Vec3};
use rayon::prelude::*;

/// Tile edge in pixels: small enough to balance two to many threads, large enough to
/// amortise the task overhead.
const TILE: u32 = 16;

/// Renders one frame of the plan's volume.
pub fn render_frame(plan: &Plan, frame: &FrameParams) -> Film {
    render_volume(plan, &plan.volume, frame)
}

/// Renders one frame of `volume` (for sequences whose volume changes per frame).
pub fn render_volume(plan: &Plan, volume: &VolumeSource, frame: &FrameParams) -> Film {
    let geometry = volume.geometry();
    let ctx = RayContext {
        index_from_world: geometry.index_from_world(),
        index_max: geometry.index_max(),
        transfer: &frame.transfer,
        step: frame.step,
        early_termination: plan.settings.early_termination,
        background: plan.settings.background,
    };
    match (volume, plan.settings.interpolation) {
        (VolumeSource::Grid(v), Interpolation::Trilinear) => {
            with_grid!(v, g => render_with(&Trilinear(g), &ctx, plan, frame))
        }
        (VolumeSource::Grid(v), Interpolation::Nearest) => {
            with_grid!(v, g => render_with(&Nearest(g), &ctx, plan, frame))
        }
        (VolumeSource::Analytic { field, geometry }, _) => {
            let analytic = Analytic {
                field,
                world_from_index: geometry.world_from_index(),
            };
            render_with(&analytic, &ctx, plan, frame)
        }
    }
}

/// A procedural field evaluated in closed form at index-space positions.
struct Analytic<'a> {
    field: &'a Procedural,
    world_from_index: DAffine3,
}

impl Field for Analytic<'_> {
    fn sample(&self, p: Vec3) -> f32 {
        self.field
            .eval(self.world_from_index.transform_point3(p.as_dvec3())) as f32
    }
}

/// Per-frame constants of the ray loop.
struct RayContext<'a> {
    index_from_world: DAffine3,
    index_max: DVec3,
    transfer: &'a TransferFunction,
    step: f64,
    early_termination: f64,
    background: Vec3,
}

fn render_with<F: Field>(field: &F, ctx: &RayContext, plan: &Plan, frame: &FrameParams) -> Film {
    let (w, h) = (plan.width, plan.height);
    let rays = frame.camera.rays(w, h);
    let tiles_x = w.div_ceil(TILE);
    let tiles = tiles_x * h.div_ceil(TILE);
    let rendered: Vec<(u32, Vec<Pixel>)> = (0..tiles)
        .into_par_iter()
        .map(|t| {
            let (x0, y0) = ((t % tiles_x) * TILE, (t / tiles_x) * TILE);
            let mut px = Vec::with_capacity((TILE * TILE) as usize);
            for y in y0..(y0 + TILE).min(h) {
                for x in x0..(x0 + TILE).min(w) {
                    px.push(trace(field, ctx, rays.ray(x, y)));
                }
            }
            (t, px)
        })
        .collect();
    let mut pixels = vec![
        Pixel {
            rgba: [0.0; 4],
            depth: f32::INFINITY
        };
        (w * h) as usize
    ];
    for (t, px) in rendered {
        let (x0, y0) = ((t % tiles_x) * TILE, (t / tiles_x) * TILE);
        let tw = (x0 + TILE).min(w) - x0;
        for (i, p) in px.into_iter().enumerate() {
            let (x, y) = (x0 + i as u32 % tw, y0 + i as u32 / tw);
            pixels[(y * w + x) as usize] = p;
        }
    }
    Film {
        width: w,
        height: h,
        pixels,
    }
}

/// Integrates one primary ray.
fn trace<F: Field>(field: &F, ctx: &RayContext, ray: Ray) -> Pixel {
    let origin = ctx.index_from_world.transform_point3(ray.origin);
    let dir = ctx.index_from_world.transform_vector3(ray.direction);
    let mut acc = Accumulator::default();
    if let Some((t0, t1)) = clip_to_box(origin, dir, ctx.index_max) {
        let segments = ((t1 - t0) / ctx.step).ceil().max(1.0) as u64;
        for k in 0..segments {
            let ta = t0 + k as f64 * ctx.step;
            let tb = (ta + ctx.step).min(t1);
            let dt = tb - ta;
            if !(dt > 0.0) {
                break;
            }
            let tm = 0.5 * (ta + tb);
            let value = field.sample((origin + dir * tm).as_vec3());
            let (color, sigma_t) = ctx.transfer.classify(value);
            acc.emission_absorption(color, sigma_t, dt, tm);
            if acc.transmittance < ctx.early_termination {
                break;
            }
        }
    }
    let (rgba, depth) = acc.finish(ctx.background);
    Pixel { rgba, depth }
}

/// The part `[t0, t1]` (t0 >= 0) of the ray `o + t d` inside the box `[0, hi]`, by slabs.
/// Rays parallel to a face count as inside when they lie within the slab, faces included.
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
