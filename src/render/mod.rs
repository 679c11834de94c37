//! The renderer: a frame's rays through a volume into a [`film::Film`].
//!
//! In: a [`RenderSpec`] (what stays the same for every frame of a job: image size, the
//! `[render]` settings, shading and scattering), a [`VolumeSource`] and a frame's
//! [`FrameParams`]. Never the scene file or the plan. A [`Renderer`] is made once per job:
//! it picks the engine (volbatch's own ray caster, or the one that mimics VTK's mapper for
//! `compat = "vtk"`) and owns the caches that consecutive frames share (classification
//! tables, distances to visible macrocells). Each pixel depends only on its own ray, so a
//! frame is bit-identical for any thread count.

pub mod brick;
pub mod camera;
mod classify;
pub mod clip;
pub mod film;
pub mod frame;
pub mod integrate;
pub mod kernel;
pub mod overlay;
pub mod pathtrace;
pub mod preview;
pub mod scatter;
pub mod settings;
pub mod shade;
pub mod skip;
mod surfaces;
mod trace;
pub mod vtk;

pub use clip::{clip_to_box, ray_interval};
pub use trace::{nominal_samples, tiles_per_frame};

use crate::transfer::ClassTableCache;
use crate::volume::VolumeSource;
use film::{Film, Pixel};
use frame::FrameParams;
use kernel::ScalarReason;
use pathtrace::Job;
use scatter::Scattering;
use settings::{Compat, RenderSettings};
use shade::Shading;
use skip::VisibleCellsCache;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// What a job renders every frame with.
#[derive(Clone, Debug)]
pub struct RenderSpec {
    pub width: u32,
    pub height: u32,
    pub settings: RenderSettings,
    /// Phong shading, when the scene has `[shading]`.
    pub shading: Option<Shading>,
    /// Single scattering, when the model uses it.
    pub scattering: Option<Scattering>,
    /// `render --bricks N --brick I`: render only brick I's part of every ray
    /// ([`brick`]).
    pub brick: Option<brick::Brick>,
}

/// Which ray caster renders the frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Engine {
    /// volbatch's own: exact segments, f64 compositing, every interpolation and model.
    Native,
    /// `compat = "vtk"`: `vtkFixedPointVolumeRayCastMapper`'s conventions ([`vtk`]); the
    /// planner has refused what it cannot mimic, and loads grids for it.
    Vtk,
}

/// A job's renderer: the spec, the engine chosen for it, and the caches frames share.
#[derive(Debug)]
pub struct Renderer {
    pub spec: RenderSpec,
    pub engine: Engine,
    class_tables: ClassTableCache,
    visible_cells: VisibleCellsCache,
    /// Tiles of whole frames traced so far, over all frames ([`tiles_per_frame`] a frame).
    tiles_done: Arc<AtomicU64>,
}

impl Renderer {
    pub fn new(spec: RenderSpec) -> Renderer {
        let engine = match spec.settings.compat {
            Compat::None => Engine::Native,
            Compat::Vtk => Engine::Vtk,
        };
        Renderer {
            spec,
            engine,
            class_tables: ClassTableCache::default(),
            visible_cells: VisibleCellsCache::default(),
            tiles_done: Arc::default(),
        }
    }

    /// The count of tiles traced by this renderer's whole-frame renders, advanced as each
    /// tile is done (a progress bar reads it while frames render); a preview counts its
    /// frame's tiles when the frame is complete.
    pub fn tiles_done(&self) -> Arc<AtomicU64> {
        self.tiles_done.clone()
    }

    /// Renders one frame of `volume`.
    pub fn render(&self, volume: &VolumeSource, frame: &FrameParams) -> Film {
        self.render_counted(volume, frame).0
    }

    /// [`Renderer::render`]'s film and the frame's [`nominal_samples`], counted from the
    /// rays as they are traced (no second pass over them).
    pub fn render_counted(&self, volume: &VolumeSource, frame: &FrameParams) -> (Film, u64) {
        match self.engine {
            Engine::Native => trace::render(self, volume, frame, Job::Frame),
            Engine::Vtk => {
                let film = vtk::render(&self.spec, vtk_grid(volume), frame);
                let (w, h) = (film.width, film.height);
                // The VTK caster has no tiles: its frame counts as done at once.
                self.tiles_done
                    .fetch_add(tiles_per_frame(w, h), Ordering::Relaxed);
                (film, nominal_samples(volume.geometry(), frame, w, h))
            }
        }
    }

