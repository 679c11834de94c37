//! Single scattering (Max 1995, section 5): light from each source, attenuated by the
//! volume between it and the sample (shadows), scattered once toward the eye by a phase
//! function. Light transmittance comes from shadow rays or from a per-frame transmittance
//! grid ([`ShadowMethod`]); shadow rays take the frame's step (`exact`, `riemann`), are
//! step-controlled to the frame's error budget (`adaptive`) or converged (`reference`)
//! ([`ShadowQuadrature`]). `auto` takes the grid only where probes estimate it as accurate
//! as what it replaces ([`choose_shadows`]).

use crate::render::integrate::shadow::transmittance_adaptive;
use crate::render::overlay::{cell_cubic, cubic_roots, walk_cells};
use crate::render::shade::Light;
use crate::volume::grid::{Field, GridView, Trilinear};
use glam::{DAffine3, DVec3, Vec3};
use rayon::prelude::*;
use serde::Deserialize;
use std::f32::consts::PI;

/// The angular distribution of scattered light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Phase {
    Isotropic,
    /// Henyey-Greenstein with asymmetry `g` in (-1, 1) (> 0 scatters forward).
    HenyeyGreenstein {
        g: f32,
    },
}

impl Phase {
    /// Density per steradian for the cosine between the light's travel direction and
    /// the scattered direction.
    #[inline]
    pub fn eval(&self, cos_theta: f32) -> f32 {
        match *self {
            Phase::Isotropic => 1.0 / (4.0 * PI),
            Phase::HenyeyGreenstein { g } => {
                let denom = 1.0 + g * g - 2.0 * g * cos_theta;
                (1.0 - g * g) / (4.0 * PI * denom * denom.sqrt())
            }
        }
    }

    /// The largest density over all angles (forward for g > 0, backward for g < 0).
    pub fn max(&self) -> f32 {
        match *self {
            Phase::Isotropic => self.eval(0.0),
            Phase::HenyeyGreenstein { g } => self.eval(g.signum()),
        }
    }

    /// A direction scattered from light travelling along the unit vector `incoming`, drawn
    /// with density [`Self::eval`] of its cosine to `incoming` from two uniform numbers in
    /// [0, 1) (the inverse of the cosine's distribution, then a uniform azimuth).
    pub fn sample(&self, incoming: DVec3, u: [f64; 2]) -> DVec3 {
        let cos = match *self {
            Phase::HenyeyGreenstein { g } if g.abs() >= 1e-3 => {
                let g = g as f64;
                let s = (1.0 - g * g) / (1.0 + g - 2.0 * g * u[0]);
                (1.0 + g * g - s * s) / (2.0 * g)
            }
            _ => 1.0 - 2.0 * u[0],
        }
        .clamp(-1.0, 1.0);
        let sin = (1.0 - cos * cos).max(0.0).sqrt();
        let (sp, cp) = (2.0 * std::f64::consts::PI * u[1]).sin_cos();
        let (t, b) = orthonormal_basis(incoming);
        (t * (sin * cp) + b * (sin * sp) + incoming * cos).normalize()
    }
}

