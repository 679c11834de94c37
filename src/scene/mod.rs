//! The scene file: a plain serde mirror of the TOML (`SceneFile`), with no I/O and no checks
//! beyond types. Unknown keys and wrong types are errors that name `file:line:column`.
//!
//! Every key is documented in `docs/scene.md` (type, default, example). Values that the
//! planner must check later keep their source span ([`toml::Spanned`]) so its errors can
//! point at them too.

use crate::anim::track::{Ease, KeyInterpolation};
use crate::anim::PathCurve;
use crate::error::{Error, Result};
use crate::output::Compression;
use crate::render::camera::Projection;
use crate::render::scatter::ShadowMethod;
use crate::render::settings::{Blend, Compat, Integrator, Interpolation, OpticalModel, Order};
use crate::render::shade::ShadingModel;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// The whole scene file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    pub output: OutputSection,
    pub camera: CameraSection,
    pub volume: VolumeSection,
    pub transfer: TransferSection,
    #[serde(default)]
    pub render: RenderSection,
    /// `[[track]]`: keyframed parameters (docs/animation.md).
    #[serde(default)]
    pub track: Vec<TrackSection>,
    /// Gradient-based Phong shading; absent = unshaded.
    pub shading: Option<Spanned<ShadingSection>>,
    /// Lights for shading and single scattering; none = one headlight.
    #[serde(default)]
    pub light: Vec<Spanned<LightSection>>,
    /// Scattering parameters (`render.model = "single-scattering"` or
    /// `"multiple-scattering"`).
    pub scattering: Option<Spanned<ScatteringSection>>,
    /// Half-spaces kept; each keeps the points x with `dot(x - origin, normal) >= 0`.
    #[serde(default)]
    pub clip_plane: Vec<Spanned<ClipPlaneSection>>,
    /// An axis-aligned world box kept.
    pub crop: Option<Spanned<CropSection>>,
    /// Only values inside these ranges contribute.
    pub scalar_clip: Option<Spanned<ScalarClipSection>>,
    #[serde(default)]
    pub slice: Vec<Spanned<SliceSection>>,
    #[serde(default)]
    pub isosurface: Vec<Spanned<IsosurfaceSection>>,
}

/// `[scalar_clip]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScalarClipSection {
    /// `[[lo, hi], ...]`: value ranges kept.
    pub ranges: Spanned<Vec<[f64; 2]>>,
    /// Width of the linear ramp outside each range (0 = hard).
    #[serde(default)]
    pub soft: f64,
    /// Also clip slice pixels by their value.
    #[serde(default)]
    pub slices: bool,
}

/// `[[slice]]`: axis-aligned (`axis` + `position` or `fraction`) or oblique
/// (`origin` + `normal`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SliceSection {
    pub axis: Option<Axis>,
    /// World coordinate along `axis`.
    pub position: Option<Spanned<f64>>,
    /// Fraction (0..1) of the volume's world extent along `axis`.
    pub fraction: Option<Spanned<f64>>,
    pub origin: Option<[f64; 3]>,
    pub normal: Option<[f64; 3]>,
    /// `"viridis"`, `"magma"`, `"gray"` or `"cool-warm"`.
    #[serde(default = "default_colormap")]
    pub colormap: Spanned<String>,
    /// `[[t, r, g, b], ...]` with t in [0, 1] and sRGB colours, instead of `colormap`.
    pub colormap_table: Option<Vec<[f64; 4]>>,
    /// Values mapped to the ends of the colour map (default: the data range).
    pub range: Option<[f64; 2]>,
    #[serde(default = "one")]
    pub opacity: f64,
    pub contours: Option<ContourSection>,
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Axis {
    X,
    Y,
    Z,
}

/// `contours = { interval = .., width = .., color = [..] }` of a slice.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContourSection {
    pub interval: f64,
    /// Line width in world units.
    pub width: f64,
    #[serde(default)]
    pub color: [f64; 3],
}

