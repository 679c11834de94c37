//! Multiple scattering (Max 1995, section 6): unbiased Monte Carlo volume path tracing of
//! the classified volume as a participating medium, the radiative transfer equation with
//! emission. Per pixel, `spp` paths (fewer where `target_error` is met): free flights by
//! delta tracking against the macrocells' majorants ([`majorant`], [`medium`]), next-event
//! estimation to every light with ratio tracking for the shadow ray, a new direction drawn
//! from the phase function, and Russian roulette on the throughput. A path that leaves the
//! medium sees the [`environment`] (the `[render]` background for a camera ray that never
//! collides).
//!
//! Units are single scattering's: extinction `sigma_t` per world unit from the transfer
//! function, single-scattering albedo `albedo * colour` per channel, a light's radiance
//! times the phase function (1/(4 pi) per steradian for isotropic), 1/r^2 for point lights.
//! So one bounce is single scattering's integral, and the model with `max_bounces = 1`
//! renders the single-scattering model's image up to Monte Carlo noise.
//!
//! Emission: the source term is `emission * colour * sigma_t`, the emission-absorption
//! model's `colour * sigma_t` scaled, so that with albedo 0 the two models agree. The
//! equation along a ray is L = int T(s) [sigma_t k c + sigma_s int p L_in] ds + T L_behind,
//! and delta tracking draws a real collision with density sigma_t(s) T(s); dividing the
//! integrand by it, each real collision adds the throughput (before the albedo) times
//! `k c`, and the scattered part goes on with the throughput times the albedo.
//!
//! The environment, a map: at each scattering event, besides the phase-sampled
//! continuation, a direction drawn from the map
//! ([`environment::EnvironmentMap::sample`]) with a ratio-tracked shadow ray. The two
//! estimate the same integral of L_env p T and are combined by the power heuristic: the
//! light sample adds L_env p T w_l / p_env with w_l = p_env^2 / (p_env^2 + p^2), and a
//! continuation that leaves the medium (its free flight by delta tracking, whose escape
//! probability is T) adds L_env w_p, w_p = p^2 / (p_env^2 + p^2), the phase function p
//! being its own sampling density. The weights sum to
//! 1 for every direction, so the sum is unbiased; after the last scattering event allowed
//! (`max_bounces`) the continuation is still traced to see whether it leaves. A constant
//! environment has no light sample: phase sampling is then the importance sampling of
//! L_env p, and every path that leaves takes it whole (so a white furnace has no variance).
//!
//! Random numbers are keyed by (seed, frame, pixel, sample, dimension) ([`rng`]), so a
//! frame is bit-identical for any thread count, tile order or shard.

pub mod environment;
mod majorant;
mod medium;
mod rng;
mod surfaces;

use crate::render::camera::{Ray, RayGenerator};
use crate::render::classify::Classifier;
use crate::render::clip::{ClipPlane, Clipping};
use crate::render::film::{Film, Pixel};
use crate::render::frame::FrameParams;
use crate::render::overlay::Overlays;
use crate::render::scatter::{Paths, Phase};
use crate::render::settings::Interpolation;
use crate::render::shade::Light;
use crate::render::Renderer;
use crate::volume::grid::Field;
use crate::volume::VolumeSource;
use environment::Environment;
use glam::{DVec3, Vec3};
use majorant::Majorants;
use medium::Medium;
use rayon::prelude::*;
use rng::PathRng;
use surfaces::{cosine_hemisphere, Surfaces};

/// The most scattering events of a path with `max_bounces` unset: a path in a dense,
/// white medium ends only when it leaves, which for optical depths of thousands can take
/// millions of events; this bounds the work of one path.
pub const MAX_BOUNCES: u32 = 1 << 16;

/// The largest extinction, in optical depth per voxel (of the smallest spacing): larger
/// extinction is taken as this. Such matter is opaque within 1/64 voxel (transmittance
/// e^-64 through one voxel), and the bound keeps the tentative collisions of a macrocell
/// that mixes it with thin matter finite.
pub const MAX_DEPTH_PER_VOXEL: f64 = 64.0;

/// Russian roulette starts after this many scattering events.
const ROULETTE_AFTER: u32 = 2;

/// Paths between two checks of `target_error`.
const ERROR_BATCH: u32 = 16;

/// The fewest paths a pixel takes with `target_error`: a few dozen paths that all miss a
/// thin edge would otherwise show no variance at all.
const ERROR_MIN_PATHS: u32 = 64;