/// Two unit vectors completing the unit vector `n` to an orthonormal basis (Duff et al.
/// 2017, without a branch on the sign but `copysign`).
pub(crate) fn orthonormal_basis(n: DVec3) -> (DVec3, DVec3) {
    let sign = 1.0f64.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        DVec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        DVec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

/// How extinction is looked up along shadow rays: the caller's classification.
pub trait Extinction: Sync {
    /// Extinction at index-space position `p`.
    fn sigma_t(&self, p: Vec3) -> f32;
    fn index_max(&self) -> Vec3;
    /// Extinction and value at `p` (the value for the kink watch; NaN when unknown).
    fn sigma_and_value(&self, p: Vec3) -> (f32, f32) {
        (self.sigma_t(p), f32::NAN)
    }
    /// The cells on which the extinction along a ray has a closed form, when it has them:
    /// a dense grid sampled trilinearly or by nearest neighbour, classified by the value
    /// alone ([`ShadowRays::transmittance_converged`]).
    fn cells(&self) -> Option<Cells> {
        None
    }
    /// The 8 corner values of cell `c` (`v[i + 2j + 4k]`), when [`Extinction::cells`] is
    /// Some.
    fn cell_values(&self, _c: [usize; 3]) -> [f64; 8] {
        [0.0; 8]
    }
    /// The extinction of value `v`, when [`Extinction::cells`] is Some.
    fn sigma_of_value(&self, _v: f32) -> f32 {
        0.0
    }
}

/// The cells of [`Extinction::cells`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cells {
    /// Grid points per axis (each >= 2).
    pub dims: [usize; 3],
    /// Nearest-neighbour sampling (the value constant around each point) rather than
    /// trilinear.
    pub nearest: bool,
}

/// How a shadow ray's optical depth is integrated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ShadowQuadrature {
    /// Midpoint segments of [`ShadowRays::step`] (the fixed-step integrators).
    Fixed,
    /// Step tripling of the optical depth ([`transmittance_adaptive`]), each ray to the
    /// share of `budget` (radiance) its light has in the sample's in-scattered radiance
    /// (`integrator = "adaptive"` where the extinction has no [`Extinction::cells`]).
    Adaptive { budget: f64 },
    /// Converged ([`ShadowRays::transmittance_converged`]): `integrator = "reference"`, and
    /// `"adaptive"` on [`Extinction::cells`], where it is exact.
    Converged,
}

/// The share of `tolerance` the shadow rays of `integrator = "adaptive"` get (the primary
/// ray gets the rest): the two errors add up to at most the tolerance.
pub const SHADOW_SHARE: f64 = 0.5;

/// The transmittance error `reference` allows its shadow rays where the extinction has no
/// closed form along them ([`ShadowRays::transmittance_converged`]).
pub const REFERENCE_TRANSMITTANCE_TOLERANCE: f64 = 1e-7;

/// Marches shadow rays from a point toward a light through the volume.
pub struct ShadowRays<'a, E> {
    pub extinction: &'a E,
    pub index_from_world: DAffine3,
    pub clipping: &'a crate::render::clip::Clipping,
    /// Segment length in world units (the largest step, for the step-controlled rays).
    pub step: f64,
    pub quadrature: ShadowQuadrature,
    /// The values at which the classification may not be smooth (sorted): watched for by
    /// the step-controlled rays, split at by the converged ones.
    pub kinks: Vec<f32>,
}

/// A shadow ray in index space: origin, direction per world unit, and the part `[t0, t1]`
/// of it inside the volume and the clipping, toward the light.
type IndexRay = (DVec3, DVec3, f64, f64);

