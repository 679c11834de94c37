//! The native ray caster: primary rays over tiles (rayon), each ray clipped to the volume's
//! box (in index space) and to the clip planes, crop box and clipping range (in world
//! space), then integrated in segments of the frame's step: classified by the transfer
//! function, optionally shaded or lit by single scattering, and composited by the optical
//! model and blend mode.
//!
//! The sampler is chosen once per frame and the ray loop is monomorphised over it, so the
//! per-sample path has no branch on voxel type or interpolation; a scene without shading,
//! gradient opacity or scattering never computes a gradient. Each pixel depends only on
//! its own ray, so the frame is bit-identical for any thread count.

use super::Renderer;
use crate::render::brick::BrickBounds;
use crate::render::camera::{Ray, RayGenerator};
use crate::render::classify::{Classified, Classifier};
use crate::render::clip::{ray_interval, ray_interval_in, Clipping};
use crate::render::film::{Film, Pixel};
use crate::render::frame::FrameParams;
use crate::render::integrate::Segment;
use crate::render::integrate::{
    march_source, segment, segment_count, segment_or_empty, segments_left, tabulated_length,
    Accumulator, MarchSettings, PreintegrationTable, Sample, Source, TABLE_RESOLUTION,
};
use crate::render::kernel::{self, ScalarReason, TableLanes};
use crate::render::overlay::{Overlays, ScalarClip};
use crate::render::pathtrace::Job;
use crate::render::scatter::{
    choose_shadows, estimate_errors, Cells, Scattering, ShadowChoice, ShadowMethod,
    ShadowQuadrature, ShadowRays, ShadowTarget, TransmittanceGrid, SHADOW_SHARE,
};
use crate::render::settings::{Blend, Integrator, Interpolation, OpticalModel, Order};
use crate::render::shade::{world_gradient_matrix, Light, RayShading, Shading};
use crate::render::skip::VisibleCells;
use crate::render::surfaces::march_around_surfaces;
use crate::simd::LANES;
use crate::transfer::{TransferFunction, VisibleRanges};
use crate::volume::grid::{Field, Nearest, Tricubic, Trilinear, TrilinearWithGradients};
use crate::volume::paged;
use crate::volume::procedural::Procedural;
use crate::volume::VolumeSource;
use crate::with_grid;
use glam::{DAffine3, DVec3, Vec3};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// Tile edge in pixels: small enough to balance two to many threads, large enough to
/// amortise the task overhead.
const TILE: u32 = 16;

/// The tiles a `width` x `height` frame is traced in (what [`Renderer::tiles_done`] counts).
pub fn tiles_per_frame(width: u32, height: u32) -> u64 {
    width.div_ceil(TILE) as u64 * height.div_ceil(TILE) as u64
}

/// The whole frame ([`Job::Frame`]) and its nominal samples, or only the listed pixels (a
/// 1-row film of them) and 0: no caller reads a count of listed pixels. [`Job::Passes`] is
/// of multiple scattering; the other models render it as the whole frame, in one pass that
/// `on_pass` does not see.
pub(super) fn render(
    r: &Renderer,
    volume: &VolumeSource,
    frame: &FrameParams,
    job: Job<'_>,
) -> (Film, u64) {
    struct Render<'a> {
        job: Job<'a>,
    }
    impl WithField for Render<'_> {
        type Out = (Film, u64);
        fn with<F: Field>(
            self,
            field: &F,
            volume: &VolumeSource,
            r: &Renderer,
            frame: &FrameParams,
        ) -> (Film, u64) {
            render_with(field, volume, r, frame, self.job)
        }
    }
    with_field(r, volume, frame, Render { job })
}

/// [`Renderer::shadow_choices`] of the native caster: how single scattering lights the
/// frame, light by light (empty for the other models and without shadows).
pub(super) fn shadow_choices(
    r: &Renderer,
    volume: &VolumeSource,
    frame: &FrameParams,
) -> Vec<ShadowChoice> {
    struct Choices;
    impl WithField for Choices {
        type Out = Vec<ShadowChoice>;
        fn with<F: Field>(
            self,
            field: &F,
            volume: &VolumeSource,
            r: &Renderer,
            frame: &FrameParams,
        ) -> Vec<ShadowChoice> {
            let overlays = frame
                .overlays
                .without_unused_clip(sample_range(volume, r.spec.settings.interpolation));
            let classifier = classifier(field, volume, r, frame, &overlays);
            match shadow_plan(r, volume, frame, &classifier) {
                Some((_, Some((_, choices)))) => choices,
                _ => Vec::new(),
            }
        }
    }
    with_field(r, volume, frame, Choices)
}

/// Work on a frame that is generic over the field's sampler ([`with_field`]).
trait WithField {
    type Out;
    fn with<F: Field>(
        self,
        field: &F,
        volume: &VolumeSource,
        r: &Renderer,
        frame: &FrameParams,
    ) -> Self::Out;
}

