//! The renderer's closed sets of choices (optical model, blend, order, integrator,
//! interpolation, conventions) and the settings of a job that stay the same for every frame.
//! The scene file names them in `[render]`; the scene layer deserialises these enums.

use glam::Vec3;
use serde::Deserialize;

/// The optical model of Max 1995 whose equation is integrated along each ray.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum OpticalModel {
    /// dI/ds = g: glowing, transparent matter (I = I0 + integral of c sigma_t).
    Emission,
    /// dI/ds = -tau I: the background seen through absorbing matter.
    Absorption,
    /// dI/ds = g - tau I with g = c sigma_t.
    #[default]
    EmissionAbsorption,
    /// Light from the scene's lights scattered once toward the eye, with shadows.
    SingleScattering,
    /// Light scattered any number of times: Monte Carlo volume path tracing
    /// ([`crate::render::pathtrace`]).
    MultipleScattering,
}

/// How samples along a ray combine into a pixel.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Blend {
    /// The optical model's integral.
    #[default]
    Composite,
    /// Classify the largest value on the ray.
    Maximum,
    /// Classify the smallest value on the ray.
    Minimum,
    /// Classify the length-weighted mean value on the ray.
    Average,
    /// The integral of emission c sigma_t along the ray, without attenuation.
    Additive,
}

/// Compositing order along a ray.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Order {
    /// Near to far, with early ray termination.
    #[default]
    FrontToBack,
    /// Far to near: Out = In (1 - a) + C a (no early termination).
    BackToFront,
}

/// Numerical conventions to follow.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Compat {
    /// volbatch's own, accurate conventions.
    #[default]
    None,
    /// Mimic vtkFixedPointVolumeRayCastMapper (see docs/vtk-compat.md).
    Vtk,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Interpolation {
    Nearest,
    #[default]
    Trilinear,
    /// Catmull-Rom (interpolating, C1) over the 4x4x4 neighbourhood.
    Tricubic,
}

/// How each ray segment is integrated (docs/accuracy.md).
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    /// Opacity-corrected sample compositing at the lattice points t0 + k step, each sample
    /// standing for the segment after it (VTK's ray caster); first order.
    Riemann,
    /// Exponential integrator per segment, with extinction and colour constant over the
    /// segment (sampled at its midpoint): alpha = -expm1(-sigma dt); second order.
    #[default]
    Exact,
    /// Pre-integrated transfer function (Engel, Kraus, Ertl 2001): a table over (front
    /// value, back value) for the frame's step, the value linear in between.
    Preintegrated,
    /// Per-ray step control by step tripling of `exact` to `[render] tolerance`, with a
    /// per-pixel error estimate (EXR channel `E`); `step` is the largest step.
    Adaptive,
    /// Ground truth: `exact` on 16 sub-segments of every step, rays on grids split at the
    /// classification's kinks (slow).
    Reference,
}

impl Integrator {
    pub const ALL: [Integrator; 5] = [
        Integrator::Riemann,
        Integrator::Exact,
        Integrator::Preintegrated,
        Integrator::Adaptive,
        Integrator::Reference,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Integrator::Riemann => "riemann",
            Integrator::Exact => "exact",
            Integrator::Preintegrated => "preintegrated",
            Integrator::Adaptive => "adaptive",
            Integrator::Reference => "reference",
        }
    }

    /// Whether the integrator writes a per-pixel error estimate (the EXR channel `E`).
    pub fn estimates_error(self) -> bool {
        self == Integrator::Adaptive
    }
}

/// Resolved `[render]` settings.
#[derive(Clone, Debug)]
pub struct RenderSettings {
    pub interpolation: Interpolation,
    pub early_termination: f64,
    pub background: Vec3,
    pub integrator: Integrator,
    /// `integrator = "adaptive"`: error allowed per pixel.
    pub tolerance: f64,
    pub model: OpticalModel,
    pub blend: Blend,
    pub order: Order,
    pub compat: Compat,
    /// Empty-space skipping with min/max macrocells.
    pub skip_empty: bool,
}