impl<E: Extinction> ShadowRays<'_, E> {
    /// The shadow ray from world point `x` toward `light` (None: it misses the volume).
    fn ray(&self, x: DVec3, light: &Light) -> Option<IndexRay> {
        let (dir, reach) = match *light {
            Light::Directional { direction, .. } => (-direction.as_dvec3(), f64::INFINITY),
            Light::Point { position, .. } => {
                let d = position.as_dvec3() - x;
                (d.normalize_or_zero(), d.length())
            }
        };
        let ray = crate::render::camera::Ray {
            origin: x,
            direction: dir,
        };
        let hi = self.extinction.index_max().as_dvec3();
        let (o, d, t0, t1) =
            crate::render::ray_interval(&self.index_from_world, hi, self.clipping, &ray)?;
        let t1 = t1.min(reach);
        (t1 > t0).then_some((o, d, t0, t1))
    }

    /// Transmittance from world point `x` toward `light` by midpoint segments of
    /// [`Self::step`] ([`ShadowQuadrature::Fixed`]).
    pub fn transmittance(&self, x: DVec3, light: &Light) -> f32 {
        let Some((o, d, t0, t1)) = self.ray(x, light) else {
            return 1.0;
        };
        let mut tau = 0.0f64;
        for (tm, dt) in crate::render::integrate::segments(t0, t1, self.step) {
            tau += self.extinction.sigma_t((o + d * tm).as_vec3()) as f64 * dt;
            if tau > 50.0 {
                return 0.0;
            }
        }
        (-tau).exp() as f32
    }

    /// Transmittance from `x` toward `light` within `tolerance` (absolute) by step tripling
    /// ([`transmittance_adaptive`], largest step [`Self::step`]), and its estimated error.
    pub fn transmittance_within(&self, x: DVec3, light: &Light, tolerance: f64) -> (f32, f32) {
        let Some((o, d, t0, t1)) = self.ray(x, light) else {
            return (1.0, 0.0);
        };
        let (t, e) = transmittance_adaptive(self.step, tolerance, &self.kinks, (t0, t1), |t| {
            self.extinction.sigma_and_value((o + d * t).as_vec3())
        });
        (t as f32, e as f32)
    }

    /// Converged transmittance from `x` toward `light` ([`ShadowQuadrature::Converged`]):
    /// exact on [`Extinction::cells`] ([`optical_depth_in_cells`]), else step tripling to
    /// [`REFERENCE_TRANSMITTANCE_TOLERANCE`].
    pub fn transmittance_converged(&self, x: DVec3, light: &Light) -> f32 {
        let Some((o, d, t0, t1)) = self.ray(x, light) else {
            return 1.0;
        };
        match self.extinction.cells() {
            Some(cells) => {
                let tau = optical_depth_in_cells(self.extinction, cells, &self.kinks, o, d, t0, t1);
                (-tau).exp() as f32
            }
            None => {
                let (t, _) = transmittance_adaptive(
                    self.step,
                    REFERENCE_TRANSMITTANCE_TOLERANCE,
                    &self.kinks,
                    (t0, t1),
                    |t| self.extinction.sigma_and_value((o + d * t).as_vec3()),
                );
                t as f32
            }
        }
    }
}

/// The optical depth of the index-space ray `o + t d` over `[t0, t1]` through `cells`, in
/// closed form but for rounding: cut at every cell face; on a trilinear cell the value along
/// the ray is a cubic in `t` ([`cell_cubic`]), which is cut again where it crosses a `kink`
/// of the classification, and each piece is integrated by three-point Gauss-Legendre, exact
/// for an extinction linear in the value (extinction transfer functions; opacity ones are
/// within the rule's error, far below 1e-9 on pieces of a voxel); on a nearest-neighbour grid
/// the extinction is constant around each point. Stops at an optical depth of 50.
pub fn optical_depth_in_cells<E: Extinction>(
    extinction: &E,
    cells: Cells,
    kinks: &[f32],
    o: DVec3,
    d: DVec3,
    t0: f64,
    t1: f64,
) -> f64 {
    let mut tau = 0.0f64;
    let sigma = |v: f64| {
        let s = extinction.sigma_of_value(v as f32) as f64;
        if s > 0.0 {
            s
        } else {
            0.0
        }
    };
    if cells.nearest {
        // The point i holds [i - 1/2, i + 1/2): the cells of the grid shifted by a half.
        let n = cells.dims;
        let dims = n.map(|k| k + 1);
        walk_cells(dims, o + 0.5, d, t0, t1, |c, ta, tb| {
            let base = [0, 1, 2].map(|a| c[a].min(n[a] - 2));
            let corner = (0..3).fold(0, |k, a| k | (((c[a] > base[a]) as usize) << a));
            tau += sigma(extinction.cell_values(base)[corner]) * (tb - ta);
            tau < 50.0
        });
        return tau;
    }
    // Three-point Gauss-Legendre on [-1, 1].
    const X: f64 = 0.774_596_669_241_483_4;
    const W: [f64; 3] = [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0];
    let tolerance = 1e-12 * (t1 - t0).max(1e-300);
    let mut cuts: smallvec::SmallVec<[f64; 8]> = smallvec::SmallVec::new();
    walk_cells(cells.dims, o, d, t0, t1, |c, ta, tb| {
        let v = extinction.cell_values(c);
        let base = DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64);
        let cubic = cell_cubic(&v, o - base, d);
        let (lo, hi) = v
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        cuts.clear();
        cuts.push(ta);
        for &k in kinks {
            let k = k as f64;
            if k >= lo && k <= hi {
                let mut c = cubic;
                c[0] -= k;
                cuts.extend(cubic_roots(c, ta, tb, tolerance));
            }
        }
        cuts.push(tb);
        cuts.sort_by(f64::total_cmp);
        let value = |t: f64| ((cubic[3] * t + cubic[2]) * t + cubic[1]) * t + cubic[0];
        for w in cuts.windows(2) {
            let (a, b) = (w[0], w[1]);
            if b > a {
                let (mid, half) = (0.5 * (a + b), 0.5 * (b - a));
                tau += half
                    * (W[0] * sigma(value(mid - half * X))
                        + W[1] * sigma(value(mid))
                        + W[2] * sigma(value(mid + half * X)));
            }
        }
        tau < 50.0
    });
    tau
}

