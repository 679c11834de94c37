//! SceneFile -> Plan: every check and all I/O happen here, once, before any frame renders.
//! The Plan holds the loaded volume, the transfer function, the camera rig, the frame list
//! and the resolved render settings; frames are evaluated from it by `anim`.

use crate::error::{Error, Result};
use crate::job::farm::{parse_frames, OutputPattern};
use crate::render::camera::Camera;
use crate::render::clip::ClipPlane;
use crate::render::overlay::{
    Colormap, Contours, Isosurface, Overlays, ScalarClip, Slice, COLORMAP_NAMES,
};
use crate::render::scatter::Phase;
use crate::render::shade::{Light, Shading};
use crate::scene::{self, Evaluate, Integrator, Interpolation, Scene, StepUnit};
use crate::scene::{Blend, Compat, LightKind, OpticalModel, Order, PhaseKind, ShadowMethod};
use crate::transfer::{LevoyContour, Opacity, Piecewise, TransferFunction};
use crate::volume::procedural::Procedural;
use crate::volume::{Geometry, Volume};
use glam::{DVec3, Vec3};
use sha2::{Digest, Sha256};
use std::path::PathBuf;
use toml::Spanned;

/// Where the renderer gets scalar values from.
#[derive(Clone, Debug)]
pub enum VolumeSource {
    /// A sampled grid (from a file, or a procedural field sampled on its grid).
    Grid(Volume),
    /// A procedural field evaluated in closed form at every sample; the geometry gives
    /// its bounds and voxel size.
    Analytic {
        field: Procedural,
        geometry: Geometry,
    },
    /// A sparse brick volume (a `.vdb` grid), sampled without a dense copy.
    Sparse(crate::volume::sparse::SparseVolume),
}

impl VolumeSource {
    /// The finite value range (an analytic field's over its grid points).
    pub fn value_range(&self) -> (f64, f64) {
        match self {
            VolumeSource::Grid(v) => v.value_range(),
            VolumeSource::Sparse(v) => v.stats.range.unwrap_or((0.0, 0.0)),
            VolumeSource::Analytic { field, geometry } => field
                .to_volume(geometry.clone())
                .map(|v| v.value_range())
                .unwrap_or((0.0, 0.0)),
        }
    }

    /// Min/max macrocells for empty-space skipping (none for analytic fields).
    pub fn macrocells(&self) -> Option<&crate::render::skip::Macrocells> {
        match self {
            VolumeSource::Grid(v) => Some(v.macrocells()),
            VolumeSource::Sparse(v) => Some(v.macrocells()),
            VolumeSource::Analytic { .. } => None,
        }
    }

    pub fn geometry(&self) -> &Geometry {
        match self {
            VolumeSource::Grid(v) => &v.geometry,
            VolumeSource::Analytic { geometry, .. } => geometry,
            VolumeSource::Sparse(v) => &v.geometry,
        }
    }
}

pub use crate::anim::{CameraMotion, CameraRig, Orbit};

/// Resolved `[render]` settings.
#[derive(Clone, Debug)]
pub struct RenderSettings {
    /// Segment length in world units.
    pub step: f64,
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

/// Resolved `[scattering]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Scattering {
    pub albedo: f32,
    pub phase: Phase,
    pub shadows: bool,
    pub method: ShadowMethod,
}

/// A light as the scene gives it; headlights are resolved per frame from the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightSpec {
    Headlight { radiance: Vec3 },
    Fixed(Light),
}

/// Static geometric clipping (per-frame values are evaluated by `anim`).
#[derive(Clone, Debug, Default)]
pub struct ClipSpec {
    pub planes: Vec<ClipPlane>,
    pub crop: Option<(DVec3, DVec3)>,
    pub clipping_range: Option<(f64, f64)>,
}