/// `work` with the frame's sampler of `volume`, chosen once (so the per-sample path is
/// monomorphised over it).
fn with_field<W: WithField>(
    r: &Renderer,
    volume: &VolumeSource,
    frame: &FrameParams,
    work: W,
) -> W::Out {
    match (volume, r.spec.settings.interpolation) {
        (VolumeSource::Grid(v), Interpolation::Trilinear) => match needs_gradient(r, frame)
            .then(|| v.point_gradients())
            .flatten()
        {
            Some(gradients) => with_grid!(v, g => work.with(
                &TrilinearWithGradients(g, gradients),
                volume,
                r,
                frame,
            )),
            _ => with_grid!(v, g => work.with(&Trilinear(g), volume, r, frame)),
        },
        (VolumeSource::Grid(v), Interpolation::Nearest) => {
            with_grid!(v, g => work.with(&Nearest(g), volume, r, frame))
        }
        (VolumeSource::Grid(v), Interpolation::Tricubic) => {
            with_grid!(v, g => work.with(&Tricubic(g), volume, r, frame))
        }
        (VolumeSource::Analytic { field, geometry }, _) => {
            let analytic = Analytic {
                field,
                world_from_index: geometry.world_from_index(),
                index_max: geometry.index_max().as_vec3(),
            };
            work.with(&analytic, volume, r, frame)
        }
        (VolumeSource::Sparse(v), Interpolation::Trilinear) => {
            work.with(&crate::volume::sparse::SparseTrilinear(v), volume, r, frame)
        }
        (VolumeSource::Sparse(v), Interpolation::Nearest) => {
            work.with(&crate::volume::sparse::SparseNearest(v), volume, r, frame)
        }
        (VolumeSource::Sparse(v), Interpolation::Tricubic) => {
            work.with(&crate::volume::sparse::SparseTricubic(v), volume, r, frame)
        }
        (VolumeSource::Paged(v), Interpolation::Trilinear) => {
            if needs_gradient(r, frame) && v.stores_gradients() {
                work.with(&paged::PagedTrilinearWithGradients(v), volume, r, frame)
            } else {
                work.with(&paged::PagedTrilinear(v), volume, r, frame)
            }
        }
        (VolumeSource::Paged(v), Interpolation::Nearest) => {
            work.with(&paged::PagedNearest(v), volume, r, frame)
        }
        (VolumeSource::Paged(v), Interpolation::Tricubic) => {
            work.with(&paged::PagedTricubic(v), volume, r, frame)
        }
    }
}

/// The values at which classification with `clip` may not be smooth, sorted; only those next
/// to visible values (a kink between two transparent values changes nothing).
fn classification_kinks(transfer: &TransferFunction, clip: Option<&ScalarClip>) -> Vec<f32> {
    let mut kinks = transfer.kinks();
    if let Some(c) = clip {
        for &(lo, hi) in &c.ranges {
            kinks.extend([lo - c.soft, lo, hi, hi + c.soft]);
        }
    }
    kinks.retain(|&k| {
        let e = 1e-5 * k.abs().max(1.0);
        k.is_finite()
            && [k - e, k, k + e]
                .iter()
                .any(|&v| transfer.classify(v).1 > 0.0)
    });
    kinks.sort_by(f32::total_cmp);
    kinks.dedup();
    kinks
}

/// Whether anything in the frame (gradient opacity, Levoy contours, shading) needs gradients.
fn needs_gradient(r: &Renderer, frame: &FrameParams) -> bool {
    frame.transfer.needs_gradient() || r.spec.shading.is_some()
}

/// The values samples of `volume` can take: the data's range, widened by the Catmull-Rom
/// overshoot for tricubic interpolation (None for analytic fields: unbounded).
fn sample_range(volume: &VolumeSource, interpolation: Interpolation) -> Option<(f32, f32)> {
    match volume {
        VolumeSource::Analytic { .. } => None,
        _ => {
            let (lo, hi) = volume.value_range();
            let w = if interpolation == Interpolation::Tricubic {
                hi - lo
            } else {
                0.0
            };
            Some(((lo - w) as f32, (hi + w) as f32))
        }
    }
}

/// The length whose opacity the frame's classification table holds (None: no opacity in
/// it): the integrator's segment, for the models that composite opacity.
fn table_step(r: &Renderer, frame: &FrameParams) -> Option<f64> {
    let s = &r.spec.settings;
    tabulated_length(s.integrator, frame.step).filter(|_| {
        s.blend != Blend::Additive
            && matches!(
                s.model,
                OpticalModel::EmissionAbsorption | OpticalModel::SingleScattering
            )
    })
}

/// [`Renderer::vector_path`] of the native caster.
pub(super) fn vector_path(
    r: &Renderer,
    volume: &VolumeSource,
    frame: &FrameParams,
) -> Result<(), ScalarReason> {
    let overlays = frame
        .overlays
        .without_unused_clip(sample_range(volume, r.spec.settings.interpolation));
    let table = r.class_tables.table(&frame.transfer, table_step(r, frame));
    kernel::applies(
        &r.spec,
        volume,
        &frame.transfer,
        overlays.scalar_clip.is_some(),
        table.is_some(),
    )
}

/// A procedural field evaluated in closed form at index-space positions.
struct Analytic<'a> {
    field: &'a Procedural,
    world_from_index: DAffine3,
    index_max: Vec3,
}

impl Field for Analytic<'_> {
    fn index_max(&self) -> Vec3 {
        self.index_max
    }

    fn sample(&self, p: Vec3) -> f32 {
        self.field
            .eval(self.world_from_index.transform_point3(p.as_dvec3())) as f32
    }
}

/// Where single scattering gets light transmittance.
pub(super) enum Shadows<'a, F> {
    Unshadowed,
    /// The shadow rays and, per light, whether it takes them or a grid.
    Lit(ShadowRays<'a, Classifier<'a, F>>, Vec<LightShadow>),
}