fn default_colormap() -> Spanned<String> {
    Spanned::new(0..0, "viridis".to_string())
}

/// `[[isosurface]]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IsosurfaceSection {
    pub value: Spanned<f64>,
    #[serde(default = "white")]
    pub color: [f64; 3],
    #[serde(default = "one")]
    pub opacity: f64,
}

/// `[shading]`: Phong / Blinn-Phong lighting of the gradient normal (Levoy 1988).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShadingSection {
    #[serde(default = "default_ambient")]
    pub ambient: f64,
    #[serde(default = "default_diffuse")]
    pub diffuse: f64,
    #[serde(default = "default_specular")]
    pub specular: f64,
    #[serde(default = "default_specular_power")]
    pub specular_power: f64,
    #[serde(default)]
    pub model: ShadingModel,
    /// Light both faces of the isosurface-like layers (|n.l|), as VTK does.
    #[serde(default = "yes")]
    pub two_sided: bool,
}

/// `[[light]]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightSection {
    pub kind: LightKind,
    /// Directional: the direction the light travels (from the light into the scene).
    pub direction: Option<[f64; 3]>,
    /// Point: the light's world position.
    pub position: Option<[f64; 3]>,
    #[serde(default = "white")]
    pub color: [f64; 3],
    #[serde(default = "one")]
    pub intensity: f64,
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum LightKind {
    /// Travels along the camera's view direction, following the camera.
    Headlight,
    Directional,
    Point,
}

/// `[scattering]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScatteringSection {
    /// Scattering over extinction, in [0, 1]; the transfer-function colour tints it.
    #[serde(default = "one")]
    pub albedo: f64,
    #[serde(default)]
    pub phase: PhaseKind,
    /// Henyey-Greenstein asymmetry in (-1, 1).
    #[serde(default)]
    pub g: f64,
    /// Attenuate light by the volume between the sample and the light.
    #[serde(default = "yes")]
    pub shadows: bool,
    #[serde(default)]
    pub shadow_method: ShadowMethod,
    /// Multiple scattering: the most scattering events of a path (absent: unlimited).
    pub max_bounces: Option<Spanned<u32>>,
    /// Multiple scattering: paths per pixel.
    pub spp: Option<Spanned<u32>>,
    /// Multiple scattering: the random numbers' seed.
    pub seed: Option<Spanned<u64>>,
    /// Multiple scattering: the constant environment's radiance `[r, g, b]`, or the factor
    /// of `environment_map`'s texels.
    pub environment: Option<Spanned<[f64; 3]>>,
    /// Multiple scattering: a latitude-longitude EXR map of the environment's radiance,
    /// relative to the scene file.
    pub environment_map: Option<Spanned<String>>,
    /// Multiple scattering: the map's turn about +z, degrees.
    pub environment_rotation: Option<Spanned<f64>>,
    /// Multiple scattering: the medium's emission per unit of extinction, times the colour.
    pub emission: Option<Spanned<f64>>,
    /// Multiple scattering: stop a pixel at this relative standard error.
    pub target_error: Option<Spanned<f64>>,
    /// Multiple scattering: each path through a random point of its pixel.
    pub jitter: Option<Spanned<bool>>,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum PhaseKind {
    #[default]
    Isotropic,
    HenyeyGreenstein,
}

/// `[[clip_plane]]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClipPlaneSection {
    pub origin: [f64; 3],
    pub normal: [f64; 3],
}

/// `[crop]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CropSection {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

fn default_ambient() -> f64 {
    0.1
}
fn default_diffuse() -> f64 {
    0.7
}
fn default_specular() -> f64 {
    0.2
}
fn default_specular_power() -> f64 {
    10.0
}
fn yes() -> bool {
    true
}
fn white() -> [f64; 3] {
    [1.0; 3]
}