#[derive(Clone, Debug)]
pub struct Plan {
    pub scene_path: PathBuf,
    /// SHA-256 of the scene file text, hex.
    pub scene_hash: String,
    pub output: OutputPattern,
    /// The frames' EXR compression (`[output] compression`).
    pub compression: crate::scene::Compression,
    pub width: u32,
    pub height: u32,
    /// The scene's frames, in order.
    pub frames: Vec<i64>,
    pub camera: CameraRig,
    pub volume: VolumeSource,
    pub transfer: TransferFunction,
    pub settings: RenderSettings,
    /// Keyframe tracks, applied in order by `anim::frame_params`.
    pub tracks: Vec<crate::anim::track::Track>,
    /// Time-varying volume files (`plan.volume` then holds the file of the frame the plan
    /// was made for; the job loads the others).
    pub volume_sequence: Option<crate::anim::sequence::VolumeSequence>,
    /// The file `volume` was loaded from, for a time-varying source.
    pub volume_file: Option<PathBuf>,
    /// How a volume file is read (array and component), for loading sequence files later.
    pub array_select: crate::volume::vtk::ArraySelect,
    /// Phong shading, when the scene has `[shading]`.
    pub shading: Option<Shading>,
    /// The scene's lights (one headlight when it names none).
    pub lights: Vec<LightSpec>,
    /// Single scattering, when the model uses it.
    pub scattering: Option<Scattering>,
    pub clip: ClipSpec,
    /// Scalar clipping, slices and isosurfaces (per-frame copies live in FrameParams).
    pub overlays: Overlays,
    /// The frames' classification table, built again only when the transfer function or
    /// the step changes.
    pub class_tables: crate::transfer::ClassTableCache,
}

impl Plan {
    /// Checks the scene and loads what it needs.
    pub fn new(scene: &Scene) -> Result<Plan> {
        Plan::for_frame(scene, None)
    }