/// Light transmittance precomputed on a grid covering the volume's index box.
pub struct TransmittanceGrid {
    values: Vec<f32>,
    dims: [usize; 3],
    /// Grid index per volume index along each axis.
    scale: Vec3,
}

/// Largest transmittance grid edge: beyond it the grid costs more than it saves.
pub const MAX_GRID_EDGE: usize = 128;
/// Smallest grid edge: transmittance falls exponentially, so even a tiny volume needs
/// enough points for linear interpolation of it to be accurate.
pub const MIN_GRID_EDGE: usize = 32;

impl TransmittanceGrid {
    /// The grid shape for a volume of `dims` points.
    pub fn dims_for(volume_dims: [usize; 3]) -> [usize; 3] {
        volume_dims.map(|d| {
            if d == 1 {
                1
            } else {
                d.clamp(MIN_GRID_EDGE, MAX_GRID_EDGE)
            }
        })
    }

    /// Builds the grid by a shadow ray from every grid point (in parallel over slices).
    pub fn build<E: Extinction>(
        rays: &ShadowRays<E>,
        light: &Light,
        world_from_index: DAffine3,
    ) -> Self {
        let hi = rays.extinction.index_max();
        let volume_dims = [hi.x as usize + 1, hi.y as usize + 1, hi.z as usize + 1];
        let dims = Self::dims_for(volume_dims);
        let to_volume = grid_to_volume(hi, dims);
        let values: Vec<f32> = (0..dims[2])
            .into_par_iter()
            .flat_map_iter(|k| {
                let mut slice = Vec::with_capacity(dims[0] * dims[1]);
                for j in 0..dims[1] {
                    for i in 0..dims[0] {
                        let p = Vec3::new(i as f32, j as f32, k as f32) * to_volume;
                        let x = world_from_index.transform_point3(p.as_dvec3());
                        slice.push(rays.transmittance(x, light));
                    }
                }
                slice
            })
            .collect();
        let scale = Vec3::from_array(std::array::from_fn(|a| {
            if hi[a] > 0.0 {
                (dims[a] - 1) as f32 / hi[a]
            } else {
                0.0
            }
        }));
        TransmittanceGrid {
            values,
            dims,
            scale,
        }
    }

    /// Transmittance at a volume index-space position.
    #[inline]
    pub fn at(&self, p: Vec3) -> f32 {
        Trilinear(GridView::new(&self.values, self.dims)).sample(p * self.scale)
    }

    pub fn point_count(&self) -> usize {
        self.values.len()
    }
}