    /// The pixels `(x, y)` of the frame, in the given order, traced exactly as
    /// [`Renderer::render`] traces them (bit-identical: each pixel depends only on its
    /// ray), for progressive previews ([`preview`]).
    pub fn render_pixels(
        &self,
        volume: &VolumeSource,
        frame: &FrameParams,
        pixels: &[(u32, u32)],
    ) -> Vec<Pixel> {
        match self.engine {
            Engine::Native => {
                trace::render(self, volume, frame, Job::Pixels(pixels))
                    .0
                    .pixels
            }
            Engine::Vtk => {
                // VTK's caster traces every ray of the frame.
                let film = vtk::render(&self.spec, vtk_grid(volume), frame);
                pixels.iter().map(|&(x, y)| *film.pixel(x, y)).collect()
            }
        }
    }

    /// Multiple scattering's frame in passes of `counts` paths per pixel (ascending, the
    /// last at most `spp`): each pass continues every pixel's paths from the one before, so
    /// a last pass at `spp` is [`Renderer::render`]'s film bit for bit. `on_pass` gets each
    /// pass's film and count and returns whether to go on; the film of the last pass traced
    /// is returned. The other models and the VTK engine render the frame once, a pass that
    /// `on_pass` does not see.
    pub fn render_passes(
        &self,
        volume: &VolumeSource,
        frame: &FrameParams,
        counts: &[u32],
        on_pass: &mut dyn FnMut(&Film, u32) -> bool,
    ) -> Film {
        match self.engine {
            Engine::Native => trace::render(self, volume, frame, Job::Passes { counts, on_pass }).0,
            Engine::Vtk => self.render(volume, frame),
        }
    }

    /// A split frame's brick in `volume` (None for a whole frame), or why `volume` cannot
    /// be cut into that many bricks or the frame cannot be split.
    pub fn part_bounds(&self, volume: &VolumeSource) -> Result<Option<brick::BrickBounds>, String> {
        let Some(b) = self.spec.brick else {
            return Ok(None);
        };
        if let Some(why) = brick::refusal(&self.spec) {
            return Err(format!("--bricks: {why}"));
        }
        b.bounds(volume.geometry().index_max())
            .map(Some)
            .map_err(|m| format!("--bricks: {m}"))
    }

    /// Where each pixel's ray enters a split frame's brick (empty for a whole frame).
    pub fn entry_depths(&self, volume: &VolumeSource, frame: &FrameParams) -> Vec<f32> {
        trace::entry_depths(self, volume, frame)
    }

    /// How single scattering lights the frame: per light, shadow rays or a transmittance
    /// grid and why ([`scatter::choose_shadows`]); empty for the other models, without
    /// shadows and for the VTK engine. `volbatch render --dry-run` prints it per frame.
    pub fn shadow_choices(
        &self,
        volume: &VolumeSource,
        frame: &FrameParams,
    ) -> Vec<scatter::ShadowChoice> {
        match self.engine {
            Engine::Native => trace::shadow_choices(self, volume, frame),
            Engine::Vtk => Vec::new(),
        }
    }

    /// Whether the frame's samples take the AVX2 kernel ([`kernel`]), or why not: the one
    /// rule the ray caster follows (`volbatch render --dry-run` prints it per frame).
    pub fn vector_path(
        &self,
        volume: &VolumeSource,
        frame: &FrameParams,
    ) -> Result<(), ScalarReason> {
        match self.engine {
            Engine::Native => trace::vector_path(self, volume, frame),
            Engine::Vtk => Err(ScalarReason::VtkEngine),
        }
    }
}

/// The grid the VTK engine casts through: the planner loads grids for `compat = "vtk"` and
/// refuses analytic fields, so nothing else reaches it.
fn vtk_grid(volume: &VolumeSource) -> &crate::volume::Volume {
    match volume {
        VolumeSource::Grid(v) => v,
        _ => unreachable!("compat = \"vtk\" renders grids (the planner loads them)"),
    }
}