/// `[output]`: where frames go and how big they are.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    /// Path pattern, relative to the scene file; `#` runs are the zero-padded frame number.
    pub path: Spanned<String>,
    #[serde(default = "default_width")]
    pub width: Spanned<u32>,
    #[serde(default = "default_height")]
    pub height: Spanned<u32>,
    /// Frame list, e.g. `"0-9"`, `"1-100x5"`, `"1,5,10-20"`.
    #[serde(default = "default_frames")]
    pub frames: Spanned<String>,
    /// The EXR files' lossless compression.
    #[serde(default)]
    pub compression: Compression,
}

fn default_width() -> Spanned<u32> {
    Spanned::new(0..0, 640)
}
fn default_height() -> Spanned<u32> {
    Spanned::new(0..0, 480)
}
fn default_frames() -> Spanned<String> {
    Spanned::new(0..0, "0".to_string())
}

/// `[camera]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    #[serde(default)]
    pub projection: Projection,
    pub position: Spanned<[f64; 3]>,
    #[serde(default)]
    pub focal_point: [f64; 3],
    #[serde(default = "default_up")]
    pub up: Spanned<[f64; 3]>,
    /// Vertical field of view in degrees (perspective).
    #[serde(default = "default_fov")]
    pub fov: Spanned<f64>,
    /// Half the view height in world units (orthographic; VTK's ParallelScale).
    #[serde(default = "default_parallel_scale")]
    pub parallel_scale: Spanned<f64>,
    /// Rotate the camera about the focal point over the frame range.
    pub orbit: Option<OrbitSection>,
    /// Move the camera along a polyline or spline at constant speed (docs/animation.md).
    pub path: Option<Spanned<PathSection>>,
    /// Near and far clipping distances along the view direction (default: unbounded).
    /// Nothing nearer than `near` or farther than `far` is rendered.
    pub clipping_range: Option<Spanned<[f64; 2]>>,
    /// Move the camera along its view direction so that the volume's bounding sphere fills
    /// the view (ParaView's reset camera), looking at the box's centre.
    #[serde(default)]
    pub fit: bool,
}

fn default_up() -> Spanned<[f64; 3]> {
    Spanned::new(0..0, [0.0, 1.0, 0.0])
}
fn default_fov() -> Spanned<f64> {
    Spanned::new(0..0, 30.0)
}
fn default_parallel_scale() -> Spanned<f64> {
    Spanned::new(0..0, 1.0)
}

