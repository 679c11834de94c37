//! SceneFile -> Plan: every check and all I/O happen here, once, before any frame renders.
//! The plan holds the loaded volume, the renderer's spec, the animation (from which every
//! frame's parameters are evaluated) and the output names; it builds the domain objects of
//! the layers below from the scene's sections, with errors that point at the scene.

mod camera;
mod overlays;
mod render;
mod sequence;
mod tracks;
mod volume;
mod warnings;

pub use volume::{load_file, load_source};

use crate::anim::frames::parse_frames;
use crate::anim::Animation;
use crate::error::Result;
use crate::output::{Compression, FrameMeta, OutputPattern};
use crate::render::frame::FrameParams;
use crate::render::{RenderSpec, Renderer};
use crate::scene::Scene;
use crate::volume::vtk::ArraySelect;
use crate::volume::VolumeSource;
use sha2::{Digest, Sha256};
use std::path::PathBuf;
use toml::Spanned;

#[derive(Clone, Debug)]
pub struct Plan {
    pub scene_path: PathBuf,
    /// SHA-256 of the scene file text, hex.
    pub scene_hash: String,
    pub output: OutputPattern,
    /// The frames' EXR compression (`[output] compression`).
    pub compression: Compression,
    /// `[render] transparent`: no background, and PNG frames with alpha.
    pub transparent: bool,
    /// The scene's frames, in order.
    pub frames: Vec<i64>,
    pub volume: VolumeSource,
    /// The file `volume` was loaded from, for a time-varying source (the job loads the
    /// other frames' files).
    pub volume_file: Option<PathBuf>,
    /// How a volume file is read (array and component), for loading sequence files later.
    pub array_select: ArraySelect,
    /// What the renderer renders every frame with.
    pub render: RenderSpec,
    /// What varies over the frames.
    pub animation: Animation,
    /// What looks wrong before anything renders ([`warnings`]), each a message that names
    /// the scene key; for the frames the plan was made for.
    pub warnings: Vec<String>,
}

impl Plan {
    /// Checks the scene and loads what it needs.
    pub fn new(scene: &Scene) -> Result<Plan> {
        Plan::for_job(scene, None)
    }