/// How one light gets its transmittance.
pub(super) enum LightShadow {
    Rays,
    /// A transmittance grid, and (for `adaptive`) the probes' estimate of its error.
    Grid(TransmittanceGrid, f32),
}

/// Everything the ray loop needs for one frame.
pub(super) struct FrameSetup<'a, F> {
    pub(super) classifier: &'a Classifier<'a, F>,
    pub(super) index_from_world: DAffine3,
    /// A perspective frame's eye in index space (transformed once): every ray's origin.
    pub(super) eye: Option<DVec3>,
    pub(super) index_max: DVec3,
    pub(super) clipping: &'a Clipping,
    pub(super) step: f64,
    pub(super) early_termination: f64,
    pub(super) background: Vec3,
    pub(super) model: OpticalModel,
    pub(super) blend: Blend,
    pub(super) order: Order,
    pub(super) shading: Option<Shading>,
    pub(super) lights: &'a [Light],
    pub(super) scattering: Option<(&'a Scattering, Shadows<'a, F>)>,
    pub(super) integrator: Integrator,
    pub(super) tolerance: f64,
    /// `integrator = "preintegrated"`: the frame's table (docs/accuracy.md).
    pub(super) table: Option<PreintegrationTable>,
    /// `adaptive` and `reference` on a grid: the values at which the classification jumps
    /// (vertical steps of the transfer function). Rays are split where the trilinear value
    /// crosses one ([`FrameSetup::surface_hits`]), so no step or thin crossing of one lies
    /// inside a piece.
    pub(super) splits: Vec<f32>,
    /// `adaptive`: the other values at which the classification may not be smooth (and the
    /// steps too, on fields without cells), which it looks for between its samples.
    pub(super) kinks: Vec<f32>,
    pub(super) overlays: &'a Overlays,
    /// Empty-space skipping: the macrocells that may hold visible values.
    pub(super) skip: Option<VisibleCells<'a>>,
    /// Blocks of segments in vector code ([`crate::render::kernel`]), where the frame is an
    /// unclipped emission-absorption composite (unshaded or shaded, unlit by scattering) of
    /// a trilinear grid (f32, 8- or 16-bit integers) by a fixed-step integrator front to
    /// back, with a class table (so no gradient opacity), and the CPU has AVX2.
    pub(super) lanes: Option<TableLanes<'a>>,
    /// A split frame's part (`render --bricks`): the brick whose samples this process
    /// composites, over no background ([`crate::render::brick`]).
    pub(super) brick: Option<BrickBounds>,
}

fn render_with<F: Field>(
    field: &F,
    volume: &VolumeSource,
    r: &Renderer,
    frame: &FrameParams,
    job: Job<'_>,
) -> (Film, u64) {
    let s = &r.spec.settings;
    let geometry = volume.geometry();
    let index_from_world = geometry.index_from_world();
    let overlays = frame
        .overlays
        .without_unused_clip(sample_range(volume, s.interpolation));
    let classifier = classifier(field, volume, r, frame, &overlays);
    if s.model == OpticalModel::MultipleScattering {
        return crate::render::pathtrace::render(&classifier, r, volume, frame, &overlays, job);
    }
    let only = match job {
        Job::Pixels(list) => Some(list),
        Job::Frame | Job::Passes { .. } => None,
    };
    let scattering = scattering(r, volume, frame, &classifier);
    // `adaptive` shares its tolerance with the light transmittance where that has an error.
    let tolerance = match &scattering {
        Some((_, Shadows::Lit(rays, lights)))
            if s.integrator == Integrator::Adaptive
                && (matches!(rays.quadrature, ShadowQuadrature::Adaptive { .. })
                    || lights.iter().any(|l| matches!(l, LightShadow::Grid(..)))) =>
        {
            s.tolerance * (1.0 - SHADOW_SHARE)
        }
        _ => s.tolerance,
    };
    let (skip, splits, kinks) = skipping_and_kinks(r, volume, frame, &overlays, field.grid_dims());
    let lanes = lanes(r, volume, frame, &classifier);
    let rays = frame.camera.rays(r.spec.width, r.spec.height);
    let brick = part_bounds(r, volume);
    let setup = FrameSetup {
        brick,
        lanes,
        splits,
        kinks,
        skip,
        overlays: &overlays,
        classifier: &classifier,
        index_from_world,
        eye: rays.eye().map(|e| index_from_world.transform_point3(e)),
        index_max: geometry.index_max(),
        clipping: &frame.clipping,
        step: frame.step,
        early_termination: s.early_termination,
        // A part's pixels take the background when the parts are composited.
        background: if brick.is_some() {
            Vec3::ZERO
        } else {
            s.background
        },
        model: s.model,
        blend: s.blend,
        order: s.order,
        shading: r.spec.shading,
        lights: &frame.lights,
        scattering,
        integrator: s.integrator,
        tolerance,
        table: (s.integrator == Integrator::Preintegrated).then(|| {
            let model = if s.blend == Blend::Additive {
                OpticalModel::Emission
            } else {
                s.model
            };
            PreintegrationTable::build(&frame.transfer, model, frame.step, TABLE_RESOLUTION)
        }),
    };
    trace_frame(
        &setup,
        &rays,
        (r.spec.width, r.spec.height),
        only,
        &r.tiles_done,
    )
}