/// `[volume]`: exactly one of `source` (a file) or one procedural table.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VolumeSection {
    /// Path of a volume file, relative to the scene file.
    pub source: Option<Spanned<String>>,
    /// Time-varying data: a list of files, file number n = entry n (docs/animation.md).
    pub sources: Option<Spanned<Vec<String>>>,
    /// File number of frame 0 for a numbered `source` or `sources` (default 0).
    pub frame_offset: Option<Spanned<i64>>,
    /// File numbers per frame (default 1; 0.5 shows each file for two frames).
    pub frame_step: Option<Spanned<f64>>,
    /// Name of the data array in the file (default: the active scalars).
    pub array: Option<Spanned<String>>,
    /// Component of a multi-component array: an index or `"magnitude"`.
    pub component: Option<Spanned<ComponentKey>>,
    pub gaussian: Option<Spanned<GaussianParams>>,
    pub sphere: Option<Spanned<SphereParams>>,
    pub ramp: Option<Spanned<RampParams>>,
    #[serde(rename = "box")]
    pub constant_box: Option<Spanned<BoxParams>>,
    #[serde(rename = "marschner-lobb")]
    pub marschner_lobb: Option<Spanned<MarschnerLobbParams>>,
    /// Either the grid a procedural field is sampled on (the `[volume.grid]` table), or the
    /// name of the grid to read from a `.vdb` source (`grid = "density"`; default: `density`,
    /// else the file's first float grid; docs/vdb.md).
    pub grid: Option<Spanned<GridKey>>,
    /// `"grid"` (sample on the grid, then interpolate) or `"analytic"` (evaluate the
    /// closed form at every ray sample; procedural fields only).
    #[serde(default)]
    pub evaluate: Evaluate,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum ComponentKey {
    Index(usize),
    Name(String),
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Evaluate {
    #[default]
    Grid,
    Analytic,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaussianParams {
    #[serde(default)]
    pub center: [f64; 3],
    #[serde(default = "default_sigma")]
    pub sigma: f64,
    #[serde(default = "one")]
    pub amplitude: f64,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereParams {
    #[serde(default)]
    pub center: [f64; 3],
    #[serde(default = "default_radius")]
    pub radius: f64,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RampParams {
    #[serde(default = "default_gradient")]
    pub gradient: [f64; 3],
    #[serde(default)]
    pub offset: f64,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxParams {
    #[serde(default = "one")]
    pub value: f64,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarschnerLobbParams {
    #[serde(default = "default_fm")]
    pub fm: f64,
    #[serde(default = "default_alpha")]
    pub alpha: f64,
}

/// `[volume] grid`: a `.vdb` grid name (a string) or a procedural grid (a table).
#[derive(Clone, Debug, PartialEq)]
pub enum GridKey {
    Name(String),
    Params(GridParams),
}

impl GridKey {
    /// The procedural grid, when `grid` is a table.
    pub fn params(&self) -> Option<&GridParams> {
        match self {
            GridKey::Params(p) => Some(p),
            GridKey::Name(_) => None,
        }
    }

    /// The `.vdb` grid name, when `grid` is a string.
    pub fn name(&self) -> Option<&str> {
        match self {
            GridKey::Name(n) => Some(n),
            GridKey::Params(_) => None,
        }
    }
}

impl<'de> Deserialize<'de> for GridKey {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = GridKey;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a grid name (for a .vdb source) or a [volume.grid] table")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> std::result::Result<GridKey, E> {
                Ok(GridKey::Name(v.to_owned()))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                map: A,
            ) -> std::result::Result<GridKey, A::Error> {
                GridParams::deserialize(serde::de::value::MapAccessDeserializer::new(map))
                    .map(GridKey::Params)
            }
        }
        d.deserialize_any(Visit)
    }
}

/// `[volume.grid]`: dimensions and placement of a procedural field's grid.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GridParams {
    #[serde(default = "default_dims")]
    pub dimensions: [usize; 3],
    /// World position of the first grid point; default: centred on the origin.
    pub origin: Option<[f64; 3]>,
    /// Grid spacing; default: the grid spans [-1, 1] along each axis.
    pub spacing: Option<[f64; 3]>,
}

impl Default for GridParams {
    fn default() -> Self {
        GridParams {
            dimensions: default_dims(),
            origin: None,
            spacing: None,
        }
    }
}

fn default_sigma() -> f64 {
    0.25
}
fn default_radius() -> f64 {
    0.8
}
fn default_gradient() -> [f64; 3] {
    [0.5, 0.0, 0.0]
}
fn default_fm() -> f64 {
    6.0
}
fn default_alpha() -> f64 {
    0.25
}
fn default_dims() -> [usize; 3] {
    [64, 64, 64]
}
fn one() -> f64 {
    1.0
}

/// `[transfer]`: piecewise-linear colour and opacity over the scalar value.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransferSection {
    /// `[[value, r, g, b], ...]`, values increasing.
    pub color: Spanned<Vec<[f64; 4]>>,
    /// `[[value, opacity], ...]`: opacity of a slab `unit_distance` thick (VTK's scalar
    /// opacity with ScalarOpacityUnitDistance).
    pub opacity: Option<Spanned<Vec<[f64; 2]>>>,
    /// `[[value, sigma_t], ...]`: extinction coefficient per world unit (instead of opacity).
    pub extinction: Option<Spanned<Vec<[f64; 2]>>>,
    #[serde(default = "default_unit_distance")]
    pub unit_distance: Spanned<f64>,
    /// `[[gradient_magnitude, factor], ...]`: multiplies the opacity by a function of the
    /// world-space gradient magnitude (VTK's gradient opacity).
    pub gradient_opacity: Option<Spanned<Vec<[f64; 2]>>>,
    /// Levoy's isovalue-contour classification, replacing `opacity`/`extinction`
    /// (several contours combine as 1 - prod(1 - a_i)).
    #[serde(default)]
    pub levoy: Vec<Spanned<LevoySection>>,
}

/// `[[transfer.levoy]]`: opacity `opacity` at the isovalue `value`, falling off linearly
/// over a world-space thickness `width` (Levoy 1988, eq. 3).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LevoySection {
    pub value: f64,
    pub width: f64,
    pub opacity: f64,
}