/// The largest transmittance error of the grid and of the shadow rays it would replace
/// (midpoint segments of the frame's step), measured at probe points against converged
/// shadow rays ([`estimate_errors`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowEstimate {
    pub grid: f64,
    pub rays: f64,
    /// Probe points (inside matter: extinction > 0).
    pub probes: usize,
}

/// Probe points of [`estimate_errors`]: at most this many, inside matter.
pub const PROBES: usize = 64;

/// `auto` takes the grid for a fixed-step integrator when its estimated error is at most
/// this many times that of the shadow rays at the frame's step.
pub const GRID_ERROR_FACTOR: f64 = 2.0;

/// Transmittance errors below this count as zero when `auto` compares them.
pub const NEGLIGIBLE_TRANSMITTANCE_ERROR: f64 = 1e-6;

/// [`ShadowEstimate`] of `light`: at up to [`PROBES`] points of a Halton sequence over the
/// volume's index box where the extinction is not zero, the converged transmittance
/// ([`ShadowRays::transmittance_converged`]) against the midpoint shadow ray of the frame's
/// step and against the transmittance grid's trilinear interpolation of its 8 points around
/// the probe (each point's ray as [`TransmittanceGrid::build`] marches it).
pub fn estimate_errors<E: Extinction>(
    rays: &ShadowRays<E>,
    light: &Light,
    world_from_index: DAffine3,
) -> ShadowEstimate {
    let hi = rays.extinction.index_max();
    let dims = TransmittanceGrid::dims_for([0, 1, 2].map(|a| hi[a] as usize + 1));
    let to_volume = grid_to_volume(hi, dims);
    let world = |p: Vec3| world_from_index.transform_point3(p.as_dvec3());
    let (mut grid, mut fixed, mut probes) = (0.0f64, 0.0f64, 0);
    for i in 1..=64 * PROBES {
        let p = Vec3::new(halton(i, 2), halton(i, 3), halton(i, 5)) * hi;
        if !(rays.extinction.sigma_t(p) > 0.0) {
            continue;
        }
        let truth = rays.transmittance_converged(world(p), light) as f64;
        fixed = fixed.max((rays.transmittance(world(p), light) as f64 - truth).abs());
        // The grid cell around p and the interpolation TransmittanceGrid::at makes of it.
        let g = Vec3::from_array(std::array::from_fn(|a| {
            if to_volume[a] > 0.0 {
                p[a] / to_volume[a]
            } else {
                0.0
            }
        }));
        let c = Vec3::from_array(std::array::from_fn(|a| {
            g[a].floor().clamp(0.0, dims[a].saturating_sub(2) as f32)
        }));
        let f = (g - c).clamp(Vec3::ZERO, Vec3::ONE);
        let mut interpolated = 0.0f64;
        for n in 0..8 {
            let corner = Vec3::new((n & 1) as f32, ((n >> 1) & 1) as f32, (n >> 2) as f32);
            let q = ((c + corner) * to_volume).min(hi);
            let w: f32 = (0..3)
                .map(|a| if corner[a] > 0.0 { f[a] } else { 1.0 - f[a] })
                .product();
            if w > 0.0 {
                interpolated += w as f64 * rays.transmittance(world(q), light) as f64;
            }
        }
        grid = grid.max((interpolated - truth).abs());
        probes += 1;
        if probes == PROBES {
            break;
        }
    }
    ShadowEstimate {
        grid,
        rays: fixed,
        probes,
    }
}

/// The radical inverse of `i` in `base` (Halton), in [0, 1).
fn halton(mut i: usize, base: usize) -> f32 {
    let (mut f, mut r) = (1.0f64, 0.0f64);
    while i > 0 {
        f /= base as f64;
        r += f * (i % base) as f64;
        i /= base;
    }
    r as f32
}

/// Volume index per grid index along each axis, for a grid of `dims` over `[0, hi]`.
fn grid_to_volume(hi: Vec3, dims: [usize; 3]) -> Vec3 {
    Vec3::from_array(std::array::from_fn(|a| {
        if dims[a] > 1 {
            hi[a] / (dims[a] - 1) as f32
        } else {
            0.0
        }
    }))
}