    /// As [`Plan::new`], loading the volume file that frame `first` shows for a
    /// time-varying source (default: the scene's first frame) -- a farm job's first frame.
    pub fn for_frame(scene: &Scene, first: Option<i64>) -> Result<Plan> {
        let f = &scene.file;
        let at = |s: std::ops::Range<usize>, m: String| scene.error_at(s, m);

        let width = *f.output.width.get_ref();
        let height = *f.output.height.get_ref();
        if width == 0 || width > 65536 {
            return Err(at(
                f.output.width.span(),
                format!("width {width} must be in 1..=65536"),
            ));
        }
        if height == 0 || height > 65536 {
            return Err(at(
                f.output.height.span(),
                format!("height {height} must be in 1..=65536"),
            ));
        }
        let frames =
            parse_frames(f.output.frames.get_ref()).map_err(|m| at(f.output.frames.span(), m))?;
        let output = output_pattern(scene, &f.output.path, frames.len())?;

        let volume_sequence = crate::anim::sequence::plan_sequence(scene)?;
        let array_select = array_select(scene)?;
        let (volume, volume_file) = match &volume_sequence {
            None => (load_volume(scene)?, None),
            Some(seq) => {
                let frame = first.unwrap_or(frames[0]);
                seq.check_frames(&[frame])?;
                let path = seq.path_of_frame(frame).expect("checked");
                let volume = load_file(&path, &array_select).map(VolumeSource::Grid)?;
                (volume, Some(path))
            }
        };
        let transfer = transfer_function(scene)?;
        let camera = camera_rig(scene, &frames)?;
        let settings = render_settings(scene, volume.geometry())?;
        let shading = f.shading.as_ref().map(|s| shading(scene, s)).transpose()?;
        let lights = lights(scene)?;
        let scattering = scattering(scene, settings.model)?;
        check_integrator(scene, &settings, &transfer)?;
        let clip = clip_spec(scene)?;
        let overlays = overlays(scene, &volume)?;
        let step_scale = crate::anim::track::step_scale(
            scene.file.render.step_unit,
            volume.geometry().min_spacing(),
        );
        let tracks = crate::anim::track::plan_tracks(scene, step_scale, camera.motion.table())?;

        let scene_hash = Sha256::digest(scene.text.as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        let plan = Plan {
            scene_path: scene.path.clone(),
            scene_hash,
            output,
            compression: f.output.compression,
            width,
            height,
            frames,
            camera,
            volume,
            transfer,
            settings,
            tracks,
            volume_sequence,
            volume_file,
            array_select,
            shading,
            lights,
            scattering,
            clip,
            overlays,
            class_tables: Default::default(),
        };
        if plan.settings.compat == Compat::Vtk {
            crate::render::vtk::check(scene, &plan)?;
        }
        Ok(plan)
    }
}

/// The output pattern, resolved against the scene's directory.
pub fn output_pattern(
    scene: &Scene,
    path: &Spanned<String>,
    frame_count: usize,
) -> Result<OutputPattern> {
    let full = scene.base_dir().join(path.get_ref());
    let pattern = OutputPattern::parse(&full.to_string_lossy())
        .map_err(|m| scene.error_at(path.span(), m))?;
    if frame_count > 1 && !pattern.has_placeholder() {
        return Err(scene.error_at(
            path.span(),
            "the output path has no `#` (or `%04d`) frame number, so every frame would overwrite one file",
        ));
    }
    Ok(pattern)
}

/// Reads one volume file: the single place a file source is loaded (also used by the job
/// for the files of a time-varying source).
pub fn load_file(
    path: &std::path::Path,
    select: &crate::volume::vtk::ArraySelect,
) -> Result<Volume> {
    if !path.is_file() {
        return Err(Error::input(path, "the volume file does not exist"));
    }
    if crate::volume::vdb::is_vdb_path(path) {
        // A dense copy of the grid's box (sequences); single files stay sparse (load_source).
        return crate::volume::vdb::load_dense(path, select.array.as_deref());
    }
    crate::volume::vtk::load(path, select)
}

/// As [`load_file`], keeping a `.vdb` grid sparse ([`VolumeSource::Sparse`]); `select.array`
/// is the grid name there.
pub fn load_source(
    path: &std::path::Path,
    select: &crate::volume::vtk::ArraySelect,
) -> Result<VolumeSource> {
    if crate::volume::vdb::is_vdb_path(path) && path.is_file() {
        if !matches!(select.component, crate::volume::vtk::Component::Index(0)) {
            return Err(Error::usage(format!(
                "{}: `component` selects a component of a VTK array; a .vdb grid is scalar (remove the key)",
                path.display()
            )));
        }
        return crate::volume::vdb::load(path, select.array.as_deref())
            .map(|g| VolumeSource::Sparse(g.volume));
    }
    load_file(path, select).map(VolumeSource::Grid)
}

/// `array` and `component` of `[volume]` as the reader's selection.
fn array_select(scene: &Scene) -> Result<crate::volume::vtk::ArraySelect> {
    use crate::volume::vtk::{ArraySelect, Component};
    let v = &scene.file.volume;
    let component = match v.component.as_ref() {
        None => Component::default(),
        Some(c) => match c.get_ref() {
            scene::ComponentKey::Index(i) => Component::Index(*i),
            scene::ComponentKey::Name(n) if n == "magnitude" => Component::Magnitude,
            scene::ComponentKey::Name(n) => {
                return Err(scene.error_at(
                    c.span(),
                    format!("component `{n}`: write an index (0, 1, ...) or \"magnitude\""),
                ))
            }
        },
    };
    // For a .vdb source the grid name (`grid = "name"`, or `array`) travels as `array`.
    let grid_name = v
        .grid
        .as_ref()
        .and_then(|g| g.get_ref().name().map(|n| (g.span(), n.to_owned())));
    let array = match (v.array.as_ref(), grid_name) {
        (Some(_), Some((span, _))) => {
            return Err(scene.error_at(
                span,
                "give the .vdb grid name once: `grid` or `array`, not both",
            ))
        }
        (Some(a), None) => Some(a.get_ref().clone()),
        (None, Some((_, n))) => Some(n),
        (None, None) => None,
    };
    Ok(ArraySelect { array, component })
}

fn load_volume(scene: &Scene) -> Result<VolumeSource> {
    let v = &scene.file.volume;
    let procedural = procedural_field(v);
    let chosen = usize::from(v.source.is_some()) + procedural.len();
    if chosen != 1 {
        return Err(scene.error_at(
            0..0,
            format!(
                "[volume] needs exactly one of `source` or a procedural table ([volume.gaussian], \
                 [volume.sphere], [volume.ramp], [volume.box], [volume.marschner-lobb]); found {chosen}"
            ),
        ));
    }
    if let Some(source) = &v.source {
        if let Some(grid) = &v.grid {
            let vdb = crate::volume::vdb::is_vdb_path(std::path::Path::new(source.get_ref()));
            match grid.get_ref() {
                scene::GridKey::Params(_) => {
                    return Err(scene.error_at(
                        grid.span(),
                        "[volume.grid] is for procedural fields; a file brings its own grid \
                         (for a .vdb file, `grid = \"name\"` picks one of its grids)",
                    ))
                }
                scene::GridKey::Name(_) if !vdb => {
                    return Err(scene.error_at(
                        grid.span(),
                        "`grid = \"name\"` picks a grid of a .vdb file; a VTK file's data is chosen with `array`",
                    ))
                }
                scene::GridKey::Name(_) => {}
            }
        }
        if v.evaluate == Evaluate::Analytic {
            return Err(scene.error_at(
                source.span(),
                "evaluate = \"analytic\" needs a procedural field, not a file",
            ));
        }
        let path = scene.base_dir().join(source.get_ref());
        return load_source(&path, &array_select(scene)?);
    }
    let file_key = v
        .array
        .as_ref()
        .map(|a| a.span())
        .or_else(|| v.component.as_ref().map(|c| c.span()));
    if let Some(key) = file_key {
        return Err(scene.error_at(key, "`array` and `component` apply to a file `source` only"));
    }
    let (span, field) = procedural.into_iter().next().expect("one procedural table");
    check_procedural(&field).map_err(|m| scene.error_at(span.clone(), m))?;
    if let Some(g) = v.grid.as_ref().filter(|g| g.get_ref().name().is_some()) {
        return Err(scene.error_at(g.span(), "`grid = \"name\"` picks a grid of a .vdb `source`; a procedural grid is a [volume.grid] table"));
    }
    let grid = v
        .grid
        .as_ref()
        .and_then(|g| g.get_ref().params().cloned())
        .unwrap_or_default();
    let grid_span = v.grid.as_ref().map_or(span.clone(), |g| g.span());
    let geometry = procedural_geometry(&grid).map_err(|m| scene.error_at(grid_span, m))?;
    match v.evaluate {
        Evaluate::Grid => field
            .to_volume(geometry)
            .map(VolumeSource::Grid)
            .map_err(|e| scene.error_at(span, e.message)),
        Evaluate::Analytic => Ok(VolumeSource::Analytic { field, geometry }),
    }
}

/// The procedural tables present in `[volume]`, with their spans.
fn procedural_field(v: &scene::VolumeSection) -> Vec<(std::ops::Range<usize>, Procedural)> {
    let d = DVec3::from_array;
    let mut out = Vec::new();
    if let Some(g) = &v.gaussian {
        let p = g.get_ref();
        out.push((
            g.span(),
            Procedural::Gaussian {
                center: d(p.center),
                sigma: p.sigma,
                amplitude: p.amplitude,
            },
        ));
    }
    if let Some(s) = &v.sphere {
        let p = s.get_ref();
        out.push((
            s.span(),
            Procedural::Sphere {
                center: d(p.center),
                radius: p.radius,
            },
        ));
    }
    if let Some(r) = &v.ramp {
        let p = r.get_ref();
        out.push((
            r.span(),
            Procedural::Ramp {
                gradient: d(p.gradient),
                offset: p.offset,
            },
        ));
    }
    if let Some(b) = &v.constant_box {
        out.push((
            b.span(),
            Procedural::Constant {
                value: b.get_ref().value,
            },
        ));
    }
    if let Some(m) = &v.marschner_lobb {
        let p = m.get_ref();
        out.push((
            m.span(),
            Procedural::MarschnerLobb {
                fm: p.fm,
                alpha: p.alpha,
            },
        ));
    }
    out
}

/// `[volume.grid]` -> geometry; by default the grid spans [-1, 1]^3.
fn procedural_geometry(g: &scene::GridParams) -> Result<Geometry, String> {
    let dims = g.dimensions;
    if dims.iter().any(|&n| n < 2) || dims.iter().map(|&n| n as u128).product::<u128>() > 1 << 31 {
        return Err(format!(
            "grid dimensions {dims:?}: each must be >= 2 and the product <= 2^31"
        ));
    }
    let extent = DVec3::new(
        (dims[0] - 1) as f64,
        (dims[1] - 1) as f64,
        (dims[2] - 1) as f64,
    );
    let spacing = g
        .spacing
        .map(DVec3::from_array)
        .unwrap_or(DVec3::splat(2.0) / extent);
    let origin = g
        .origin
        .map(DVec3::from_array)
        .unwrap_or(-0.5 * spacing * extent);
    let geometry = Geometry::new(dims, origin, spacing);
    geometry.validate().map_err(|e| e.message)?;
    Ok(geometry)
}

fn transfer_function(scene: &Scene) -> Result<TransferFunction> {
    let t = &scene.file.transfer;
    let nodes3: Vec<(f64, [f64; 3])> = t
        .color
        .get_ref()
        .iter()
        .map(|n| (n[0], [n[1], n[2], n[3]]))
        .collect();
    if nodes3
        .iter()
        .any(|(_, c)| c.iter().any(|&v| !(0.0..=1e6).contains(&v)))
    {
        return Err(scene.error_at(t.color.span(), "colour components must be >= 0"));
    }
    let color = Piecewise::new(&nodes3)
        .map_err(|m| scene.error_at(t.color.span(), format!("color: {m}")))?;
    let one = |nodes: &Spanned<Vec<[f64; 2]>>, name: &str| {
        let n: Vec<(f64, [f64; 1])> = nodes.get_ref().iter().map(|n| (n[0], [n[1]])).collect();
        Piecewise::new(&n).map_err(|m| scene.error_at(nodes.span(), format!("{name}: {m}")))
    };
    let unit_distance = *t.unit_distance.get_ref();
    if !(unit_distance > 0.0 && unit_distance.is_finite()) {
        return Err(scene.error_at(t.unit_distance.span(), "unit_distance must be positive"));
    }
    let opacity = match (&t.opacity, &t.extinction) {
        (None, None) if !t.levoy.is_empty() => {
            let mut contours = Vec::new();
            for c in &t.levoy {
                let l = c.get_ref();
                if !(l.width > 0.0 && (0.0..=1.0).contains(&l.opacity) && l.value.is_finite()) {
                    return Err(scene.error_at(c.span(), "a Levoy contour needs width > 0 and opacity in [0, 1]"));
                }
                contours.push(LevoyContour { value: l.value as f32, width: l.width as f32, opacity: l.opacity as f32 });
            }
            Opacity::Levoy { contours, unit_distance: unit_distance as f32 }
        }
        _ if !t.levoy.is_empty() => {
            return Err(scene.error_at(t.levoy[0].span(), "[[transfer.levoy]] replaces `opacity` and `extinction`; remove them"));
        }
        (Some(o), None) => {
            if o.get_ref().iter().any(|n| !(0.0..=1.0).contains(&n[1])) {
                return Err(scene.error_at(o.span(), "opacity values must be in [0, 1]"));
            }
            let d = *t.unit_distance.get_ref();
            if !(d > 0.0 && d.is_finite()) {
                return Err(
                    scene.error_at(t.unit_distance.span(), "unit_distance must be positive")
                );
            }
            Opacity::PerUnitDistance {
                opacity: one(o, "opacity")?,
                unit_distance: d as f32,
            }
        }
        (None, Some(e)) => {
            if e.get_ref().iter().any(|n| !(n[1] >= 0.0)) {
                return Err(scene.error_at(e.span(), "extinction values must be >= 0"));
            }
            Opacity::Extinction(one(e, "extinction")?)
        }
        _ => {
            return Err(scene.error_at(
                t.color.span(),
                "[transfer] needs exactly one of `opacity` (per unit_distance), `extinction` or [[transfer.levoy]]",
            ))
        }
    };
    let gradient_opacity = t
        .gradient_opacity
        .as_ref()
        .map(|g| one(g, "gradient_opacity"))
        .transpose()?;
    Ok(TransferFunction {
        color,
        opacity,
        gradient_opacity,
    })
}

fn camera_rig(scene: &Scene, frames: &[i64]) -> Result<CameraRig> {
    let c = &scene.file.camera;
    let base = Camera {
        projection: c.projection,
        position: DVec3::from_array(*c.position.get_ref()),
        focal_point: DVec3::from_array(c.focal_point),
        up: DVec3::from_array(*c.up.get_ref()),
        fov_degrees: *c.fov.get_ref(),
        parallel_scale: *c.parallel_scale.get_ref(),
    };
    base.validate()
        .map_err(|m| scene.error_at(c.position.span(), m))?;
    let motion = crate::anim::camera_motion(scene, &base, frames)?;
    Ok(CameraRig { base, motion })
}

fn render_settings(scene: &Scene, geometry: &Geometry) -> Result<RenderSettings> {
    let r = &scene.file.render;
    let step = *r.step.get_ref();
    if !(step > 0.0 && step.is_finite()) {
        return Err(scene.error_at(r.step.span(), format!("step {step} must be positive")));
    }
    let step = match r.step_unit {
        StepUnit::Voxel => step * geometry.min_spacing(),
        StepUnit::World => step,
    };
    let early_termination = *r.early_termination.get_ref();
    if !(0.0..1.0).contains(&early_termination) {
        return Err(scene.error_at(
            r.early_termination.span(),
            "early_termination must be in [0, 1)",
        ));
    }
    if r.background.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
        return Err(scene.error_at(
            0..0,
            "[render] background components must be finite and >= 0",
        ));
    }
    let tolerance = *r.tolerance.get_ref();
    if !(tolerance > 0.0 && tolerance.is_finite()) {
        return Err(scene.error_at(r.tolerance.span(), "tolerance must be positive"));
    }
    Ok(RenderSettings {
        step,
        interpolation: r.interpolation,
        early_termination,
        background: DVec3::from_array(r.background).as_vec3(),
        integrator: r.integrator,
        tolerance,
        model: r.model,
        blend: r.blend,
        order: r.order,
        compat: r.compat,
        skip_empty: r.skip_empty,
    })
}