fn default_unit_distance() -> Spanned<f64> {
    Spanned::new(0..0, 1.0)
}

/// `[render]`: sampling and compositing settings.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderSection {
    /// Length of one ray segment, in `step_unit`s.
    #[serde(default = "default_step")]
    pub step: Spanned<f64>,
    #[serde(default)]
    pub step_unit: StepUnit,
    #[serde(default)]
    pub interpolation: Interpolation,
    /// Stop a ray when its transmittance falls below this (0 disables).
    #[serde(default = "default_early_termination")]
    pub early_termination: Spanned<f64>,
    #[serde(default)]
    pub background: [f64; 3],
    /// Leave the background out: RGB is the volume's premultiplied colour, A its opacity,
    /// and PNG frames get an alpha channel (for compositing).
    #[serde(default)]
    pub transparent: bool,
    #[serde(default)]
    pub integrator: Integrator,
    /// `integrator = "adaptive"`: the error allowed per pixel (radiance units), > 0.
    #[serde(default = "default_tolerance")]
    pub tolerance: Spanned<f64>,
    #[serde(default)]
    pub model: OpticalModel,
    #[serde(default)]
    pub blend: Blend,
    #[serde(default)]
    pub order: Order,
    #[serde(default)]
    pub compat: Compat,
    /// Skip samples in macrocells whose values the transfer function shows as empty
    /// (never changes a pixel; off only to measure it).
    #[serde(default = "yes")]
    pub skip_empty: bool,
}

impl Default for RenderSection {
    fn default() -> Self {
        RenderSection {
            step: default_step(),
            step_unit: StepUnit::default(),
            interpolation: Interpolation::default(),
            early_termination: default_early_termination(),
            background: [0.0; 3],
            transparent: false,
            integrator: Integrator::default(),
            tolerance: default_tolerance(),
            model: OpticalModel::default(),
            blend: Blend::default(),
            order: Order::default(),
            compat: Compat::default(),
            skip_empty: true,
        }
    }
}

fn default_step() -> Spanned<f64> {
    Spanned::new(0..0, 0.5)
}
fn default_tolerance() -> Spanned<f64> {
    Spanned::new(0..0, 1e-3)
}
fn default_early_termination() -> Spanned<f64> {
    Spanned::new(0..0, 1e-4)
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum StepUnit {
    /// Multiples of the smallest grid spacing.
    #[default]
    Voxel,
    /// World units.
    World,
}

/// A parsed scene and where it came from (for error locations and relative paths).
#[derive(Clone, Debug)]
pub struct Scene {
    pub file: SceneFile,
    pub path: PathBuf,
    pub text: String,
}

impl Scene {
    /// Reads and parses a scene file.
    pub fn load(path: &Path) -> Result<Scene> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            Error::usage(format!(
                "{}: cannot read the scene file: {e}",
                path.display()
            ))
        })?;
        Scene::parse(path, text)
    }

    /// Parses scene text; `path` names it in errors and anchors relative paths.
    pub fn parse(path: &Path, text: String) -> Result<Scene> {
        match toml::from_str::<SceneFile>(&text) {
            Ok(file) => Ok(Scene {
                file,
                path: path.to_path_buf(),
                text,
            }),
            Err(e) => {
                let span = e.span().unwrap_or(0..0);
                let message = user_terms(e.message(), key_before(&text, span.start));
                Err(error_at(path, &text, span, &message))
            }
        }
    }

    /// An error about the value at `span` (from a [`Spanned`] field) of this scene.
    pub fn error_at(&self, span: std::ops::Range<usize>, message: impl AsRef<str>) -> Error {
        error_at(&self.path, &self.text, span, message.as_ref())
    }

    /// The directory relative paths in the scene are resolved against.
    pub fn base_dir(&self) -> &Path {
        self.path.parent().unwrap_or(Path::new("."))
    }
}