/// What a light's transmittance must meet: the frame's step (`exact`, `riemann`), a budget
/// in transmittance (`adaptive`; None where it has none, e.g. a point light's), or
/// convergence (`reference`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ShadowTarget {
    Step,
    Budget(Option<f64>),
    Converged,
}

/// How one light of a frame gets its transmittance, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadowChoice {
    /// [`ShadowMethod::Rays`] or [`ShadowMethod::Volume`].
    pub method: ShadowMethod,
    pub why: String,
    /// The probes' estimate, where the choice took one.
    pub estimate: Option<ShadowEstimate>,
}

impl ShadowChoice {
    /// `{"method": .., "why": .., "grid_error": .., "rays_error": ..}` for `--dry-run` and
    /// the JSON `job` event.
    pub fn to_json(&self) -> serde_json::Value {
        let mut v = serde_json::json!({
            "method": match self.method {
                ShadowMethod::Volume => "volume",
                _ => "rays",
            },
            "why": self.why,
        });
        if let Some(e) = self.estimate {
            v["grid_error"] = e.grid.into();
            v["rays_error"] = e.rays.into();
        }
        v
    }
}

/// Which shadow method a light gets. `rays` is taken as given, and `volume` for the
/// fixed-step integrators (for the others it counts as `auto`). `auto`: converged
/// rays for `reference`; rays when the grid's points are not fewer than the primary samples
/// (each would need a shadow ray); else the grid where the probes ([`estimate_errors`],
/// called only then) put its error within the target: at most [`GRID_ERROR_FACTOR`] times
/// the rays' at the frame's step (both below [`NEGLIGIBLE_TRANSMITTANCE_ERROR`] counting
/// as that), or, for `adaptive`, at most half the budget; rays otherwise.
pub fn choose_shadows(
    method: ShadowMethod,
    target: ShadowTarget,
    volume_dims: [usize; 3],
    primary_samples: f64,
    estimate: impl FnOnce() -> ShadowEstimate,
) -> ShadowChoice {
    let choice = |method, why: String, estimate| ShadowChoice {
        method,
        why,
        estimate,
    };
    let rays_kind = match target {
        ShadowTarget::Step => "shadow rays at the frame's step",
        ShadowTarget::Budget(_) => "step-controlled shadow rays",
        ShadowTarget::Converged => "converged shadow rays",
    };
    match method {
        ShadowMethod::Rays => {
            return choice(
                ShadowMethod::Rays,
                format!("shadow_method = \"rays\": {rays_kind}"),
                None,
            )
        }
        // The planner refuses a given grid for `adaptive` and `reference`; a tool that sets
        // the integrator on a planned scene gets `auto`'s choice.
        ShadowMethod::Volume if target == ShadowTarget::Step => {
            let e = estimate();
            return choice(
                ShadowMethod::Volume,
                format!(
                    "shadow_method = \"volume\" (estimated error {:.1e}, rays {:.1e})",
                    e.grid, e.rays
                ),
                Some(e),
            );
        }
        _ => {}
    }
    let grid: usize = TransmittanceGrid::dims_for(volume_dims).iter().product();
    let limit = match target {
        ShadowTarget::Converged => {
            return choice(
                ShadowMethod::Rays,
                format!("auto: {rays_kind} (integrator = \"reference\")"),
                None,
            )
        }
        ShadowTarget::Budget(None) => {
            return choice(
                ShadowMethod::Rays,
                format!("auto: {rays_kind} (no error budget for a grid)"),
                None,
            )
        }
        _ if grid as f64 >= primary_samples => {
            return choice(
                ShadowMethod::Rays,
                format!(
                    "auto: {rays_kind}: the grid's {grid} points cost more than \
                     {primary_samples:.0} samples' rays"
                ),
                None,
            )
        }
        ShadowTarget::Budget(Some(b)) => 0.5 * b,
        ShadowTarget::Step => f64::NAN,
    };
    let e = estimate();
    let (ok, against) = if limit.is_nan() {
        let rays = e.rays.max(NEGLIGIBLE_TRANSMITTANCE_ERROR);
        (
            e.grid <= GRID_ERROR_FACTOR * rays,
            format!("{GRID_ERROR_FACTOR} x the rays' {:.1e}", e.rays),
        )
    } else {
        (
            e.grid <= limit,
            format!("half the budget {:.1e}", 2.0 * limit),
        )
    };
    if ok {
        choice(
            ShadowMethod::Volume,
            format!(
                "auto: grid: estimated error {:.1e} <= {against}; {grid} points < \
                 {primary_samples:.0} samples",
                e.grid
            ),
            Some(e),
        )
    } else {
        choice(
            ShadowMethod::Rays,
            format!(
                "auto: {rays_kind}: the grid's estimated error {:.1e} > {against}",
                e.grid
            ),
            Some(e),
        )
    }
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ShadowMethod {
    /// A transmittance volume when it costs fewer samples than shadow rays, else rays.
    #[default]
    Auto,
    /// March a shadow ray from every sample to every light (exact, slow).
    Rays,
    /// Precompute light transmittance on a grid per frame and interpolate it.
    Volume,
}

/// Resolved `[scattering]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Scattering {
    pub albedo: f32,
    pub phase: Phase,
    pub shadows: bool,
    pub method: ShadowMethod,
    /// `model = "multiple-scattering"`: the path tracer's settings.
    pub paths: Option<Paths>,
}