/// Which pixels a render traces, and how.
pub(super) enum Job<'a> {
    /// The whole frame.
    Frame,
    /// The listed pixels, as a 1-row film.
    Pixels(&'a [(u32, u32)]),
    /// The whole frame in passes: after pass i every pixel has taken (up to) `counts[i]`
    /// paths, continuing its sums from the pass before, so the last pass, at `spp`, is the
    /// frame [`Job::Frame`] renders bit for bit. `on_pass` gets each pass's film and path
    /// count and returns whether to go on.
    Passes {
        counts: &'a [u32],
        on_pass: &'a mut dyn FnMut(&Film, u32) -> bool,
    },
}

/// The frame's film and its extinction lookups (of the listed pixels for [`Job::Pixels`];
/// of the last pass traced for [`Job::Passes`]), with the frame's `overlays` (its scalar
/// clip is in the classifier).
pub(super) fn render<F: Field>(
    classifier: &Classifier<'_, F>,
    r: &Renderer,
    volume: &VolumeSource,
    frame: &FrameParams,
    overlays: &Overlays,
    job: Job<'_>,
) -> (Film, u64) {
    let scattering = r
        .spec
        .scattering
        .as_ref()
        .expect("the planner sets [scattering] for multiple scattering");
    let paths = scattering
        .paths
        .as_ref()
        .expect("the planner sets the path settings for multiple scattering");
    let geometry = volume.geometry();
    let cap = (MAX_DEPTH_PER_VOXEL / geometry.min_spacing()) as f32;
    let tricubic = r.spec.settings.interpolation == Interpolation::Tricubic;
    let majorants = match volume.macrocells() {
        Some(cells) => Majorants::of_cells(cells, &frame.transfer, tricubic, cap),
        None => Majorants::uniform(&frame.transfer, cap),
    };
    let tracer = Tracer {
        medium: Medium {
            classifier,
            majorants,
            index_from_world: geometry.index_from_world(),
            index_max: geometry.index_max(),
            clipping: medium_clipping(&frame.clipping, frame.camera.position),
            cap,
        },
        surfaces: Surfaces {
            field: classifier.field,
            candidates: volume
                .macrocells()
                .filter(|_| !overlays.isosurfaces.is_empty())
                .map(|cells| surfaces::candidates(cells, &overlays.isosurfaces)),
            grad_world: classifier.grad_world,
            isosurfaces: &overlays.isosurfaces,
            values: overlays
                .isosurfaces
                .iter()
                .map(|i| i.value as f64)
                .collect(),
            slices: &overlays.slices,
            slice_clip: overlays.scalar_clip.as_ref().filter(|c| c.slices),
        },
        lights: &frame.lights,
        phase: scattering.phase,
        albedo: scattering.albedo,
        paths,
        emission: paths.emission as f64,
        background: r.spec.settings.background.as_dvec3(),
        frame: frame.frame,
        width: r.spec.width,
    };
    let rays = frame.camera.rays(r.spec.width, r.spec.height);
    let (w, h) = (r.spec.width, r.spec.height);
    let film = |pixels| Film {
        width: w,
        height: h,
        pixels,
        error_aov: true,
    };
    match job {
        Job::Pixels(list) => {
            let (pixels, lookups): (Vec<Pixel>, Vec<u64>) = list
                .par_iter()
                .map(|&(x, y)| tracer.pixel(x, y, &rays))
                .unzip();
            let film = Film {
                width: list.len() as u32,
                height: 1,
                pixels,
                error_aov: true,
            };
            (film, lookups.iter().sum())
        }
        Job::Frame => {
            // A row per job: paths cost very different amounts from pixel to pixel.
            let rows: Vec<Vec<(Pixel, u64)>> = (0..h)
                .into_par_iter()
                .with_max_len(1)
                .map(|y| (0..w).map(|x| tracer.pixel(x, y, &rays)).collect())
                .collect();
            let (pixels, lookups): (Vec<Pixel>, Vec<u64>) = rows.into_iter().flatten().unzip();
            (film(pixels), lookups.iter().sum())
        }
        Job::Passes { counts, on_pass } => {
            let mut sums = vec![PixelPaths::default(); (w * h) as usize];
            let mut last = film(Vec::new());
            for &count in counts {
                tracer.advance_rows(&mut sums, &rays, count.min(tracer.paths.spp));
                last = film(tracer.pixels(&sums));
                if !on_pass(&last, count) {
                    break;
                }
            }
            (last, sums.iter().map(|s| s.lookups).sum())
        }
    }
}