/// The key written before the value at byte `at` on its line (`width = 640.5` -> `width`).
fn key_before(text: &str, at: usize) -> Option<&str> {
    let line = text.get(..at)?.rsplit('\n').next()?;
    let key = line.trim_end().strip_suffix('=')?.trim_end();
    key.rsplit(['.', ' ', '\t', '{', ','])
        .next()
        .filter(|k| !k.is_empty())
}

/// A parse error in the user's terms: serde names Rust types (`expected u32`, `untagged
/// enum ComponentKey`); these say what to write instead.
fn user_terms(message: &str, key: Option<&str>) -> String {
    let got = message
        .strip_prefix("invalid type: ")
        .or_else(|| message.strip_prefix("invalid value: "))
        .and_then(|m| m.split(", expected").next());
    let whole = ["u8", "u16", "u32", "u64", "usize"]
        .iter()
        .any(|t| message.ends_with(&format!("expected {t}")));
    if whole {
        let what = match key {
            Some(k @ ("width" | "height")) => format!("{k} must be a whole number of pixels"),
            Some(k) => format!("`{k}` must be a whole number, 0 or more"),
            None => "this value must be a whole number, 0 or more".to_string(),
        };
        return match got {
            Some(g) => format!("{what} (not {g})"),
            None => what,
        };
    }
    let replaced = [
        ("expected i64", "expected a whole number"),
        ("expected f64", "expected a number"),
        ("expected f32", "expected a number"),
        ("expected a sequence", "expected an array"),
        (
            "data did not match any variant of untagged enum ComponentKey",
            "component must be an index (0, 1, ...) or \"magnitude\"",
        ),
        (
            "data did not match any variant of untagged enum KeyValue",
            "a key's value must be a number or an array of numbers",
        ),
        ("expected tuple struct Key", "expected a key [frame, value]"),
    ];
    let mut m = message.to_string();
    for (rust, user) in replaced {
        m = m.replace(rust, user);
    }
    m
}

/// `file:line:column: message`, 1-based; a default value (empty span at 0) has no location.
fn error_at(path: &Path, text: &str, span: std::ops::Range<usize>, message: &str) -> Error {
    if span == (0..0) {
        return Error::usage(format!("{}: {message}", path.display()));
    }
    let start = span.start.min(text.len());
    let before = &text[..start];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    Error::usage(format!("{}:{line}:{column}: {message}", path.display()))
}

/// `[camera.orbit]`: the position turns about `axis` through `center`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrbitSection {
    /// Rotation axis; defaults to the camera's `up`.
    pub axis: Option<Spanned<[f64; 3]>>,
    /// Full turns over the scene's frame range.
    #[serde(default = "one")]
    pub turns: f64,
    /// The point the camera turns about; default: the focal point.
    pub center: Option<[f64; 3]>,
    /// Distance from `center`; default: that of `position`.
    pub radius: Option<Spanned<f64>>,
    /// Degrees above the plane through `center` normal to `axis`; default: that of `position`.
    pub elevation: Option<Spanned<f64>>,
    #[serde(default)]
    pub ease: Ease,
}

/// `[camera.path]`: the position moves along a polyline or spline through `points` at
/// constant speed from frame `start` to frame `end`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathSection {
    pub points: Spanned<Vec<[f64; 3]>>,
    #[serde(default)]
    pub curve: PathCurve,
    /// Frame at the first point; default: the scene's first frame.
    pub start: Option<f64>,
    /// Frame at the last point; default: the scene's last frame.
    pub end: Option<f64>,
    #[serde(default)]
    pub ease: Ease,
}