/// The brick of a split frame's part, in the volume's index space.
fn part_bounds(r: &Renderer, volume: &VolumeSource) -> Option<BrickBounds> {
    let brick = r.spec.brick?;
    // The job checks the bounds before it renders ([`Renderer::part_bounds`]); a brick the
    // volume cannot be cut into owns nothing.
    Some(
        brick
            .bounds(volume.geometry().index_max())
            .unwrap_or(BrickBounds::EMPTY),
    )
}

/// Where each pixel's ray enters the part's brick, within the volume and the clipping
/// (infinite where it does not): the parts' order along the ray when composited.
pub(super) fn entry_depths(r: &Renderer, volume: &VolumeSource, frame: &FrameParams) -> Vec<f32> {
    let Some(brick) = part_bounds(r, volume) else {
        return Vec::new();
    };
    let geometry = volume.geometry();
    let (ifw, hi) = (geometry.index_from_world(), geometry.index_max());
    let (w, h) = (r.spec.width, r.spec.height);
    let rays = frame.camera.rays(w, h);
    (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            let rays = &rays;
            (0..w).map(move |x| {
                let ray = rays.ray(x, y);
                ray_interval(&ifw, hi, &frame.clipping, &ray)
                    .map_or(f32::INFINITY, |(o, d, t0, t1)| {
                        brick.entry(o, d, t0, t1) as f32
                    })
            })
        })
        .collect()
}

/// The frame's classifier of `field`: the transfer function, its table for the frame's
/// step, the scalar clip, and the cells shadow rays have a closed form on.
fn classifier<'a, F: Field>(
    field: &'a F,
    volume: &VolumeSource,
    r: &'a Renderer,
    frame: &'a FrameParams,
    overlays: &'a Overlays,
) -> Classifier<'a, F> {
    let s = &r.spec.settings;
    let dims = field.grid_dims().filter(|d| d.iter().all(|&n| n >= 2));
    let cells = match (volume, s.interpolation, dims) {
        _ if frame.transfer.needs_gradient() => None,
        (VolumeSource::Grid(_) | VolumeSource::Paged(_), Interpolation::Trilinear, Some(dims)) => {
            Some(Cells {
                dims,
                nearest: false,
            })
        }
        (VolumeSource::Grid(_) | VolumeSource::Paged(_), Interpolation::Nearest, Some(dims)) => {
            Some(Cells {
                dims,
                nearest: true,
            })
        }
        _ => None,
    };
    Classifier {
        field,
        transfer: &frame.transfer,
        // Full segments (adaptive: pieces) take their opacity from the table.
        table: r.class_tables.table(&frame.transfer, table_step(r, frame)),
        needs_gradient: needs_gradient(r, frame),
        grad_world: world_gradient_matrix(volume.geometry().index_from_world().matrix3),
        scalar_clip: overlays.scalar_clip.as_ref(),
        cells,
    }
}

/// Single scattering's shadow rays for the frame and each light's [`ShadowChoice`] (None for
/// the other models; no rays without shadows). The rays take the frame's step (`exact`,
/// `riemann`), or are converged (`reference`, and `adaptive` where the closed form on cells
/// makes them exact), or step-controlled to [`SHADOW_SHARE`] of the tolerance (`adaptive`
/// elsewhere); `adaptive`'s budget for a grid is that share over the largest in-scattered
/// radiance the light can give ([`ShadowTarget::Budget`]).
#[allow(clippy::type_complexity)]
fn shadow_plan<'a, F: Field>(
    r: &'a Renderer,
    volume: &VolumeSource,
    frame: &'a FrameParams,
    classifier: &'a Classifier<'a, F>,
) -> Option<(
    &'a Scattering,
    Option<(ShadowRays<'a, Classifier<'a, F>>, Vec<ShadowChoice>)>,
)> {
    let s = r.spec.scattering.as_ref()?;
    let settings = &r.spec.settings;
    if settings.model != OpticalModel::SingleScattering {
        return None;
    }
    if !s.shadows {
        return Some((s, None));
    }
    let geometry = volume.geometry();
    // The closed form on cells is exact, and cheaper than step control at the tolerances
    // measured (docs/accuracy.md).
    let quadrature = match settings.integrator {
        Integrator::Adaptive if classifier.cells.is_none() => ShadowQuadrature::Adaptive {
            budget: SHADOW_SHARE * settings.tolerance,
        },
        Integrator::Adaptive | Integrator::Reference => ShadowQuadrature::Converged,
        _ => ShadowQuadrature::Fixed,
    };
    let rays = ShadowRays {
        extinction: classifier,
        index_from_world: geometry.index_from_world(),
        clipping: &frame.clipping,
        step: frame.step,
        quadrature,
        kinks: classification_kinks(&frame.transfer, classifier.scalar_clip),
    };
    let (lo, hi) = geometry.world_bounds();
    let primary = r.spec.width as f64 * r.spec.height as f64 * ((hi - lo).length() / frame.step);
    let brightest = brightest_color(&frame.transfer);
    let wfi = geometry.world_from_index();
    let choices = frame
        .lights
        .iter()
        .map(|light| {
            let target = match (settings.integrator, light) {
                (Integrator::Reference, _) => ShadowTarget::Converged,
                (Integrator::Adaptive, Light::Directional { radiance, .. }) => {
                    let source = s.albedo * brightest * radiance.max_element() * s.phase.max();
                    let n = frame.lights.len() as f64;
                    let budget = SHADOW_SHARE * settings.tolerance;
                    ShadowTarget::Budget((source > 0.0).then(|| budget / (n * source as f64)))
                }
                (Integrator::Adaptive, Light::Point { .. }) => ShadowTarget::Budget(None),
                _ => ShadowTarget::Step,
            };
            choose_shadows(s.method, target, geometry.dims, primary, || {
                estimate_errors(&rays, light, wfi)
            })
        })
        .collect();
    Some((s, Some((rays, choices))))
}