/// The frame's clipping as a medium's bounds for rays from anywhere: the camera's clipping
/// range (distances along the view axis from the eye) becomes the two planes of its slab.
fn medium_clipping(clipping: &Clipping, eye: DVec3) -> Clipping {
    let mut planes = clipping.planes.clone();
    if let Some((near, far, forward)) = clipping.range {
        planes.push(ClipPlane {
            origin: eye + forward * near,
            normal: forward,
        });
        planes.push(ClipPlane {
            origin: eye + forward * far,
            normal: -forward,
        });
    }
    Clipping {
        planes,
        crop: clipping.crop,
        range: None,
    }
}

/// One frame's path tracer.
struct Tracer<'a, F> {
    medium: Medium<'a, F>,
    surfaces: Surfaces<'a, F>,
    lights: &'a [Light],
    phase: Phase,
    albedo: f32,
    paths: &'a Paths,
    /// Emission per unit of extinction, times the colour.
    emission: f64,
    background: DVec3,
    frame: i64,
    width: u32,
}

/// Sums of one pixel's path values (R, G, B, and A: the camera ray's coverage, 1 once it
/// collided or reflected).
#[derive(Clone, Default)]
struct Moments {
    n: u32,
    sum: [f64; 4],
    squares: [f64; 4],
}

impl Moments {
    fn add(&mut self, v: [f64; 4]) {
        self.n += 1;
        for ((sum, squares), v) in self.sum.iter_mut().zip(&mut self.squares).zip(v) {
            *sum += v;
            *squares += v * v;
        }
    }

    fn mean(&self, k: usize) -> f64 {
        self.sum[k] / self.n as f64
    }

    /// The standard error of channel k's mean (0 from one path).
    fn standard_error(&self, k: usize) -> f64 {
        if self.n < 2 {
            return 0.0;
        }
        let n = self.n as f64;
        let variance = (self.squares[k] - self.sum[k] * self.mean(k)) / (n - 1.0);
        (variance.max(0.0) / n).sqrt()
    }

    /// Whether the mean is known to `target`: the largest standard error over R, G, B at
    /// most `target` times the largest mean of them, and the standard error of the
    /// collision fraction A at most `target`, estimated with two collisions and two misses
    /// more than seen (Agresti-Coull), so that paths that all missed (or all hit) do not
    /// pass for certainty.
    fn converged(&self, target: f64) -> bool {
        let mean = (0..3).map(|k| self.mean(k)).fold(0.0, f64::max);
        let error = (0..3).map(|k| self.standard_error(k)).fold(0.0, f64::max);
        let n = self.n as f64;
        let hits = (self.sum[3] + 2.0) / (n + 4.0);
        let alpha_error = (hits * (1.0 - hits) / n).sqrt();
        error <= target * mean && alpha_error <= target
    }
}

/// One pixel's paths so far: what the next pass of a progressive render continues.
#[derive(Clone, Default)]
struct PixelPaths {
    moments: Moments,
    /// The nearest real collision, reflection or slice of its camera rays.
    depth: Option<f64>,
    lookups: u64,
    /// No more paths: `target_error` is met, or the camera ray misses the medium.
    done: bool,
}