fn shading(scene: &Scene, s: &Spanned<scene::ShadingSection>) -> Result<Shading> {
    let v = s.get_ref();
    let coefficients = [v.ambient, v.diffuse, v.specular, v.specular_power];
    if coefficients.iter().any(|c| !(c.is_finite() && *c >= 0.0)) {
        return Err(scene.error_at(s.span(), "shading coefficients must be finite and >= 0"));
    }
    Ok(Shading {
        ambient: v.ambient as f32,
        diffuse: v.diffuse as f32,
        specular: v.specular as f32,
        specular_power: v.specular_power as f32,
        model: v.model,
        two_sided: v.two_sided,
    })
}

fn lights(scene: &Scene) -> Result<Vec<LightSpec>> {
    let f = &scene.file;
    if f.light.is_empty() {
        return Ok(vec![LightSpec::Headlight {
            radiance: Vec3::ONE,
        }]);
    }
    f.light
        .iter()
        .map(|l| {
            let v = l.get_ref();
            let radiance = (DVec3::from_array(v.color) * v.intensity).as_vec3();
            if !(radiance.is_finite() && radiance.min_element() >= 0.0) {
                return Err(scene.error_at(
                    l.span(),
                    "light color and intensity must be finite and >= 0",
                ));
            }
            let unit = |d: Option<[f64; 3]>, what: &str| -> Result<Vec3> {
                let d = d.map(DVec3::from_array).ok_or_else(|| {
                    scene.error_at(l.span(), format!("this light needs `{what}`"))
                })?;
                if !(d.length() > 0.0 && d.is_finite()) {
                    return Err(scene.error_at(
                        l.span(),
                        format!("light `{what}` must be finite and non-zero"),
                    ));
                }
                Ok(d.as_vec3())
            };
            let kind = match v.kind {
                LightKind::Headlight => "headlight",
                LightKind::Directional => "directional",
                LightKind::Point => "point",
            };
            let stray = |ok: bool, key: &str| {
                if ok {
                    Ok(())
                } else {
                    Err(scene.error_at(
                        l.span(),
                        format!("`{key}` does not apply to a \"{kind}\" light"),
                    ))
                }
            };
            match v.kind {
                LightKind::Headlight => {
                    stray(v.direction.is_none(), "direction")?;
                    stray(v.position.is_none(), "position")?;
                    Ok(LightSpec::Headlight { radiance })
                }
                LightKind::Directional => {
                    stray(v.position.is_none(), "position")?;
                    Ok(LightSpec::Fixed(Light::Directional {
                        direction: unit(v.direction, "direction")?.normalize(),
                        radiance,
                    }))
                }
                LightKind::Point => {
                    stray(v.direction.is_none(), "direction")?;
                    let position = v
                        .position
                        .map(DVec3::from_array)
                        .ok_or_else(|| scene.error_at(l.span(), "this light needs `position`"))?;
                    Ok(LightSpec::Fixed(Light::Point {
                        position: position.as_vec3(),
                        radiance,
                    }))
                }
            }
        })
        .collect()
}