/// The largest colour component the transfer function gives (at its nodes and on either
/// side of its vertical steps).
fn brightest_color(transfer: &TransferFunction) -> f32 {
    transfer
        .kinks()
        .iter()
        .flat_map(|&k| {
            let e = 1e-5 * k.abs().max(1.0);
            [k - e, k, k + e]
        })
        .map(|v| transfer.classify(v).0.max_element())
        .fold(0.0, f32::max)
}

/// Single scattering's settings and light transmittance for the frame (None for the other
/// models): shadow rays, and a transmittance grid for each light [`shadow_plan`] gives one.
fn scattering<'a, F: Field>(
    r: &'a Renderer,
    volume: &VolumeSource,
    frame: &'a FrameParams,
    classifier: &'a Classifier<'a, F>,
) -> Option<(&'a Scattering, Shadows<'a, F>)> {
    let (s, plan) = shadow_plan(r, volume, frame, classifier)?;
    let Some((rays, choices)) = plan else {
        return Some((s, Shadows::Unshadowed));
    };
    let wfi = volume.geometry().world_from_index();
    let per_light = frame
        .lights
        .iter()
        .zip(choices)
        .map(|(light, choice)| match choice.method {
            ShadowMethod::Volume => {
                let error = match rays.quadrature {
                    ShadowQuadrature::Adaptive { .. } => choice.estimate.map_or(0.0, |e| e.grid),
                    _ => 0.0,
                };
                LightShadow::Grid(TransmittanceGrid::build(&rays, light, wfi), error as f32)
            }
            _ => LightShadow::Rays,
        })
        .collect();
    Some((s, Shadows::Lit(rays, per_light)))
}

/// The frame's visible macrocells (None: no skipping), and the classification's kinks: the
/// vertical steps that split rays on grids (`splits`) and the others `adaptive` looks for
/// between its samples (`kinks`).
fn skipping_and_kinks<'a>(
    r: &'a Renderer,
    volume: &'a VolumeSource,
    frame: &FrameParams,
    overlays: &Overlays,
    grid_dims: Option<[usize; 3]>,
) -> (Option<VisibleCells<'a>>, Vec<f32>, Vec<f32>) {
    let s = &r.spec.settings;
    let tricubic = s.interpolation == Interpolation::Tricubic;
    let clip_support = overlays.scalar_clip.as_ref().map(ScalarClip::support);
    let skip = (s.skip_empty && s.integrator != Integrator::Preintegrated)
        .then(|| VisibleRanges::of(&frame.transfer, clip_support.as_deref()))
        .flatten()
        .and_then(|visible| {
            Some(
                r.visible_cells
                    .visible(volume.macrocells()?, &visible, tricubic),
            )
        });
    let mut kinks = if matches!(s.integrator, Integrator::Adaptive | Integrator::Reference) {
        classification_kinks(&frame.transfer, overlays.scalar_clip.as_ref())
    } else {
        Vec::new()
    };
    // Steps split rays on grids (below): the walk then skips by macrocells too.
    let mut splits = Vec::new();
    if grid_dims.is_some() {
        let steps = frame.transfer.steps();
        (splits, kinks) = kinks.into_iter().partition(|k| steps.contains(k));
    }
    let skip =
        skip.filter(|cells| !cells.all_visible() || overlays.has_surfaces() || !splits.is_empty());
    (skip, splits, kinks)
}

/// The frame's vector kernel, where [`kernel::applies`] says the frame takes it.
fn lanes<'a, F: Field>(
    r: &Renderer,
    volume: &VolumeSource,
    frame: &FrameParams,
    classifier: &'a Classifier<'a, F>,
) -> Option<TableLanes<'a>> {
    let table = classifier.table.as_ref();
    kernel::applies(
        &r.spec,
        volume,
        &frame.transfer,
        classifier.scalar_clip.is_some(),
        table.is_some(),
    )
    .ok()?;
    // Shaded blocks take the gradients stored with the values.
    let gradients = match r.spec.shading {
        None => None,
        Some(_) => Some((classifier.field.lane_gradients()?, classifier.grad_world)),
    };
    let lanes = TableLanes::new(classifier.field.lane_grid()?, table?, frame.step, gradients);
    debug_assert!(
        lanes.is_some(),
        "kernel::applies and TableLanes::new disagree"
    );
    lanes
}