impl<F: Field> Tracer<'_, F> {
    /// Pixel `(x, y)` with all its paths and its extinction lookups.
    fn pixel(&self, x: u32, y: u32, rays: &RayGenerator) -> (Pixel, u64) {
        let mut sums = PixelPaths::default();
        self.advance(&mut sums, x, y, rays, self.paths.spp);
        (self.finish(&sums), sums.lookups)
    }

    /// Advances every pixel of the frame (`sums` in scanline order) to `count` paths, a row
    /// per job as [`Job::Frame`] traces them.
    fn advance_rows(&self, sums: &mut [PixelPaths], rays: &RayGenerator, count: u32) {
        sums.par_chunks_mut(self.width as usize)
            .with_max_len(1)
            .enumerate()
            .for_each(|(y, row)| {
                for (x, s) in row.iter_mut().enumerate() {
                    let (x, y) = (x as u32, y as u32);
                    self.advance(s, x, y, rays, count);
                }
            });
    }

    /// The pixels of `sums` as they stand.
    fn pixels(&self, sums: &[PixelPaths]) -> Vec<Pixel> {
        sums.par_iter().map(|s| self.finish(s)).collect()
    }

    /// Takes pixel `(x, y)`'s paths on from those in `sums` to `count` (fewer where
    /// `target_error` is met), in the order one pass of all of them would take them. Each
    /// path starts on the ray through the pixel's centre, or (`jitter`) through a point
    /// drawn uniformly in the pixel by its first two numbers.
    fn advance(&self, sums: &mut PixelPaths, x: u32, y: u32, rays: &RayGenerator, count: u32) {
        if sums.done {
            return;
        }
        let centre = rays.ray(x, y);
        if !self.paths.jitter && !self.medium.crosses(&centre) {
            sums.done = true;
            return;
        }
        let key = y as u64 * self.width as u64 + x as u64;
        let moments = &mut sums.moments;
        for sample in moments.n..count {
            let mut rng = PathRng::new(self.paths.seed, self.frame, key, sample as u64);
            let ray = if self.paths.jitter {
                let (u, v) = (rng.uniform(), rng.uniform());
                rays.ray_at(x as f64 + u, y as f64 + v)
            } else {
                centre
            };
            let (radiance, met, alpha) = self.path(ray, &mut rng, &mut sums.lookups);
            if let Some(t) = met {
                sums.depth = Some(sums.depth.map_or(t, |d| d.min(t)));
            }
            moments.add([radiance.x, radiance.y, radiance.z, alpha]);
            if let Some(target) = self.paths.target_error {
                let due = moments.n >= ERROR_MIN_PATHS && moments.n.is_multiple_of(ERROR_BATCH);
                if due && moments.converged(target) {
                    sums.done = true;
                    break;
                }
            }
        }
    }

    /// The pixel of `sums`: the mean of its paths, the largest standard error of that mean
    /// over R, G, B and A, and the nearest real collision, reflection or slice of its camera
    /// rays as the depth (the background for a pixel without paths: its camera ray misses
    /// the medium).
    fn finish(&self, sums: &PixelPaths) -> Pixel {
        let moments = &sums.moments;
        if moments.n == 0 {
            let b = self.background.as_vec3();
            return Pixel {
                rgba: [b.x, b.y, b.z, 0.0],
                depth: f32::INFINITY,
                error: 0.0,
            };
        }
        let channel = |k: usize| (moments.mean(k).min(f32::MAX as f64)) as f32;
        let error = (0..4)
            .map(|k| moments.standard_error(k))
            .fold(0.0, f64::max);
        Pixel {
            rgba: [channel(0), channel(1), channel(2), channel(3)],
            depth: sums.depth.unwrap_or(f64::INFINITY) as f32,
            error: error.min(f32::MAX as f64) as f32,
        }
    }

    /// One path from the camera ray: its radiance, the distance of the first real
    /// collision, reflection or slice of the camera ray (None: it met none), and its
    /// coverage (1 after a collision or reflection, else the opacity of the slices passed).
    fn path(&self, camera: Ray, rng: &mut PathRng, lookups: &mut u64) -> (DVec3, Option<f64>, f64) {
        let max_bounces = self.paths.max_bounces.unwrap_or(MAX_BOUNCES);
        let map = match &self.paths.environment {
            Environment::Map(map) => Some(&**map),
            Environment::Constant(_) => None,
        };
        // Whether a flight after the last scattering event allowed can add light.
        let lit_beyond = self.emission > 0.0
            || match &self.paths.environment {
                Environment::Map(_) => true,
                Environment::Constant(c) => c.max_element() > 0.0,
            };
        let (mut ray, mut throughput, mut radiance) = (camera, DVec3::ONE, DVec3::ZERO);
        let mut first = None;
        let mut bounces = 0;
        // The MIS weight of the environment seen when the current flight leaves.
        let mut escape_weight = 1.0;
        // The light the slices the camera ray passed let through, and whether the camera
        // ray collided or reflected.
        let (mut cards, mut met) = (1.0, false);
        loop {
            let end = self.flight(&ray, bounces == 0, rng, lookups, |card| {
                radiance += throughput * card.color * card.alpha;
                throughput *= 1.0 - card.alpha;
                cards *= 1.0 - card.alpha;
                first = first.or(Some(card.t));
                throughput.max_element() > 0.0
            });
            let (x, scatterer) = match end {
                End::Absorbed => break,
                End::Leaves => {
                    let seen = match (&self.paths.environment, bounces) {
                        (_, 0) => self.background,
                        (Environment::Constant(c), _) => c.as_dvec3(),
                        (Environment::Map(map), _) => map.radiance(ray.direction) * escape_weight,
                    };
                    radiance += throughput * seen;
                    break;
                }
                End::Collides(hit) => {
                    first = first.or(Some(hit.t));
                    met = true;
                    if self.emission > 0.0 {
                        radiance +=
                            throughput * hit.color.max(Vec3::ZERO).as_dvec3() * self.emission;
                    }
                    if bounces >= max_bounces {
                        break;
                    }
                    // Absorption weighs the path (extinction is grey, the albedo per channel).
                    throughput *= (hit.color * self.albedo)
                        .clamp(Vec3::ZERO, Vec3::ONE)
                        .as_dvec3();
                    (ray.origin + ray.direction * hit.t, Scatterer::Medium)
                }
                End::Reflects(surface) => {
                    first = first.or(Some(surface.t));
                    met = true;
                    if bounces >= max_bounces {
                        break;
                    }
                    throughput *= surface.albedo;
                    let x = ray.origin + ray.direction * surface.t;
                    (x, Scatterer::Surface(surface.normal))
                }
            };
            bounces += 1;
            if !(throughput.max_element() > 0.0) {
                break;
            }
            for light in self.lights {
                radiance +=
                    throughput * self.direct(light, x, scatterer, ray.direction, rng, lookups);
            }
            if let Some(map) = map {
                radiance += throughput
                    * self.environment_sample(map, x, scatterer, ray.direction, rng, lookups);
            }
            if bounces >= max_bounces && !lit_beyond {
                break;
            }
            if bounces >= ROULETTE_AFTER {
                let survive = throughput.max_element();
                if survive < 1.0 {
                    if !(rng.uniform() < survive) {
                        break;
                    }
                    throughput /= survive;
                }
            }
            let direction =
                scatterer.sample(&self.phase, ray.direction, [rng.uniform(), rng.uniform()]);
            if let Some(map) = map {
                let p = scatterer.eval(&self.phase, direction, ray.direction);
                escape_weight = power_heuristic(p, map.pdf(direction));
            }
            ray = Ray {
                origin: x,
                direction,
            };
        }
        (radiance, first, if met { 1.0 } else { 1.0 - cards })
    }

    /// Where one flight along `ray` ends: the first real collision in the medium or
    /// reflection from an isosurface, or leaving. A camera ray (`camera`) passes the
    /// slices in front of that end on the way, each handed to `pass` in order, which says
    /// whether light still gets through ([`End::Absorbed`] if not).
    #[inline]
    fn flight(
        &self,
        ray: &Ray,
        camera: bool,
        rng: &mut PathRng,
        lookups: &mut u64,
        mut pass: impl FnMut(surfaces::Card) -> bool,
    ) -> End {
        let Some(interval) = self.medium.interval(ray, f64::INFINITY) else {
            return End::Leaves;
        };
        let reflector = if self.surfaces.reflect() {
            self.surfaces.reflector(interval, ray.direction, 0.0, rng)
        } else {
            None
        };
        let reach = reflector.map_or(f64::INFINITY, |r| r.t);
        let (o, d, t0, t1) = interval;
        // The last slice passed.
        let mut after = f64::NEG_INFINITY;
        loop {
            let card = if camera {
                self.surfaces.card(ray, interval, after, reach)
            } else {
                None
            };
            let (from, stop) = (t0.max(after), t1.min(card.map_or(reach, |c| c.t)));
            if from < stop {
                if let Some(hit) = self.medium.collide((o, d, from, stop), rng, lookups) {
                    return End::Collides(hit);
                }
            }
            let Some(card) = card else {
                return reflector.map_or(End::Leaves, End::Reflects);
            };
            if !pass(card) {
                return End::Absorbed;
            }
            after = card.t;
        }
    }

    /// The environment map's light sample at `x` for light leaving along the unit vector
    /// `incoming` reversed: a direction drawn from the map, its radiance times the
    /// scatterer's density and the transmittance over its density, weighted by the power
    /// heuristic against sampling the scatterer.
    fn environment_sample(
        &self,
        map: &environment::EnvironmentMap,
        x: DVec3,
        scatterer: Scatterer,
        incoming: DVec3,
        rng: &mut PathRng,
        lookups: &mut u64,
    ) -> DVec3 {
        let Some((direction, arriving, pdf)) = map.sample([rng.uniform(), rng.uniform()]) else {
            return DVec3::ZERO;
        };
        let phase = scatterer.eval(&self.phase, direction, incoming);
        if !(phase > 0.0 && arriving.max_element() > 0.0) {
            return DVec3::ZERO;
        }
        let shadow = Ray {
            origin: x,
            direction,
        };
        let tr = self.shadow(&shadow, f64::INFINITY, rng, lookups);
        if tr > 0.0 {
            arriving * (tr * phase * power_heuristic(pdf, phase) / pdf)
        } else {
            DVec3::ZERO
        }
    }

    /// Light from `light` scattered at `x` back along the unit vector `incoming` reversed:
    /// its radiance (1/r^2 for a point light) times the transmittance to it and the
    /// scatterer's density (the phase function, or cos / pi for a reflector).
    fn direct(
        &self,
        light: &Light,
        x: DVec3,
        scatterer: Scatterer,
        incoming: DVec3,
        rng: &mut PathRng,
        lookups: &mut u64,
    ) -> DVec3 {
        let (to_light, reach, arriving) = match *light {
            Light::Directional {
                direction,
                radiance,
            } => (
                -direction.as_dvec3().normalize(),
                f64::INFINITY,
                radiance.as_dvec3(),
            ),
            Light::Point { position, radiance } => {
                let d = position.as_dvec3() - x;
                let r2 = d.length_squared();
                if !(r2 > 0.0) {
                    return DVec3::ZERO;
                }
                (d / r2.sqrt(), r2.sqrt(), radiance.as_dvec3() / r2)
            }
        };
        // The light travels along -to_light and leaves along -incoming.
        let phase = scatterer.eval(&self.phase, to_light, incoming);
        if !(phase > 0.0 && arriving.max_element() > 0.0) {
            return DVec3::ZERO;
        }
        let shadow = Ray {
            origin: x,
            direction: to_light,
        };
        let tr = self.shadow(&shadow, reach, rng, lookups);
        if tr > 0.0 {
            arriving * (tr * phase)
        } else {
            DVec3::ZERO
        }
    }

    /// The transmittance along the shadow ray `ray` up to `reach`: the isosurfaces'
    /// (exact), then the medium's by ratio tracking.
    fn shadow(&self, ray: &Ray, reach: f64, rng: &mut PathRng, lookups: &mut u64) -> f64 {
        let Some(interval) = self.medium.interval(ray, reach) else {
            return 1.0;
        };
        let passed = if self.surfaces.reflect() {
            self.surfaces.transmittance(interval, 0.0, reach)
        } else {
            1.0
        };
        if !(passed > 0.0) {
            return 0.0;
        }
        passed * self.medium.transmittance(interval, rng, lookups)
    }
}