fn scattering(scene: &Scene, model: OpticalModel) -> Result<Option<Scattering>> {
    let f = &scene.file;
    match (&f.scattering, model) {
        (Some(s), OpticalModel::SingleScattering) => {
            let v = s.get_ref();
            if !(0.0..=1.0).contains(&v.albedo) {
                return Err(scene.error_at(s.span(), "albedo must be in [0, 1]"));
            }
            if !(v.g > -1.0 && v.g < 1.0) {
                return Err(scene.error_at(s.span(), "the Henyey-Greenstein g must be in (-1, 1)"));
            }
            let phase = match v.phase {
                PhaseKind::Isotropic => Phase::Isotropic,
                PhaseKind::HenyeyGreenstein => Phase::HenyeyGreenstein { g: v.g as f32 },
            };
            Ok(Some(Scattering {
                albedo: v.albedo as f32,
                phase,
                shadows: v.shadows,
                method: v.shadow_method,
            }))
        }
        (None, OpticalModel::SingleScattering) => Ok(Some(Scattering {
            albedo: 1.0,
            phase: Phase::Isotropic,
            shadows: true,
            method: ShadowMethod::Auto,
        })),
        (Some(s), _) => Err(scene.error_at(
            s.span(),
            "[scattering] applies to render.model = \"single-scattering\" only",
        )),
        (None, _) => Ok(None),
    }
}

