//! SceneFile -> Plan: every check and all I/O happen here, once, before any frame renders.
//! The Plan holds the loaded volume, the transfer function, the camera rig, the frame list
//! and the resolved render settings; frames are evaluated from it by `anim`.

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::farm::{parse_frames, OutputPattern};
use crate::scene::{self, Evaluate, Integrator, Interpolation, Scene, StepUnit};
use crate::transfer::{Opacity, Piecewise, TransferFunction};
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
}

impl VolumeSource {
    pub fn geometry(&self) -> &Geometry {
        match self {
            VolumeSource::Grid(v) => &v.geometry,
            VolumeSource::Analytic { geometry, .. } => geometry,
        }
    }
}

/// The camera of the scene and how it moves over the frames.
#[derive(Clone, Debug)]
pub struct CameraRig {
    pub base: Camera,
    pub orbit: Option<Orbit>,
}

/// Rotation of the camera about an axis through the focal point.
#[derive(Clone, Debug)]
pub struct Orbit {
    pub axis: DVec3,
    pub turns: f64,
    /// The scene's first frame and the number of frames one period of `turns` spans.
    pub first_frame: i64,
    pub frame_count: i64,
}

/// Resolved `[render]` settings.
#[derive(Clone, Debug)]
pub struct RenderSettings {
    /// Segment length in world units.
    pub step: f64,
    pub interpolation: Interpolation,
    pub early_termination: f64,
    pub background: Vec3,
    pub integrator: Integrator,
}

#[derive(Clone, Debug)]
pub struct Plan {
    pub scene_path: PathBuf,
    /// SHA-256 of the scene file text, hex.
    pub scene_hash: String,
    pub output: OutputPattern,
    pub width: u32,
    pub height: u32,
    /// The scene's frames, in order.
    pub frames: Vec<i64>,
    pub camera: CameraRig,
    pub volume: VolumeSource,
    pub transfer: TransferFunction,
    pub settings: RenderSettings,
}

impl Plan {
    /// Checks the scene and loads what it needs.
    pub fn new(scene: &Scene) -> Result<Plan> {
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

        let volume = load_volume(scene)?;
        let transfer = transfer_function(scene)?;
        let camera = camera_rig(scene, &frames)?;
        let settings = render_settings(scene, volume.geometry())?;

        let scene_hash = Sha256::digest(scene.text.as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        Ok(Plan {
            scene_path: scene.path.clone(),
            scene_hash,
            output,
            width,
            height,
            frames,
            camera,
            volume,
            transfer,
            settings,
        })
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

fn load_file(path: &std::path::Path) -> Result<Volume> {
    Err(Error::input(
        path,
        "file sources are wired in with the VTK readers",
    ))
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
            return Err(scene.error_at(
                grid.span(),
                "[volume.grid] is for procedural fields; a file brings its own grid",
            ));
        }
        if v.evaluate == Evaluate::Analytic {
            return Err(scene.error_at(
                source.span(),
                "evaluate = \"analytic\" needs a procedural field, not a file",
            ));
        }
        let path = scene.base_dir().join(source.get_ref());
        return load_file(&path).map(VolumeSource::Grid);
    }
    for key in [
        v.array.as_ref().map(|a| a.span()),
        v.component.as_ref().map(|c| c.span()),
    ]
    .into_iter()
    .flatten()
    {
        return Err(scene.error_at(key, "`array` and `component` apply to a file `source` only"));
    }
    let (span, field) = procedural.into_iter().next().expect("one procedural table");
    let grid = v
        .grid
        .as_ref()
        .map(|g| g.get_ref().clone())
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
    let opacity = match (&t.opacity, &t.extinction) {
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
                "[transfer] needs exactly one of `opacity` (per unit_distance) or `extinction`",
            ))
        }
    };
    Ok(TransferFunction { color, opacity })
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
    let orbit = match &c.orbit {
        None => None,
        Some(o) => {
            let (axis, span) = match &o.axis {
                Some(a) => (DVec3::from_array(*a.get_ref()), a.span()),
                None => (base.up, c.up.span()),
            };
            if !(axis.length() > 0.0) || !axis.is_finite() {
                return Err(scene.error_at(span, "orbit axis must be a non-zero vector"));
            }
            let first = *frames.iter().min().expect("frames are never empty");
            let last = *frames.iter().max().expect("frames are never empty");
            Some(Orbit {
                axis: axis.normalize(),
                turns: o.turns,
                first_frame: first,
                frame_count: last - first + 1,
            })
        }
    };
    Ok(CameraRig { base, orbit })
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
    Ok(RenderSettings {
        step,
        interpolation: r.interpolation,
        early_termination,
        background: DVec3::from_array(r.background).as_vec3(),
        integrator: r.integrator,
    })
}