/// Where a flight ends.
enum End {
    /// It leaves the medium.
    Leaves,
    /// At a real collision in the medium.
    Collides(medium::Collision),
    /// At an isosurface that reflects it.
    Reflects(surfaces::Reflector),
    /// At an opaque slice (camera rays only).
    Absorbed,
}

/// What scatters a path: the medium (by the phase function) or an isosurface (Lambertian,
/// about its normal facing the path).
#[derive(Clone, Copy)]
enum Scatterer {
    Medium,
    Surface(DVec3),
}

impl Scatterer {
    /// The density per steradian of scattering light travelling along `incoming` into the
    /// unit direction `out`; it is also [`Self::sample`]'s density.
    #[inline]
    fn eval(self, phase: &Phase, out: DVec3, incoming: DVec3) -> f64 {
        match self {
            Scatterer::Medium => phase.eval(out.dot(incoming) as f32) as f64,
            Scatterer::Surface(n) => n.dot(out).max(0.0) * std::f64::consts::FRAC_1_PI,
        }
    }

    /// A direction drawn with density [`Self::eval`] from two uniform numbers in [0, 1).
    #[inline]
    fn sample(self, phase: &Phase, incoming: DVec3, u: [f64; 2]) -> DVec3 {
        match self {
            Scatterer::Medium => phase.sample(incoming, u),
            Scatterer::Surface(n) => cosine_hemisphere(n, u),
        }
    }
}

/// The power heuristic's weight (exponent 2) of a sample drawn with density `a` against
/// another technique of density `b` at the same direction (as `1 / (1 + (b / a)^2)`, which
/// neither overflows nor divides 0 by 0).
fn power_heuristic(a: f64, b: f64) -> f64 {
    if !(a > 0.0) {
        return 0.0;
    }
    let r = b / a;
    1.0 / (1.0 + r * r)
}