/// Traces the frame's tiles (or the listed pixels) with `setup`, counting each tile done in
/// `tiles_done` (progress bars read it).
fn trace_frame<F: Field>(
    setup: &FrameSetup<'_, F>,
    rays: &RayGenerator,
    (w, h): (u32, u32),
    only: Option<&[(u32, u32)]>,
    tiles_done: &AtomicU64,
) -> (Film, u64) {
    let error_aov = setup.integrator.estimates_error();
    if let Some(list) = only {
        // Jobs of a tile's worth of pixels (see the tiles below).
        let pixels: Vec<Pixel> = list
            .par_chunks((TILE * TILE) as usize)
            .map(|chunk| trace_pixels(setup, rays, Pixels::List(chunk)).0)
            .flatten_iter()
            .collect();
        let film = Film {
            width: list.len() as u32,
            height: 1,
            pixels,
            error_aov,
        };
        return (film, 0);
    }
    let tiles_x = w.div_ceil(TILE);
    let tiles = tiles_x * h.div_ceil(TILE);
    // Tile t's columns and rows (the image's last tiles are cut at its edges).
    let tile_of = |t: u32| {
        let (x0, y0) = ((t % tiles_x) * TILE, (t / tiles_x) * TILE);
        (x0..(x0 + TILE).min(w), y0..(y0 + TILE).min(h))
    };
    // One tile per job: rayon's adaptive splitting otherwise stops at a few long runs of
    // tiles, and where the visible matter is in one part of the image one thread keeps the
    // expensive run while the other idles (sparse frames scaled 1.63x on 2 threads).
    let rendered: Vec<(Vec<Pixel>, u64)> = (0..tiles)
        .into_par_iter()
        .with_max_len(1)
        .map(|t| {
            let (xs, ys) = tile_of(t);
            let traced = trace_pixels(setup, rays, Pixels::Tile(xs, ys));
            tiles_done.fetch_add(1, Ordering::Relaxed);
            traced
        })
        .collect();
    let samples = rendered.iter().map(|r| r.1).sum();
    // The tiles' rows into the image's, row by row in parallel: the copy and the first touch
    // of the frame's pages are not serial work between frames.
    let mut pixels: Vec<Pixel> = Vec::with_capacity((w * h) as usize);
    pixels.spare_capacity_mut()[..(w * h) as usize]
        .par_chunks_mut(w as usize)
        .enumerate()
        .for_each(|(y, row)| {
            let (band, within) = (y as u32 / TILE, (y as u32 % TILE) as usize);
            for t in band * tiles_x..(band + 1) * tiles_x {
                let (xs, _) = tile_of(t);
                let tw = xs.len();
                let from = &rendered[t as usize].0[within * tw..][..tw];
                for (out, p) in row[xs.start as usize..][..tw].iter_mut().zip(from) {
                    out.write(*p);
                }
            }
        });
    // SAFETY: the rows above wrote every one of the w * h pixels (the tiles cover the image).
    unsafe { pixels.set_len((w * h) as usize) };
    let film = Film {
        width: w,
        height: h,
        pixels,
        error_aov,
    };
    (film, samples)
}

/// The pixels one job traces.
enum Pixels<'a> {
    /// A tile's columns and rows, row by row.
    Tile(std::ops::Range<u32>, std::ops::Range<u32>),
    /// A list (a preview's).
    List(&'a [(u32, u32)]),
}

/// The `pixels` traced in order, and their nominal samples; compiled for AVX2 where the CPU
/// has it ([`trace_pixels_avx2`]).
fn trace_pixels<F: Field>(
    setup: &FrameSetup<'_, F>,
    rays: &RayGenerator,
    pixels: Pixels,
) -> (Vec<Pixel>, u64) {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::avx2() {
        // SAFETY: the CPU has AVX2.
        return unsafe { trace_pixels_avx2(setup, rays, pixels) };
    }
    setup.trace_pixels(rays, pixels)
}

/// [`FrameSetup::trace_pixels`] compiled for AVX2 (no FMA: the same IEEE operations as
/// without, and the rounding instructions in place of the library's `ceil` and `floor`), so
/// the per-ray work around the vector kernel takes the CPU's vector instructions too.
///
/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn trace_pixels_avx2<F: Field>(
    setup: &FrameSetup<'_, F>,
    rays: &RayGenerator,
    pixels: Pixels,
) -> (Vec<Pixel>, u64) {
    setup.trace_pixels(rays, pixels)
}