/// `[[track]]` as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackSection {
    /// The animated parameter, e.g. `"camera.fov"`.
    pub target: Spanned<String>,
    /// `[[frame, value], ...]`, frames strictly increasing (fractional frames allowed).
    pub keys: Spanned<Vec<Key>>,
    #[serde(default)]
    pub interpolation: KeyInterpolation,
    #[serde(default)]
    pub ease: Ease,
}

/// One key: `[frame, value]` or `[frame, [x, y, z]]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
pub struct Key(pub f64, pub KeyValue);

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum KeyValue {
    Scalar(f64),
    Vector(Vec<f64>),
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
[output]
path = "out/f.####.exr"
[camera]
position = [0, 0, 5]
[volume.box]
[transfer]
color = [[0, 1, 1, 1]]
opacity = [[0, 0.5]]
"#;

    #[test]
    fn minimal_scene_gets_documented_defaults() {
        let s = Scene::parse(Path::new("s.toml"), MINIMAL.to_string()).unwrap();
        let f = &s.file;
        assert_eq!(
            (*f.output.width.get_ref(), *f.output.height.get_ref()),
            (640, 480)
        );
        assert_eq!(f.camera.projection, Projection::Perspective);
        assert_eq!(*f.camera.fov.get_ref(), 30.0);
        assert_eq!(*f.render.step.get_ref(), 0.5);
        assert_eq!(f.render.interpolation, Interpolation::Trilinear);
        assert_eq!(f.volume.constant_box.as_ref().unwrap().get_ref().value, 1.0);
    }

    #[test]
    fn unknown_key_names_file_line_and_column() {
        let text = MINIMAL.replace("[camera]\n", "[camera]\nzoom = 2\n");
        let e = Scene::parse(Path::new("dir/s.toml"), text).unwrap_err();
        assert!(
            e.message
                .starts_with("dir/s.toml:5:1: unknown field `zoom`"),
            "{}",
            e.message
        );
    }

    #[test]
    fn wrong_type_names_file_line_and_column() {
        let text = MINIMAL.replace("position = [0, 0, 5]", "position = \"far\"");
        let e = Scene::parse(Path::new("s.toml"), text).unwrap_err();
        assert!(
            e.message.starts_with("s.toml:5:12: invalid type"),
            "{}",
            e.message
        );
        let text = MINIMAL.replace("[volume.box]", "[volume.box]\nvalue = \"x\"");
        let e = Scene::parse(Path::new("s.toml"), text).unwrap_err();
        assert!(e.message.starts_with("s.toml:7:9:"), "{}", e.message);
    }

    /// Wrong types are told in the user's terms, not serde's Rust type names.
    #[test]
    fn type_errors_name_no_rust_types() {
        let cases = [
            (
                "[output]\n",
                "[output]\nwidth = 640.5\n",
                "s.toml:3:9: width must be a whole number of pixels (not floating point `640.5`)",
            ),
            (
                "[output]\n",
                "[output]\nheight = -4\n",
                "height must be a whole number of pixels (not integer `-4`)",
            ),
            (
                "[transfer]\n",
                "[transfer]\nunit_distance = \"x\"\n",
                "expected a number",
            ),
            (
                "[volume.box]\n",
                "[volume]\ncomponent = 1.5\n[volume.box]\n",
                "component must be an index (0, 1, ...) or \"magnitude\"",
            ),
        ];
        for (from, to, want) in cases {
            let text = MINIMAL.replacen(from, to, 1);
            let e = Scene::parse(Path::new("s.toml"), text).unwrap_err();
            assert!(e.message.contains(want), "want `{want}` in `{}`", e.message);
            for rust in ["u32", "f64", "usize", "untagged", "ComponentKey"] {
                assert!(!e.message.contains(rust), "{}", e.message);
            }
        }
    }
}
