//! `[render]`, `[output]` size, `[shading]`, `[[light]]`, `[scattering]`, clipping and
//! `[transfer]` -> the renderer's spec and the values the animation varies.

use crate::anim::Animation;
use crate::anim::{ClipSpec, LightSpec};
use crate::error::Result;
use crate::render::clip::ClipPlane;
use crate::render::pathtrace::environment::{Environment, EnvironmentMap};
use crate::render::scatter::Paths;
use crate::render::scatter::{Phase, Scattering, ShadowMethod};
use crate::render::settings::{Blend, Compat, Integrator, OpticalModel, RenderSettings};
use crate::render::shade::{Light, Shading};
use crate::render::RenderSpec;
use crate::scene::{self, Evaluate, LightKind, PhaseKind, Scene};
use crate::transfer::{LevoyContour, Opacity, Piecewise, TransferFunction};
use crate::volume::VolumeSource;
use glam::{DVec3, Vec3};
use toml::Spanned;

/// `[render]` (without the step), `[output]` width and height, `[shading]` and
/// `[scattering]` -> the renderer's spec.
pub(super) fn render_spec(scene: &Scene) -> Result<RenderSpec> {
    let f = &scene.file;
    let size = |s: &Spanned<u32>, what: &str| {
        let v = *s.get_ref();
        if v == 0 || v > 65536 {
            return Err(scene.error_at(s.span(), format!("{what} {v} must be in 1..=65536")));
        }
        Ok(v)
    };
    let width = size(&f.output.width, "width")?;
    let height = size(&f.output.height, "height")?;
    let r = &f.render;
    let early_termination = *r.early_termination.get_ref();
    if !(0.0..1.0).contains(&early_termination) {
        return Err(scene.error_at(
            r.early_termination.span(),
            "early_termination must be in [0, 1)",
        ));
    }
    if r.background
        .iter()
        .any(|&v| !(0.0..=f32::MAX as f64).contains(&v))
    {
        return Err(scene.error_at(
            0..0,
            format!(
                "[render] background {:?}: each component must be between 0 and 3.4e38 (the \
                 largest float32); 1 is full intensity",
                r.background
            ),
        ));
    }
    if r.transparent && r.background != [0.0; 3] {
        return Err(scene.error_at(
            0..0,
            "[render] transparent = true leaves the background out; remove `background` (or \
             set it to [0, 0, 0])",
        ));
    }
    let tolerance = *r.tolerance.get_ref();
    if !(tolerance > 0.0 && tolerance.is_finite()) {
        return Err(scene.error_at(r.tolerance.span(), "tolerance must be positive"));
    }
    let settings = RenderSettings {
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
    };
    Ok(RenderSpec {
        width,
        height,
        shading: f.shading.as_ref().map(|s| shading(scene, s)).transpose()?,
        scattering: scattering(scene, settings.model)?,
        settings,
        brick: None,
    })
}

/// `render.step` in world units (`step_scale` converts `step_unit`s), at least
/// [`MIN_STEP_VOXELS`] of the volume's smallest spacing.
pub(super) fn step(scene: &Scene, step_scale: f64, min_spacing: f64) -> Result<f64> {
    let r = &scene.file.render;
    let step = *r.step.get_ref();
    if !(step > 0.0 && step.is_finite()) {
        return Err(scene.error_at(r.step.span(), format!("step {step} must be positive")));
    }
    let world = step * step_scale;
    check_step(world, min_spacing).map_err(|m| scene.error_at(r.step.span(), m))?;
    Ok(world)
}

/// The smallest step, in voxels of the smallest spacing: below float32's relative precision
/// (1.2e-7) consecutive sample positions stop moving, even in a volume one voxel wide.
pub const MIN_STEP_VOXELS: f64 = 1e-7;

/// The most nominal samples a frame may ask for (rays times samples along the volume's
/// diagonal): some 10^4 core-hours at this machine's rate; a larger frame is refused.
pub const MAX_FRAME_SAMPLES: f64 = 1e13;