impl<F: Field> FrameSetup<'_, F> {
    /// The `pixels` traced in order, and their nominal samples. A tile's are two nested
    /// loops, so that the ray generator's per-row work stays out of the inner one.
    #[inline(always)]
    fn trace_pixels(&self, rays: &RayGenerator, pixels: Pixels) -> (Vec<Pixel>, u64) {
        let mut out = (Vec::new(), 0);
        match pixels {
            Pixels::Tile(xs, ys) => {
                out.0.reserve_exact(xs.len() * ys.len());
                for y in ys {
                    for x in xs.clone() {
                        self.trace_into(rays.ray(x, y), &mut out);
                    }
                }
            }
            Pixels::List(list) => {
                out.0.reserve_exact(list.len());
                for &(x, y) in list {
                    self.trace_into(rays.ray(x, y), &mut out);
                }
            }
        }
        out
    }

    /// [`Self::trace`] of `ray`, its pixel appended to `out` and its samples added.
    #[inline(always)]
    fn trace_into(&self, ray: Ray, out: &mut (Vec<Pixel>, u64)) {
        let (p, n) = self.trace(ray);
        out.0.push(p);
        out.1 += n;
    }

    /// Integrates one primary ray; also its nominal samples ([`nominal_samples`]).
    #[inline(always)]
    fn trace(&self, ray: Ray) -> (Pixel, u64) {
        let ifw = &self.index_from_world;
        // A perspective frame's rays all start at its eye, already in index space.
        let interval = match self.eye {
            Some(eye) => {
                let dir = ifw.transform_vector3(ray.direction);
                ray_interval_in(eye, dir, self.index_max, self.clipping, &ray)
            }
            None => ray_interval(ifw, self.index_max, self.clipping, &ray),
        };
        let Some((origin, dir, t0, t1)) = interval else {
            let background = Pixel {
                rgba: [self.background.x, self.background.y, self.background.z, 0.0],
                depth: f32::INFINITY,
                error: 0.0,
            };
            return (background, 0);
        };
        let march = March {
            origin,
            dir,
            t0,
            t1,
        };
        let mut error = 0.0;
        let (rgba, depth) = match self.blend {
            Blend::Composite | Blend::Additive => self.composite(&ray, &march, &mut error),
            Blend::Maximum | Blend::Minimum | Blend::Average => {
                let (rgba, depth, value) = self.projection(&march);
                if self.brick.is_some() {
                    // The composite picks the part holding the extreme value.
                    error = value;
                }
                (rgba, depth)
            }
        };
        (
            Pixel { rgba, depth, error },
            segment_count(t0, t1, self.step),
        )
    }

    /// The optical model's integral (or plain emission for the additive blend).
    /// `error` receives the integrator's estimate of the pixel's error (0 if it has none).
    #[inline(always)]
    fn composite(&self, ray: &Ray, m: &March, error: &mut f32) -> ([f32; 4], f32) {
        let model = if self.blend == Blend::Additive {
            OpticalModel::Emission
        } else {
            self.model
        };
        let to_eye = -ray.direction.as_vec3();
        let source = RaySource {
            setup: self,
            ray,
            m,
            to_eye,
            shading: self
                .shading
                .as_ref()
                .map(|s| s.for_ray(self.lights, to_eye)),
        };
        let settings = MarchSettings {
            model,
            order: self.order,
            step: self.step,
            early_termination: self.early_termination,
            integrator: self.integrator,
            tolerance: self.tolerance,
            table: self.table.as_ref(),
            kinks: &self.kinks,
        };
        // A match, not a closure: the walk is inlined here, compiled for AVX2 with the rest.
        #[allow(clippy::manual_map)]
        let runs = match &self.skip {
            Some(cells) => Some(cells.runs(m.origin, m.dir, m.t0, m.t1)),
            None => None,
        };
        let runs = runs.as_deref();
        let mut acc = Accumulator::default();
        if self.overlays.has_surfaces() || !self.splits.is_empty() {
            let hits = self.surface_hits(ray, m, to_eye);
            march_around_surfaces(&settings, m.t0, m.t1, runs, &hits, &mut acc, &source);
        } else {
            march_source(&settings, m.t0, m.t1, runs, &mut acc, &source);
        }
        if self.integrator.estimates_error() {
            *error = acc.error_estimate(self.background);
        }
        acc.finish(self.background)
    }

    /// Radiance scattered toward the eye at a sample of base colour `color`, and the bound
    /// of its error from the light transmittance (0 where it is not estimated): each light's
    /// transmittance error times the radiance it scatters unshadowed.
    fn in_scattered(
        &self,
        color: Vec3,
        params: &Scattering,
        shadows: &Shadows<F>,
        p: Vec3,
        x: DVec3,
        to_eye: Vec3,
    ) -> (Vec3, f32) {
        let mut sum = Vec3::ZERO;
        let mut error = 0.0f32;
        for (i, light) in self.lights.iter().enumerate() {
            let (l, radiance) = light.toward(x.as_vec3(), true);
            let phase = params.phase.eval((-l).dot(to_eye));
            let unshadowed =
                || params.albedo * color.max_element() * radiance.max_element() * phase;
            let (transmittance, e) = match shadows {
                Shadows::Unshadowed => (1.0, 0.0),
                Shadows::Lit(rays, lights) => match (&lights[i], rays.quadrature) {
                    (LightShadow::Grid(grid, e), _) => (grid.at(p), *e),
                    (LightShadow::Rays, ShadowQuadrature::Fixed) => {
                        (rays.transmittance(x, light), 0.0)
                    }
                    (LightShadow::Rays, ShadowQuadrature::Converged) => {
                        (rays.transmittance_converged(x, light), 0.0)
                    }
                    (LightShadow::Rays, ShadowQuadrature::Adaptive { budget }) => {
                        // The light's share of the budget, in transmittance.
                        let scale = unshadowed() as f64 * self.lights.len() as f64;
                        if scale > 0.0 {
                            rays.transmittance_within(x, light, (budget / scale).min(1.0))
                        } else {
                            (1.0, 0.0)
                        }
                    }
                },
            };
            sum += radiance * (transmittance * phase);
            if e > 0.0 {
                error += e * unshadowed();
            }
        }
        (color * params.albedo * sum, error)
    }

    /// Maximum, minimum or average value on the ray, classified as one sample; also the
    /// value (NaN if the ray saw none).
    fn projection(&self, m: &March) -> ([f32; 4], f32, f32) {
        let field = self.classifier.field;
        let mut best = match self.blend {
            Blend::Maximum => f32::NEG_INFINITY,
            _ => f32::INFINITY,
        };
        let mut best_t = f64::INFINITY;
        let (mut sum, mut length) = (0.0f64, 0.0f64);
        let n = segment_count(m.t0, m.t1, self.step);
        // A part's brick owns a run of the ray's segments.
        let run = match &self.brick {
            Some(b) => b.owned_run(n, |k| {
                m.at(segment_or_empty(m.t0, m.t1, self.step, k as f64).0)
            }),
            None => 0..n,
        };
        for (tm, dt) in run.filter_map(|k| segment(m.t0, m.t1, self.step, k)) {
            let v = field.sample(m.at(tm));
            if !v.is_finite() {
                continue;
            }
            match self.blend {
                Blend::Maximum if v > best => (best, best_t) = (v, tm),
                Blend::Minimum if v < best => (best, best_t) = (v, tm),
                _ => {}
            }
            sum += v as f64 * dt;
            length += dt;
        }
        if self.blend == Blend::Average && length > 0.0 {
            best = (sum / length) as f32;
            best_t = m.t0;
        }
        if !best.is_finite() {
            return (
                [self.background.x, self.background.y, self.background.z, 0.0],
                f32::INFINITY,
                f32::NAN,
            );
        }
        let (c, a) = self.classifier.transfer.classify_projection(best);
        let out = c + self.background * (1.0 - a);
        (
            [out.x, out.y, out.z, a],
            if a > 0.0 {
                best_t as f32
            } else {
                f32::INFINITY
            },
            best,
        )
    }
}