    /// As [`Plan::new`] for a job that renders `job_frames` (default: the scene's frames):
    /// a time-varying source loads the file of the first of them, and the warnings are
    /// those of these frames.
    pub fn for_job(scene: &Scene, job_frames: Option<&[i64]>) -> Result<Plan> {
        let f = &scene.file;
        let frames = parse_frames(f.output.frames.get_ref())
            .map_err(|m| scene.error_at(f.output.frames.span(), m))?;
        let job_frames = job_frames.filter(|j| !j.is_empty()).unwrap_or(&frames);
        let output = output_pattern(scene, &f.output.path, frames.len())?;
        let sequence = sequence::plan_sequence(scene)?;
        let array_select = volume::array_select(scene)?;
        let (volume, volume_file) = match &sequence {
            None => (volume::load_volume(scene)?, None),
            Some(seq) => {
                let frame = job_frames[0];
                // A missing first file: every missing file of the job is named.
                if seq.check_frames(&[frame]).is_err() {
                    seq.check_frames(job_frames)
                        .map_err(|e| volume::sequence_error(scene, e))?;
                }
                let path = seq.path_of_frame(frame).expect("checked");
                let volume = volume::load_sequence_file(scene, &path, &array_select)
                    .map(VolumeSource::Grid)?;
                (volume, Some(path))
            }
        };
        let spec = render::render_spec(scene)?;
        let transfer = render::transfer_function(scene)?;
        render::check_integrator(scene, &spec, &transfer)?;
        let camera =
            camera::camera_rig(scene, &frames, volume.geometry(), (spec.width, spec.height))?;
        let lights = render::lights(scene)?;
        let step_scale = tracks::step_scale(f.render.step_unit, volume.geometry().min_spacing());
        let animation = Animation {
            step: render::step(scene, step_scale, volume.geometry().min_spacing())?,
            tracks: tracks::plan_tracks(scene, step_scale, camera.motion.table())?,
            camera,
            transfer,
            lights,
            clip: render::clip_spec(scene)?,
            overlays: overlays::overlays(scene, &volume)?,
            sequence,
        };
        render::check_vtk_compat(scene, &spec, &animation, &volume)?;
        render::check_memory(scene, &spec, &animation, &volume)?;
        let warnings = warnings::warnings(
            scene,
            &animation,
            &volume,
            job_frames,
            (spec.width, spec.height),
        );
        let scene_hash = Sha256::digest(scene.text.as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        Ok(Plan {
            scene_path: normalised(&scene.path),
            scene_hash,
            output,
            compression: f.output.compression,
            transparent: f.render.transparent,
            frames,
            volume,
            volume_file,
            array_select,
            render: spec,
            animation,
            warnings,
        })
    }

    /// Frame `frame`'s parameters.
    pub fn frame(&self, frame: i64) -> FrameParams {
        self.animation.frame(frame)
    }

    /// Checks a frame's evaluated parameters (tracks may overshoot between keys) and the
    /// work it asks for: its step against the volume's spacing and its nominal samples
    /// against [`render::MAX_FRAME_SAMPLES`].
    pub fn check_frame(&self, p: &FrameParams) -> std::result::Result<(), String> {
        crate::anim::check_frame(p)?;
        let g = self.volume.geometry();
        render::check_step(p.step, g.min_spacing())?;
        let rays = self.render.width as f64 * self.render.height as f64;
        let samples = rays * g.index_max().length() / (p.step / g.min_spacing());
        if samples > render::MAX_FRAME_SAMPLES {
            return Err(format!(
                "frame {} asks for about {samples:.1e} samples ({rays:.0} rays at a step of \
                 {:.3e} voxel); the most a frame may take is {:.0e}: use a larger step or a \
                 smaller image",
                p.frame,
                p.step / g.min_spacing(),
                render::MAX_FRAME_SAMPLES
            ));
        }
        Ok(())
    }

    /// The header of frame `frame`, rendered at segment length `step` in `render_seconds`.
    pub fn frame_meta(&self, frame: i64, step: f64, render_seconds: f64) -> FrameMeta {
        FrameMeta {
            frame,
            scene_hash: self.scene_hash.clone(),
            render_seconds,
            step,
            integrator: self.render.settings.integrator.name().to_string(),
            compression: self.compression,
            transparent: self.transparent,
            partial: false,
            part: None,
        }
    }

    /// A renderer for this plan's frames (each job makes one: it holds the caches its
    /// frames share).
    pub fn renderer(&self) -> Renderer {
        Renderer::new(self.render.clone())
    }
}

/// The output pattern, resolved against the scene's directory.
pub fn output_pattern(
    scene: &Scene,
    path: &Spanned<String>,
    frame_count: usize,
) -> Result<OutputPattern> {
    if path.get_ref().trim().is_empty() {
        return Err(scene.error_at(
            path.span(),
            "the output path is empty: give a file name such as \"out/frame.####.exr\"",
        ));
    }
    let full = scene.base_dir().join(path.get_ref());
    let pattern = OutputPattern::parse(&normalised(&full).to_string_lossy())
        .map_err(|m| scene.error_at(path.span(), m))?;
    pattern
        .format()
        .map_err(|m| scene.error_at(path.span(), m))?;
    if frame_count > 1 && !pattern.has_placeholder() {
        return Err(scene.error_at(
            path.span(),
            "the output path has no `#` (or `%04d`) frame number, so every frame would overwrite one file",
        ));
    }
    Ok(pattern)
}

/// `path` with `.` and `a/..` components removed, without touching the file system
/// (`scenes/../out/f.exr` -> `out/f.exr`; a leading `..` stays).
pub fn normalised(path: &std::path::Path) -> PathBuf {
    use std::path::Component;
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => match out.components().next_back() {
                Some(Component::Normal(_)) => {
                    out.pop();
                }
                Some(Component::RootDir) => {}
                _ => out.push(".."),
            },
            c => out.push(c),
        }
    }
    if out.as_os_str().is_empty() {
        out.push(".");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_normalised_lexically() {
        let n = |p: &str| normalised(std::path::Path::new(p)).display().to_string();
        assert_eq!(n("scenes/../out/f.####.exr"), "out/f.####.exr");
        assert_eq!(n("./a/./b/../c"), "a/c");
        assert_eq!(n("../x/../../y"), "../../y");
        assert_eq!(n("/a/../../b"), "/b");
        assert_eq!(n("a/.."), ".");
    }
}