fn clip_spec(scene: &Scene) -> Result<ClipSpec> {
    let f = &scene.file;
    let mut planes = Vec::new();
    for p in &f.clip_plane {
        let v = p.get_ref();
        let normal = DVec3::from_array(v.normal);
        let origin = DVec3::from_array(v.origin);
        if !(normal.length() > 0.0 && normal.is_finite() && origin.is_finite()) {
            return Err(scene.error_at(
                p.span(),
                "a clip plane needs a finite origin and a non-zero normal",
            ));
        }
        planes.push(ClipPlane {
            origin,
            normal: normal.normalize(),
        });
    }
    let crop = match &f.crop {
        None => None,
        Some(c) => {
            let (lo, hi) = (
                DVec3::from_array(c.get_ref().min),
                DVec3::from_array(c.get_ref().max),
            );
            if !(lo.cmplt(hi).all() && lo.is_finite() && hi.is_finite()) {
                return Err(scene.error_at(c.span(), "crop min must be below max on every axis"));
            }
            Some((lo, hi))
        }
    };
    let clipping_range = match &f.camera.clipping_range {
        None => None,
        Some(r) => {
            let [near, far] = *r.get_ref();
            if !(near >= 0.0 && near < far) {
                return Err(scene.error_at(r.span(), "clipping_range needs 0 <= near < far"));
            }
            Some((near, far))
        }
    };
    Ok(ClipSpec {
        planes,
        crop,
        clipping_range,
    })
}