/// `[scattering]` keys of `model = "multiple-scattering"`.
#[derive(Clone, Debug, PartialEq)]
pub struct Paths {
    /// The most scattering events of a path (None: unlimited, ended by Russian roulette).
    pub max_bounces: Option<u32>,
    /// Paths per pixel (the most, with `target_error`).
    pub spp: u32,
    pub seed: u64,
    /// The environment that lights the medium.
    pub environment: crate::render::pathtrace::environment::Environment,
    /// The medium's emission per unit of extinction, times the transfer-function colour
    /// (0: none).
    pub emission: f32,
    /// Stop a pixel's paths once the standard error of its mean, relative to the mean, is
    /// at most this.
    pub target_error: Option<f64>,
    /// Each path through a uniformly random point of its pixel (a box filter) instead of
    /// its centre.
    pub jitter: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phase_functions_integrate_to_one() {
        for phase in [
            Phase::Isotropic,
            Phase::HenyeyGreenstein { g: 0.6 },
            Phase::HenyeyGreenstein { g: -0.3 },
        ] {
            // Integral over the sphere = 2 pi * integral over cos theta in [-1, 1].
            let n = 20000;
            let sum: f64 = (0..n)
                .map(|i| phase.eval(-1.0 + 2.0 * (i as f32 + 0.5) / n as f32) as f64)
                .sum::<f64>()
                * 2.0
                / n as f64;
            assert!(
                (sum * 2.0 * std::f64::consts::PI - 1.0).abs() < 1e-3,
                "{phase:?}: {sum}"
            );
        }
        assert_eq!(
            Phase::HenyeyGreenstein { g: 0.0 }.eval(0.3),
            Phase::Isotropic.eval(0.7)
        );
    }