/// A ray's interval `[t0, t1]` inside the volume, in index space.
pub(super) struct March {
    pub(super) origin: DVec3,
    pub(super) dir: DVec3,
    pub(super) t0: f64,
    pub(super) t1: f64,
}

impl March {
    /// The index-space point at ray distance `t`.
    #[inline]
    pub(super) fn at(&self, t: f64) -> Vec3 {
        (self.origin + self.dir * t).as_vec3()
    }
}

/// One primary ray's integrand: the frame's classified (shaded, scattered) samples.
struct RaySource<'a, F> {
    setup: &'a FrameSetup<'a, F>,
    ray: &'a Ray,
    m: &'a March,
    to_eye: Vec3,
    shading: Option<RayShading<'a>>,
}

impl<F: Field> Source for RaySource<'_, F> {
    #[inline(always)]
    fn at(&self, t: f64) -> Sample {
        let setup = self.setup;
        let p = self.m.at(t);
        if setup.table.is_some() {
            // Pre-integration classifies whole segments from the values at their ends.
            return Sample {
                color: Vec3::ZERO,
                sigma_t: 0.0,
                value: setup.classifier.field.sample(p),
                step_opacity: f32::NAN,
                source_error: 0.0,
            };
        }
        let Classified {
            mut color,
            sigma_t,
            gradient,
            step_opacity,
            value,
        } = setup.classifier.classify(p);
        let mut source_error = 0.0;
        if sigma_t > 0.0 && (setup.shading.is_some() || setup.scattering.is_some()) {
            let x = self.ray.origin + self.ray.direction * t;
            if let Some(s) = &self.shading {
                color = s.shade(color, gradient, x.as_vec3());
            }
            if let Some((params, shadows)) = &setup.scattering {
                (color, source_error) =
                    setup.in_scattered(color, params, shadows, p, x, self.to_eye);
            }
        }
        Sample {
            color,
            sigma_t,
            value,
            step_opacity,
            source_error,
        }
    }

    fn batched(&self) -> bool {
        self.setup.lanes.is_some()
    }

    #[inline(always)]
    fn owned_run(&self, n: u64, at: &dyn Fn(u64) -> f64) -> Option<std::ops::Range<u64>> {
        let b = self.setup.brick.as_ref()?;
        Some(b.owned_run(n, |k| self.m.at(at(k))))
    }

    #[inline(always)]
    fn owns(&self, t: f64) -> bool {
        self.setup
            .brick
            .as_ref()
            .is_none_or(|b| b.owns(self.m.at(t)))
    }

    /// The lanes' segments, and the scalar path's for the lanes they leave.
    #[inline(always)]
    fn segments(
        &self,
        ts: &[f64; LANES],
        dts: &[f64; LANES],
        model: OpticalModel,
        tabulated: Option<f64>,
        out: &mut [Segment; LANES],
    ) {
        // The lanes hold the emission-absorption model at the frame's step (which the
        // fixed-step integrators they are chosen for always ask for).
        let lanes =
            self.setup.lanes.as_ref().filter(|l| {
                model == OpticalModel::EmissionAbsorption && tabulated == Some(l.step())
            });
        // A match, not `map_or`: the library function, left out of line, would be compiled
        // without AVX2 around the kernel's call.
        let done = match lanes {
            Some(l) => {
                let shade =
                    (self.shading.as_ref()).map(|s| (s, self.ray.origin, self.ray.direction));
                l.block(self.m.origin, self.m.dir, ts, dts, shade, out)
            }
            None => 0,
        };
        segments_left(self, done, out, ts, dts, model, tabulated)
    }
}

/// The number of segments (samples) the frame's rays take through the volume box and the
/// clipping at the frame's step, before early termination and empty-space skipping: the
/// work a frame asks for, reported by progress lines and the bench.
pub fn nominal_samples(
    geometry: &crate::volume::Geometry,
    frame: &FrameParams,
    width: u32,
    height: u32,
) -> u64 {
    let ifw = geometry.index_from_world();
    let hi = geometry.index_max();
    let rays = frame.camera.rays(width, height);
    // Row by row in parallel (an exact integer sum): it retraces every ray's interval.
    (0..height)
        .into_par_iter()
        .map(|y| {
            (0..width)
                .filter_map(|x| ray_interval(&ifw, hi, &frame.clipping, &rays.ray(x, y)))
                .map(|(_, _, t0, t1)| segment_count(t0, t1, frame.step))
                .sum::<u64>()
        })
        .sum()
}