/// The pre-integration table is over the value alone: it cannot hold what depends on the
/// gradient or on lights (docs/accuracy.md).
fn check_integrator(
    scene: &Scene,
    settings: &RenderSettings,
    transfer: &TransferFunction,
) -> Result<()> {
    let f = &scene.file;
    if settings.integrator != Integrator::Preintegrated {
        return Ok(());
    }
    let why = if f.shading.is_some() {
        Some("[shading]")
    } else if settings.model == OpticalModel::SingleScattering {
        Some("model = \"single-scattering\"")
    } else if transfer.needs_gradient() {
        Some("gradient opacity or Levoy contours")
    } else {
        None
    };
    match why {
        Some(what) => Err(scene.error_at(
            0..0,
            format!("integrator = \"preintegrated\" tables the transfer function of the value alone and cannot be used with {what}; use \"exact\" or \"adaptive\""),
        )),
        None => Ok(()),
    }
}

fn overlays(scene: &Scene, volume: &VolumeSource) -> Result<Overlays> {
    let f = &scene.file;
    let scalar_clip = match &f.scalar_clip {
        None => None,
        Some(c) => {
            let v = c.get_ref();
            if v.ranges.is_empty()
                || v.ranges
                    .iter()
                    .any(|r| !(r[0] <= r[1] && r[0].is_finite() && r[1].is_finite()))
            {
                return Err(scene.error_at(
                    c.span(),
                    "scalar_clip ranges must be non-empty [lo, hi] pairs with lo <= hi",
                ));
            }
            if !(v.soft >= 0.0 && v.soft.is_finite()) {
                return Err(scene.error_at(c.span(), "scalar_clip soft must be >= 0"));
            }
            let ranges = v
                .ranges
                .iter()
                .map(|r| (r[0] as f32, r[1] as f32))
                .collect();
            Some(ScalarClip {
                ranges,
                soft: v.soft as f32,
                slices: v.slices,
            })
        }
    };
    let geometry = volume.geometry();
    let (lo, hi) = geometry.world_bounds();
    let data_range = volume.value_range();
    let mut slices = Vec::new();
    for s in &f.slice {
        let v = s.get_ref();
        let bad = |m: &str| scene.error_at(s.span(), m);
        let (origin, normal) = match (v.axis, v.origin, v.normal) {
            (Some(axis), None, None) => {
                let a = axis as usize;
                let at = match (v.position, v.fraction) {
                    (Some(p), None) => p,
                    (None, Some(t)) => lo[a] + t * (hi[a] - lo[a]),
                    _ => return Err(bad("an axis slice needs exactly one of `position` (world) or `fraction` (0..1)")),
                };
                let mut origin = (lo + hi) * 0.5;
                origin[a] = at;
                let mut normal = DVec3::ZERO;
                normal[a] = 1.0;
                (origin, normal)
            }
            (None, Some(o), Some(n)) if v.position.is_none() && v.fraction.is_none() => {
                let n = DVec3::from_array(n);
                if !(n.length() > 0.0 && n.is_finite()) {
                    return Err(bad("slice normal must be non-zero"));
                }
                (DVec3::from_array(o), n.normalize())
            }
            _ => {
                return Err(bad(
                    "a slice needs `axis` with `position` or `fraction`, or `origin` with `normal`",
                ))
            }
        };
        let colormap = match &v.colormap_table {
            Some(t) => Colormap::from_srgb(t).map_err(|m| bad(&format!("colormap_table: {m}")))?,
            None => Colormap::named(&v.colormap).ok_or_else(|| {
                bad(&format!(
                    "unknown colormap `{}`; use one of {} or a colormap_table",
                    v.colormap,
                    COLORMAP_NAMES.join(", ")
                ))
            })?,
        };
        let range = v
            .range
            .map(|r| (r[0] as f32, r[1] as f32))
            .unwrap_or((data_range.0 as f32, data_range.1 as f32));
        if !(0.0..=1.0).contains(&v.opacity) {
            return Err(bad("slice opacity must be in [0, 1]"));
        }
        let contours = match &v.contours {
            None => None,
            Some(c) if c.interval > 0.0 && c.width > 0.0 => Some(Contours {
                interval: c.interval as f32,
                width: c.width as f32,
                color: DVec3::from_array(c.color).as_vec3(),
            }),
            Some(_) => return Err(bad("contour interval and width must be positive")),
        };
        slices.push(Slice {
            origin,
            normal,
            colormap,
            range,
            opacity: v.opacity as f32,
            contours,
        });
    }
    let mut isosurfaces = Vec::new();
    for i in &f.isosurface {
        let v = i.get_ref();
        if !(v.value.is_finite() && (0.0..=1.0).contains(&v.opacity)) {
            return Err(scene.error_at(
                i.span(),
                "an isosurface needs a finite value and opacity in [0, 1]",
            ));
        }
        isosurfaces.push(Isosurface {
            value: v.value as f32,
            color: DVec3::from_array(v.color).as_vec3(),
            opacity: v.opacity as f32,
        });
    }
    Ok(Overlays {
        scalar_clip,
        slices,
        isosurfaces,
    })
}

/// Parameters for which a procedural field is finite everywhere.
fn check_procedural(field: &Procedural) -> Result<(), String> {
    let ok = match *field {
        Procedural::Gaussian {
            center,
            sigma,
            amplitude,
        } => center.is_finite() && sigma > 0.0 && sigma.is_finite() && amplitude.is_finite(),
        Procedural::Sphere { center, radius } => center.is_finite() && radius.is_finite(),
        Procedural::Ramp { gradient, offset } => gradient.is_finite() && offset.is_finite(),
        Procedural::Constant { value } => value.is_finite(),
        Procedural::MarschnerLobb { fm, alpha } => {
            fm.is_finite() && alpha.is_finite() && alpha > -1.0
        }
    };
    if ok {
        Ok(())
    } else {
        Err(format!("procedural parameters {field:?} must be finite (gaussian sigma > 0, marschner-lobb alpha > -1)"))
    }
}