    #[test]
    fn sampled_directions_follow_the_phase_function() {
        let incoming = DVec3::new(0.3, -0.5, 0.8).normalize();
        for phase in [
            Phase::Isotropic,
            Phase::HenyeyGreenstein { g: 0.7 },
            Phase::HenyeyGreenstein { g: -0.4 },
            Phase::HenyeyGreenstein { g: 0.9999 },
        ] {
            // Histogram of the cosine against the density 2 pi p(cos) per unit cosine.
            let (n, bins) = (200_000, 20);
            let mut hist = vec![0usize; bins];
            let mut state = 0x9e3779b97f4a7c15u64;
            let mut uniform = || {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (state >> 11) as f64 / (1u64 << 53) as f64
            };
            let mut mean = 0.0;
            for _ in 0..n {
                let w = phase.sample(incoming, [uniform(), uniform()]);
                assert!((w.length() - 1.0).abs() < 1e-9, "{phase:?}: {w}");
                let c = w.dot(incoming);
                mean += c / n as f64;
                hist[(((c + 1.0) / 2.0 * bins as f64) as usize).min(bins - 1)] += 1;
            }
            let g = match phase {
                Phase::Isotropic => 0.0,
                Phase::HenyeyGreenstein { g } => g as f64,
            };
            // The mean cosine of Henyey-Greenstein is g.
            assert!((mean - g).abs() < 0.01, "{phase:?}: mean cosine {mean}");
            if g < 0.99 {
                for (i, &h) in hist.iter().enumerate() {
                    let (a, b) = (
                        -1.0 + 2.0 * i as f64 / bins as f64,
                        -1.0 + 2.0 * (i + 1) as f64 / bins as f64,
                    );
                    let want: f64 = (0..100)
                        .map(|k| {
                            let c = a + (b - a) * (k as f64 + 0.5) / 100.0;
                            2.0 * std::f64::consts::PI * phase.eval(c as f32) as f64 * (b - a)
                                / 100.0
                        })
                        .sum::<f64>()
                        * n as f64;
                    assert!(
                        (h as f64 - want).abs() < 5.0 * want.sqrt() + 5.0,
                        "{phase:?} bin {i}: {h} want {want:.0}"
                    );
                }
            }
        }
    }

    #[test]
    fn auto_takes_the_grid_only_where_it_is_cheaper_and_accurate() {
        let est = |grid, rays| ShadowEstimate {
            grid,
            rays,
            probes: PROBES,
        };
        let pick = |m, target, samples, e: ShadowEstimate| {
            choose_shadows(m, target, [64; 3], samples, || e).method
        };
        use ShadowMethod::{Auto, Rays, Volume};
        use ShadowTarget::{Budget, Converged, Step};
        // Cheaper and as accurate as the rays it replaces: the grid.
        assert_eq!(pick(Auto, Step, 1e7, est(1e-4, 1e-4)), Volume);
        // Cheaper but less accurate (an error floor at a fine step): rays.
        assert_eq!(pick(Auto, Step, 1e7, est(2.3e-4, 1e-6)), Rays);
        // Both negligible: the grid.
        assert_eq!(pick(Auto, Step, 1e7, est(1e-7, 0.0)), Volume);
        // More points than samples: rays, without probing.
        let never = || -> ShadowEstimate { panic!("probed") };
        assert_eq!(choose_shadows(Auto, Step, [64; 3], 1e4, never).method, Rays);
        // adaptive: within half the budget; reference: never.
        assert_eq!(pick(Auto, Budget(Some(1e-3)), 1e7, est(4e-4, 1.0)), Volume);
        assert_eq!(pick(Auto, Budget(Some(1e-3)), 1e7, est(6e-4, 0.0)), Rays);
        assert_eq!(pick(Auto, Budget(None), 1e7, est(0.0, 0.0)), Rays);
        assert_eq!(pick(Auto, Converged, 1e9, est(0.0, 1.0)), Rays);
        // Given methods are kept.
        assert_eq!(pick(Rays, Step, 1e9, est(0.0, 1.0)), Rays);
        assert_eq!(pick(Volume, Step, 1e2, est(1.0, 0.0)), Volume);
        // ... but never a grid the error control cannot bound.
        assert_eq!(pick(Volume, Converged, 1e9, est(0.0, 0.0)), Rays);
        assert_eq!(pick(Volume, Budget(Some(1e-3)), 1e9, est(1e-3, 0.0)), Rays);
    }
}