/// Checks a step of `world` units against the volume's smallest spacing.
pub(super) fn check_step(world: f64, min_spacing: f64) -> Result<(), String> {
    let voxels = world / min_spacing;
    if !(voxels >= MIN_STEP_VOXELS) {
        return Err(format!(
            "step {world} (world units) is {voxels:.3e} voxel: steps below {MIN_STEP_VOXELS} \
             voxel are refused; use a larger step"
        ));
    }
    Ok(())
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

pub(super) fn lights(scene: &Scene) -> Result<Vec<LightSpec>> {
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

/// `[scattering]` of the scattering models (None for the others, which refuse the table).
fn scattering(scene: &Scene, model: OpticalModel) -> Result<Option<Scattering>> {
    let f = &scene.file;
    let multiple = model == OpticalModel::MultipleScattering;
    if !(multiple || model == OpticalModel::SingleScattering) {
        return match &f.scattering {
            Some(s) => Err(scene.error_at(
                s.span(),
                "[scattering] applies to render.model = \"single-scattering\" or \
                 \"multiple-scattering\" only",
            )),
            None => Ok(None),
        };
    }
    if multiple {
        check_multiple_scattering(scene)?;
    }
    let Some(s) = &f.scattering else {
        return Ok(Some(Scattering {
            albedo: 1.0,
            phase: Phase::Isotropic,
            shadows: true,
            method: ShadowMethod::Auto,
            paths: multiple.then_some(Paths {
                max_bounces: None,
                spp: DEFAULT_SPP,
                seed: 0,
                environment: Environment::Constant(Vec3::ZERO),
                emission: 0.0,
                target_error: None,
                jitter: false,
            }),
        }));
    };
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
    let paths = if multiple {
        if !v.shadows || v.shadow_method != ShadowMethod::Auto {
            return Err(scene.error_at(
                s.span(),
                "`shadows` and `shadow_method` apply to single scattering: multiple \
                 scattering always attenuates light, by ratio tracking; remove them",
            ));
        }
        Some(paths(scene, v)?)
    } else {
        let only_multiple = [
            ("max_bounces", v.max_bounces.as_ref().map(Spanned::span)),
            ("spp", v.spp.as_ref().map(Spanned::span)),
            ("seed", v.seed.as_ref().map(Spanned::span)),
            ("environment", v.environment.as_ref().map(Spanned::span)),
            (
                "environment_map",
                v.environment_map.as_ref().map(Spanned::span),
            ),
            (
                "environment_rotation",
                v.environment_rotation.as_ref().map(Spanned::span),
            ),
            ("emission", v.emission.as_ref().map(Spanned::span)),
            ("target_error", v.target_error.as_ref().map(Spanned::span)),
            ("jitter", v.jitter.as_ref().map(Spanned::span)),
        ];
        if let Some((key, Some(span))) = only_multiple.into_iter().find(|(_, s)| s.is_some()) {
            return Err(scene.error_at(
                span,
                format!("`{key}` applies to render.model = \"multiple-scattering\" only"),
            ));
        }
        None
    };
    Ok(Some(Scattering {
        albedo: v.albedo as f32,
        phase,
        shadows: v.shadows,
        method: v.shadow_method,
        paths,
    }))
}

/// Paths per pixel when `spp` is not given.
const DEFAULT_SPP: u32 = 64;

/// The most paths per pixel.
const MAX_SPP: u32 = 1 << 24;

/// The most paths a frame may ask for: days of this machine's time, as
/// [`MAX_FRAME_SAMPLES`] bounds the other models.
pub const MAX_FRAME_PATHS: f64 = 1e12;

/// The path tracer's keys of `[scattering]`.
fn paths(scene: &Scene, v: &scene::ScatteringSection) -> Result<Paths> {
    let max_bounces = match &v.max_bounces {
        Some(b) if *b.get_ref() == 0 => {
            return Err(scene.error_at(
                b.span(),
                "max_bounces must be at least 1 (1 is single scattering)",
            ))
        }
        b => b.as_ref().map(|b| *b.get_ref()),
    };
    let spp = match &v.spp {
        Some(n) if !(1..=MAX_SPP).contains(n.get_ref()) => {
            return Err(scene.error_at(n.span(), format!("spp must be in 1..={MAX_SPP}")))
        }
        n => n.as_ref().map_or(DEFAULT_SPP, |n| *n.get_ref()),
    };
    let environment = environment(scene, v)?;
    let emission = match &v.emission {
        Some(e) if !(0.0..=f32::MAX as f64).contains(e.get_ref()) => {
            return Err(scene.error_at(
                e.span(),
                "emission must be between 0 and 3.4e38 (1 glows as the emission-absorption \
                 model)",
            ))
        }
        e => e.as_ref().map_or(0.0, |e| *e.get_ref() as f32),
    };
    let target_error = match &v.target_error {
        Some(t) if !(*t.get_ref() > 0.0 && t.get_ref().is_finite()) => {
            return Err(scene.error_at(
                t.span(),
                "target_error must be positive (a relative standard error, e.g. 0.01)",
            ))
        }
        t => t.as_ref().map(|t| *t.get_ref()),
    };
    let out = &scene.file.output;
    let paths = *out.width.get_ref() as f64 * *out.height.get_ref() as f64 * spp as f64;
    if paths > MAX_FRAME_PATHS {
        let span = v.spp.as_ref().map_or(out.width.span(), Spanned::span);
        return Err(scene.error_at(
            span,
            format!(
                "{paths:.3e} paths a frame (width x height x spp) are more than \
                 {MAX_FRAME_PATHS:.0e}; lower spp or the image size"
            ),
        ));
    }
    Ok(Paths {
        max_bounces,
        spp,
        seed: v.seed.as_ref().map_or(0, |s| *s.get_ref()),
        environment,
        emission,
        target_error,
        jitter: v.jitter.as_ref().is_some_and(|j| *j.get_ref()),
    })
}

/// `environment`, `environment_map` and `environment_rotation` -> the environment.
fn environment(scene: &Scene, v: &scene::ScatteringSection) -> Result<Environment> {
    let scale = match &v.environment {
        Some(e)
            if e.get_ref()
                .iter()
                .any(|&c| !(0.0..=f32::MAX as f64).contains(&c)) =>
        {
            return Err(scene.error_at(
                e.span(),
                "each environment component must be between 0 and 3.4e38 (1 is full \
                 intensity)",
            ))
        }
        e => e
            .as_ref()
            .map(|e| DVec3::from_array(*e.get_ref()).as_vec3()),
    };
    let Some(file) = &v.environment_map else {
        if let Some(r) = &v.environment_rotation {
            return Err(scene.error_at(
                r.span(),
                "environment_rotation turns environment_map, which is not given",
            ));
        }
        return Ok(Environment::Constant(scale.unwrap_or(Vec3::ZERO)));
    };
    let rotation = match &v.environment_rotation {
        Some(r) if !r.get_ref().is_finite() => {
            return Err(scene.error_at(r.span(), "environment_rotation must be finite (degrees)"))
        }
        r => r.as_ref().map_or(0.0, |r| r.get_ref().to_radians()),
    };
    let path = super::normalised(&scene.base_dir().join(file.get_ref()));
    let located = |e: crate::error::Error| {
        let mut at = scene.error_at(file.span(), format!("environment_map: {}", e.message));
        at.kind = e.kind;
        at
    };
    let image = crate::output::read_exr(&path).map_err(located)?;
    let texels = map_texels(&image).map_err(|m| located(crate::error::Error::input(&path, m)))?;
    let map = EnvironmentMap::new(
        image.width,
        image.height,
        texels,
        scale.unwrap_or(Vec3::ONE),
        rotation,
    );
    Ok(Environment::Map(std::sync::Arc::new(map)))
}

/// An environment map's R, G, B texels, or why they are refused (no such channels, no
/// texels, a component that is NaN, infinite or negative).
fn map_texels(image: &crate::output::ExrImage) -> std::result::Result<Vec<[f32; 3]>, String> {
    let channel = |name: &str| {
        image.channel(name).ok_or_else(|| {
            let names: Vec<&str> = image.channels.keys().map(String::as_str).collect();
            format!(
                "an environment map needs channels R, G and B; this one has {}",
                names.join(", ")
            )
        })
    };
    let (r, g, b) = (channel("R")?, channel("G")?, channel("B")?);
    if image.width == 0 || image.height == 0 {
        return Err("the environment map has no texels".to_string());
    }
    let mut texels = Vec::with_capacity(r.len());
    for (i, ((&r, &g), &b)) in r.iter().zip(g).zip(b).enumerate() {
        for (name, c) in [("R", r), ("G", g), ("B", b)] {
            if !(c.is_finite() && c >= 0.0) {
                return Err(format!(
                    "texel ({}, {}) has {name} = {c}: environment radiance must be finite and >= 0",
                    i % image.width,
                    i / image.width
                ));
            }
        }
        texels.push([r, g, b]);
    }
    Ok(texels)
}

/// What multiple scattering does not draw or shade: refused, naming the key.
fn check_multiple_scattering(scene: &Scene) -> Result<()> {
    let f = &scene.file;
    let refuse = |span: std::ops::Range<usize>, what: &str| {
        Err(scene.error_at(
            span,
            format!("render.model = \"multiple-scattering\" {what}"),
        ))
    };
    if let Some(s) = &f.shading {
        return refuse(
            s.span(),
            "lights the medium by scattering, not by gradient shading: remove [shading]",
        );
    }
    if f.render.blend != Blend::Composite {
        return refuse(0..0, "needs blend = \"composite\"");
    }
    Ok(())
}

pub(super) fn clip_spec(scene: &Scene) -> Result<ClipSpec> {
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
/// gradient or on lights; `adaptive` and `reference` keep the light transmittance in their
/// error control, which a fixed transmittance grid is not (docs/accuracy.md).
pub(super) fn check_integrator(
    scene: &Scene,
    spec: &RenderSpec,
    transfer: &TransferFunction,
) -> Result<()> {
    let settings = &spec.settings;
    let grid = spec
        .scattering
        .as_ref()
        .is_some_and(|s| s.shadows && s.method == ShadowMethod::Volume);
    if grid
        && matches!(
            settings.integrator,
            Integrator::Adaptive | Integrator::Reference
        )
    {
        let span = scene.file.scattering.as_ref().map_or(0..0, |s| s.span());
        return Err(scene.error_at(
            span,
            format!(
                "shadow_method = \"volume\" cannot be used with integrator = \"{}\": the grid's interpolation error is outside its error control; use \"auto\" (which takes the grid where its estimated error is within the tolerance) or \"rays\"",
                settings.integrator.name()
            ),
        ));
    }
    if settings.integrator != Integrator::Preintegrated {
        return Ok(());
    }
    let why = if spec.shading.is_some() {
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

pub(super) fn transfer_function(scene: &Scene) -> Result<TransferFunction> {
    let t = &scene.file.transfer;
    let nodes3: Vec<(f64, [f64; 3])> = t
        .color
        .get_ref()
        .iter()
        .map(|n| (n[0], [n[1], n[2], n[3]]))
        .collect();
    if let Some(v) = nodes3
        .iter()
        .flat_map(|(_, c)| c.iter())
        .find(|&&v| !(0.0..=1e6).contains(&v))
    {
        return Err(scene.error_at(
            t.color.span(),
            format!(
                "colour component {v}: colours must be between 0 and 1e6 (1 is full intensity)"
            ),
        ));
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

/// Bytes a frame takes per pixel, rendered and encoded: the film's pixel, the five float
/// planes of the EXR and its compressed blocks.
pub(super) const FRAME_BYTES_PER_PIXEL: u128 = 64;

/// Refuses a job whose frame (or stored gradients) cannot fit in the memory left, with both
/// figures, before anything renders.
pub(super) fn check_memory(
    scene: &Scene,
    spec: &RenderSpec,
    animation: &Animation,
    volume: &VolumeSource,
) -> Result<()> {
    let f = &scene.file;
    let pixels = spec.width as u128 * spec.height as u128;
    let what = format!("a {}x{} frame", spec.width, spec.height);
    crate::memory::check(pixels * FRAME_BYTES_PER_PIXEL, &what)
        .map_err(|m| scene.error_at(f.output.width.span(), m))?;
    let shaded = spec.shading.is_some() || animation.transfer.needs_gradient();
    if let (true, VolumeSource::Grid(v)) = (shaded, volume) {
        let bytes = (v.geometry.voxel_count() * std::mem::size_of::<glam::Vec4>()) as u128;
        if bytes <= crate::volume::GRADIENT_BYTES_LIMIT as u128 {
            crate::memory::check(bytes, "the volume's stored gradients (16 bytes a voxel)")
                .map_err(|m| scene.error_at(0..0, m))?;
        }
    }
    Ok(())
}

/// `compat = "vtk"`: refuses what the VTK-compatible caster cannot mimic, naming the key.
pub(super) fn check_vtk_compat(
    scene: &Scene,
    spec: &RenderSpec,
    animation: &Animation,
    volume: &VolumeSource,
) -> Result<()> {
    if spec.settings.compat != Compat::Vtk {
        return Ok(());
    }
    let f = &scene.file;
    let point_light = animation
        .lights
        .iter()
        .any(|l| matches!(l, LightSpec::Fixed(Light::Point { .. })));
    if let VolumeSource::Paged(v) = volume {
        return Err(scene.error_at(
            f.volume.source.as_ref().map_or(0..0, |s| s.span()),
            format!(
                "compat = \"vtk\" renders a volume held in memory, and {} takes more than half of the memory limit, so it is read by bricks; raise --memory-limit or use the native renderer",
                v.path().display()
            ),
        ));
    }
    let analytic =
        f.volume.evaluate == Evaluate::Analytic || matches!(volume, VolumeSource::Analytic { .. });
    let refusal = crate::render::vtk::refusal(
        spec,
        &animation.transfer,
        animation.clip.clipping_range.is_some(),
        point_light,
        analytic,
    );
    match refusal {
        None => Ok(()),
        Some(r) if r.key == "camera.clipping_range" => Err(scene.error_at(
            f.camera.position.span(),
            format!("compat = \"vtk\" needs {}: {}", r.key, r.why),
        )),
        Some(r) => Err(scene.error_at(
            0..0,
            format!("compat = \"vtk\" cannot mimic `{}`: {}", r.key, r.why),
        )),
    }
}
