//! Running a render job: the frames of one farm task (after `--frames`, `--shard`/`--chunk`)
//! from a [`Plan`] to EXR files, a manifest and progress events.
//!
//! In: the plan (taken by value: for a time-varying source its volume is moved into the
//! job's volume cache, so each file is in memory once) and [`JobOptions`]. Out: a
//! [`JobReport`]; the caller turns failures and interruptions into exit codes.
//!
//! - `--resume`: frames whose EXR is complete (see `farm::frame_is_complete`) are skipped.
//! - Frames go in batches of `frames_in_flight` (rayon across the batch, tiles within each
//!   frame); small frames get several in flight, large ones one. A batch needs at most one
//!   volume per frame in it; files no frame of the batch needs are dropped before the next
//!   file is read, so at most `frames_in_flight` volumes are held (one for a static source).
//! - Signals: the first SIGINT/SIGTERM lets the frames in flight finish and stops the job
//!   (exit 128 + signal); a second abandons them at once -- after any frame being written has
//!   been renamed into place, so no partial or temporary file is left (frames are written to a
//!   temporary name and renamed, [`crate::output`]).
//! - A frame that fails (panic, write error, unreadable volume file) is reported and the
//!   others still render.

pub mod farm;
pub mod progress;

use crate::error::{Error, Result};
use crate::job::farm::{frame_is_complete, Split};
use crate::job::progress::{Progress, ProgressMode};
use crate::output::manifest::{exr_pixels_hash, file_hash, film_pixels_hash, FrameEntry, Manifest};
use crate::output::Encoded;
use crate::plan::{load_file, Plan};
use crate::render::Renderer;
use crate::volume::procedural::Procedural;
use crate::volume::VolumeSource;
use rayon::prelude::*;
use serde_json::json;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Frames of at most this many pixels are rendered several at a time.
pub const SMALL_FRAME_PIXELS: u64 = 256 * 256;
/// Volumes of a time-varying source held at once are kept under this many bytes.
pub const VOLUME_MEMORY_BUDGET: usize = 4 << 30;

/// What to do with the plan.
#[derive(Clone, Debug, Default)]
pub struct JobOptions {
    /// This task's frames, in order.
    pub frames: Vec<i64>,
    pub resume: bool,
    pub progress: ProgressMode,
    /// Frames rendered at once; 0 chooses (several for small frames, else 1).
    pub frames_in_flight: usize,
    pub split: Option<Split>,
    /// The command line, for the manifest.
    pub command: Vec<String>,
    pub write_manifest: bool,
}

/// What a job did.
#[derive(Clone, Debug)]
pub struct JobReport {
    /// One entry per frame of the job, in the job's order.
    pub entries: Vec<FrameEntry>,
    /// Set when a signal stopped the job early.
    pub interrupted: Option<u8>,
    pub seconds: f64,
    pub manifest: Option<PathBuf>,
    /// The job's command line with `--resume`, for the hint that finishes it.
    pub resume_command: String,
}

impl JobReport {
    pub fn count(&self, status: &str) -> usize {
        self.entries.iter().filter(|e| e.status == status).count()
    }

    pub fn failed(&self) -> Vec<&FrameEntry> {
        self.entries
            .iter()
            .filter(|e| e.status == "failed")
            .collect()
    }

    /// Ok when every frame is done; else the error whose kind gives the exit code.
    pub fn into_result(self) -> Result<JobReport> {
        let failed = self.failed();
        let list: Vec<String> = failed
            .iter()
            .map(|e| format!("{} ({})", e.frame, e.error.as_deref().unwrap_or("?")))
            .collect();
        let (rendered, skipped) = (self.count("rendered"), self.count("skipped"));
        if let Some(signal) = self.interrupted {
            let mut done = format!(
                "{} of {} frames done ({rendered} rendered, {skipped} already complete); to \
                 finish, run: {}",
                rendered + skipped,
                self.entries.len(),
                self.resume_command
            );
            if !list.is_empty() {
                done += &format!("; failed frames: {}", list.join(", "));
            }
            return Err(interrupted(signal, &done));
        }
        if !list.is_empty() {
            let others = match (rendered, skipped) {
                (0, 0) => "no frame was rendered".to_string(),
                (r, 0) => format!("{r} rendered"),
                (0, k) => format!("none rendered, {k} already complete"),
                (r, k) => format!("{r} rendered, {k} already complete"),
            };
            return Err(Error {
                kind: crate::ErrorKind::Output,
                message: format!(
                    "{} of {} frames failed ({others}): {}; to render the failed frames, run: {}",
                    list.len(),
                    self.entries.len(),
                    list.join(", "),
                    self.resume_command
                ),
            });
        }
        Ok(self)
    }
}

/// 0 while running, else the signal that asked the job to stop.
static STOP: AtomicU8 = AtomicU8::new(0);
/// Held while a frame file is written, so abandoning waits for the rename.
static WRITE_LOCK: Mutex<()> = Mutex::new(());

/// `SIGINT`, `SIGTERM` or `a signal`.
pub fn signal_name(signal: u8) -> &'static str {
    match signal as i32 {
        signal_hook::consts::SIGINT => "SIGINT",
        signal_hook::consts::SIGTERM => "SIGTERM",
        _ => "a signal",
    }
}

/// Asks a running job to stop after the frames in flight (what the first signal does).
pub fn request_stop(signal: u8) {
    STOP.store(signal.max(1), Ordering::SeqCst);
}

/// The signal that asked the job to stop, if one has.
pub fn stop_requested() -> Option<u8> {
    match STOP.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// Runs `write` (the writing of a frame file) so that a second signal, which abandons
/// the job, waits until the file is renamed into place.
pub fn while_writing<T>(write: impl FnOnce() -> T) -> T {
    let _writing = WRITE_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    write()
}

/// The error of a job that `signal` stopped, saying what it did (`done`).
pub fn interrupted(signal: u8, done: &str) -> Error {
    Error {
        kind: crate::ErrorKind::Interrupted { signal },
        message: format!("interrupted by {}: {done}", signal_name(signal)),
    }
}

/// Installs the SIGINT/SIGTERM handling described in the module docs (once per process).
pub fn install_signal_handlers() -> Result<()> {
    static INSTALLED: std::sync::OnceLock<()> = std::sync::OnceLock::new();
    if INSTALLED.get().is_some() {
        return Ok(());
    }
    use signal_hook::consts::{SIGINT, SIGTERM};
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM])
        .map_err(|e| Error::usage(format!("cannot install signal handlers: {e}")))?;
    std::thread::spawn(move || {
        for sig in signals.forever() {
            let sig = sig as u8;
            if stop_requested().is_none() {
                request_stop(sig);
                eprintln!(
                    "volbatch: {}: finishing the frame(s) in flight, then stopping (send it again to abandon them)",
                    signal_name(sig)
                );
            } else {
                let _writing = WRITE_LOCK.lock().unwrap_or_else(|e| e.into_inner());
                eprintln!(
                    "volbatch: {} again: abandoning the frame(s) in flight",
                    signal_name(sig)
                );
                std::process::exit(128 + sig as i32);
            }
        }
    });
    let _ = INSTALLED.set(());
    Ok(())
}

/// Frames in flight for `requested` (0 = choose) with the current rayon pool.
pub fn frames_in_flight(plan: &Plan, requested: usize) -> usize {
    if requested > 0 {
        return requested;
    }
    let pixels = plan.render.width as u64 * plan.render.height as u64;
    if pixels > SMALL_FRAME_PIXELS {
        return 1;
    }
    let mut k = rayon::current_num_threads().clamp(1, 8);
    if plan.animation.sequence.is_some() {
        let bytes = match &plan.volume {
            VolumeSource::Grid(v) => v.data.size_bytes().max(1),
            VolumeSource::Analytic { .. } => 1,
            VolumeSource::Sparse(v) => v.memory_bytes().max(1),
            VolumeSource::Paged(v) => v.memory_bytes().max(1),
        };
        k = k.min((VOLUME_MEMORY_BUDGET / bytes).max(1));
    }
    k
}

/// How single scattering lights `frame` (the job's first to render), light by light, for
/// the `job` event: null without a frame to render or single scattering with shadows, and
/// when the frame's volume is one of a sequence not loaded yet.
fn shadow_choices(plan: &Plan, frame: Option<i64>) -> serde_json::Value {
    let Some(f) = frame.filter(|_| plan.render.scattering.as_ref().is_some_and(|s| s.shadows))
    else {
        return serde_json::Value::Null;
    };
    if plan.animation.sequence.is_some() {
        return serde_json::Value::Null;
    }
    let choices = plan.renderer().shadow_choices(&plan.volume, &plan.frame(f));
    choices.iter().map(|c| c.to_json()).collect()
}

/// Renders the job's frames (see the module docs).
pub fn run_job(mut plan: Plan, opts: &JobOptions) -> Result<JobReport> {
    let start = Instant::now();
    // Every frame's parameters are checked before anything renders.
    for &f in &opts.frames {
        plan.check_frame(&plan.frame(f))
            .map_err(|m| Error::usage(format!("frame {f}: {m}")))?;
    }
    let format = plan.output.format().map_err(Error::usage)?;
    let in_flight = frames_in_flight(&plan, opts.frames_in_flight);
    let mut entries = frame_entries(&plan, &opts.frames);
    let stale = crate::job::farm::remove_stale_temps(&plan.output, &opts.frames);
    let todo = frames_to_render(&plan, &mut entries, opts.resume);
    if let Some(seq) = &plan.animation.sequence {
        let frames: Vec<i64> = todo.iter().map(|&i| entries[i].frame).collect();
        seq.check_frames(&frames)?;
    }
    // Every folder a frame goes to is made and written once before the first frame.
    let todo_paths: Vec<PathBuf> = todo
        .iter()
        .map(|&i| PathBuf::from(&entries[i].file))
        .collect();
    crate::job::farm::probe_output_dirs(&todo_paths)?;
    let progress = Progress::new(opts.progress, opts.frames.len());
    progress.job(json!({
        "frames": opts.frames.len(), "todo": todo.len(), "scene_hash": plan.scene_hash,
        "frames_in_flight": in_flight, "threads": rayon::current_num_threads(),
        "split": opts.split.map(|s| s.tag().trim_start_matches('.').to_string()),
        "warnings": plan.warnings,
        "shadows": shadow_choices(&plan, todo.first().map(|&i| entries[i].frame)),
    }));
    if let Some(first) = opts.frames.first() {
        progress.set_folder(crate::job::farm::folder_of(&plan.output.path(*first)));
    }
    if stale > 0 {
        progress.message(&format!(
            "removed {stale} temporary file(s) left by a killed run"
        ));
    }
    for e in entries.iter().filter(|e| e.status == "skipped") {
        progress.skipped(e.frame, &e.file);
    }
    let mut volumes = VolumeCache::new(&mut plan);
    let plan = &plan;
    let renderer = plan.renderer();
    let tiles = crate::render::tiles_per_frame(plan.render.width, plan.render.height);
    progress.track_tiles(tiles * todo.len() as u64, renderer.tiles_done());
    let mut interrupted = None;
    for batch in todo.chunks(in_flight) {
        if let Some(sig) = stop_requested() {
            interrupted = Some(sig);
            break;
        }
        let work = volumes.load_batch(plan, batch, &entries);
        let one = |(i, volume): &(
            usize,
            std::result::Result<Option<Arc<VolumeSource>>, String>,
        )| {
            let frame = entries[*i].frame;
            let outcome = volume.clone().and_then(|v| {
                let volume = v.as_deref().unwrap_or(&plan.volume);
                render_one(
                    plan,
                    &renderer,
                    frame,
                    volume,
                    &progress,
                    opts.write_manifest,
                    format,
                )
            });
            (*i, outcome)
        };
        let results: Vec<(usize, std::result::Result<Rendered, String>)> = if work.len() == 1 {
            work.iter().map(one).collect()
        } else {
            work.par_iter().map(one).collect()
        };
        for (i, outcome) in results {
            record(&mut entries[i], outcome, &progress);
        }
    }
    if interrupted.is_none() && entries.iter().any(|e| e.status == "not-rendered") {
        interrupted = stop_requested();
    }
    drop(volumes);
    let seconds = start.elapsed().as_secs_f64();
    let manifest_path = opts.write_manifest.then(|| {
        let split = opts.split.map_or(String::new(), |s| s.tag());
        // A pattern without a frame number already carries the brick's tag.
        let brick = (plan.render.brick)
            .filter(|_| plan.output.has_placeholder())
            .map_or(String::new(), |b| b.tag());
        plan.output.manifest_path(&format!("{split}{brick}"))
    });
    let summary = summary(&entries, seconds, interrupted, manifest_path.as_deref());
    if let Some(path) = &manifest_path {
        let manifest = manifest(plan, opts, in_flight, &entries, &summary);
        if let Err(e) = manifest.write(path) {
            progress.message(&format!("volbatch: {e}"));
        }
    }
    progress.summary(summary);
    Ok(JobReport {
        entries,
        interrupted,
        seconds,
        manifest: manifest_path,
        resume_command: resume_command(&opts.command),
    })
}

/// The job's command line with `--resume` (added when missing), quoted for a shell: the
/// command that finishes an interrupted job or renders its failed frames.
fn resume_command(command: &[String]) -> String {
    let mut words: Vec<String> = command.to_vec();
    if words.is_empty() {
        words.push("volbatch".into());
    }
    if !words.iter().any(|w| w == "--resume") {
        words.push("--resume".into());
    }
    words
        .iter()
        .map(|w| {
            let plain = !w.is_empty()
                && w.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%#".contains(c));
            if plain {
                w.clone()
            } else {
                format!("'{}'", w.replace('\'', "'\\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// One not-yet-rendered entry per frame of the job, with its file and volume file.
fn frame_entries(plan: &Plan, frames: &[i64]) -> Vec<FrameEntry> {
    frames
        .iter()
        .map(|&f| FrameEntry {
            frame: f,
            file: plan.output.path(f).display().to_string(),
            status: "not-rendered",
            seconds: None,
            file_sha256: None,
            pixels_sha256: None,
            volume: plan.frame(f).volume_file.map(|p| p.display().to_string()),
            error: None,
        })
        .collect()
}

/// The entries to render, by index; with `resume`, the frames whose EXR is complete are
/// marked skipped (with their hashes) instead.
fn frames_to_render(plan: &Plan, entries: &mut [FrameEntry], resume: bool) -> Vec<usize> {
    let mut todo = Vec::new();
    for (i, e) in entries.iter_mut().enumerate() {
        let path = PathBuf::from(&e.file);
        let size = (plan.render.width, plan.render.height);
        if resume && frame_is_complete(&path, &plan.scene_hash, e.frame, size) {
            e.status = "skipped";
            e.file_sha256 = file_hash(&path).ok();
            e.pixels_sha256 = exr_pixels_hash(&path).ok();
        } else {
            todo.push(i);
        }
    }
    todo
}

/// The volumes a job holds: for a time-varying source, the files of the frames in flight
/// (a static source is used from the plan directly).
struct VolumeCache {
    held: Vec<(PathBuf, Arc<VolumeSource>)>,
    /// The grid spacing every file of a sequence must have (the first file's).
    spacing: f64,
}

impl VolumeCache {
    /// Takes a time-varying plan's first volume out of the plan into the cache, so that each
    /// file is in memory once.
    fn new(plan: &mut Plan) -> VolumeCache {
        let mut held = Vec::new();
        let spacing = plan.volume.geometry().min_spacing();
        if plan.animation.sequence.is_some() {
            let placeholder = VolumeSource::Analytic {
                field: Procedural::Constant { value: 0.0 },
                geometry: plan.volume.geometry().clone(),
            };
            let first = std::mem::replace(&mut plan.volume, placeholder);
            if let Some(file) = plan.volume_file.clone() {
                held.push((file, Arc::new(first)));
            }
        }
        VolumeCache { held, spacing }
    }

    /// The volume of each frame of `batch` (None: the plan's), loading the files the batch
    /// needs after dropping those it does not; a file that cannot be loaded fails its frames.
    #[allow(clippy::type_complexity)]
    fn load_batch(
        &mut self,
        plan: &Plan,
        batch: &[usize],
        entries: &[FrameEntry],
    ) -> Vec<(
        usize,
        std::result::Result<Option<Arc<VolumeSource>>, String>,
    )> {
        let files: Vec<Option<PathBuf>> = batch
            .iter()
            .map(|&i| entries[i].volume.as_ref().map(PathBuf::from))
            .collect();
        self.held
            .retain(|(p, _)| files.iter().any(|f| f.as_ref() == Some(p)));
        let mut load_errors: Vec<(PathBuf, String)> = Vec::new();
        for file in files.iter().flatten() {
            if self.held.iter().any(|(p, _)| p == file)
                || load_errors.iter().any(|(p, _)| p == file)
            {
                continue;
            }
            match load_file(file, &plan.array_select) {
                Ok(v) if v.geometry.min_spacing() != self.spacing => load_errors.push((
                    file.clone(),
                    format!(
                        "{}: grid spacing {} differs from {} of the sequence's first file; all files of a sequence need the same spacing",
                        file.display(),
                        v.geometry.min_spacing(),
                        self.spacing
                    ),
                )),
                Ok(v) => self.held.push((file.clone(), Arc::new(VolumeSource::Grid(v)))),
                Err(e) => load_errors.push((file.clone(), e.message)),
            }
        }
        batch
            .iter()
            .zip(&files)
            .map(|(&i, file)| {
                let Some(f) = file else {
                    return (i, Ok(None));
                };
                let volume = match self.held.iter().find(|(p, _)| p == f) {
                    Some((_, v)) => Ok(Some(v.clone())),
                    None => Err(load_errors
                        .iter()
                        .find(|(p, _)| p == f)
                        .map_or_else(|| "volume not loaded".into(), |e| e.1.clone())),
                };
                (i, volume)
            })
            .collect()
    }
}

/// Records a frame's outcome in its entry and reports it.
fn record(e: &mut FrameEntry, outcome: std::result::Result<Rendered, String>, progress: &Progress) {
    match outcome {
        Ok(r) => {
            e.status = "rendered";
            e.seconds = Some(r.seconds);
            e.file_sha256 = r.file_sha256;
            e.pixels_sha256 = r.pixels_sha256;
            progress.finished(
                e.frame,
                &e.file,
                r.seconds,
                Some(r.samples),
                r.error_estimate,
            );
        }
        Err(m) => {
            e.status = "failed";
            progress.failed(e.frame, &m);
            e.error = Some(m);
        }
    }
}

/// The job's summary (the last progress event and the manifest's `summary`).
fn summary(
    entries: &[FrameEntry],
    seconds: f64,
    interrupted: Option<u8>,
    manifest: Option<&std::path::Path>,
) -> serde_json::Value {
    let count = |s: &str| entries.iter().filter(|e| e.status == s).count();
    let failed: Vec<i64> = entries
        .iter()
        .filter(|e| e.status == "failed")
        .map(|e| e.frame)
        .collect();
    json!({
        "rendered": count("rendered"), "skipped": count("skipped"), "failed": failed,
        "not_rendered": count("not-rendered"), "seconds": seconds,
        "interrupted": interrupted.map(signal_name),
        "manifest": manifest.map(|p| p.display().to_string()),
        "peak_rss_bytes": crate::memory::peak_rss(),
    })
}

/// The job's manifest.
fn manifest(
    plan: &Plan,
    opts: &JobOptions,
    in_flight: usize,
    entries: &[FrameEntry],
    summary: &serde_json::Value,
) -> Manifest {
    let settings = &plan.render.settings;
    Manifest {
        volbatch: env!("CARGO_PKG_VERSION"),
        scene: plan.scene_path.display().to_string(),
        scene_hash: plan.scene_hash.clone(),
        finished_unix: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
        command: opts.command.clone(),
        settings: json!({
            "width": plan.render.width, "height": plan.render.height,
            "step": plan.animation.step,
            "integrator": settings.integrator.name(),
            "interpolation": format!("{:?}", settings.interpolation).to_lowercase(),
            "early_termination": settings.early_termination,
            "threads": rayon::current_num_threads(), "frames_in_flight": in_flight,
            "tracks": plan.animation.tracks.iter().map(|t| t.target.name()).collect::<Vec<_>>(),
            "camera_motion": plan.animation.camera.motion.table(),
        }),
        split: opts
            .split
            .map(|s| s.tag().trim_start_matches('.').to_string()),
        frames: entries.to_vec(),
        summary: summary.clone(),
    }
}

struct Rendered {
    seconds: f64,
    /// Segments the rays asked for (`render::nominal_samples`, counted while tracing).
    samples: u64,
    /// The integrator's largest per-pixel error estimate, when it makes one.
    error_estimate: Option<f64>,
    /// The manifest's hashes (None without a manifest: nothing else reads them).
    file_sha256: Option<String>,
    pixels_sha256: Option<String>,
}

fn render_one(
    plan: &Plan,
    renderer: &Renderer,
    frame: i64,
    volume: &VolumeSource,
    progress: &Progress,
    hashes: bool,
    format: crate::output::FrameFormat,
) -> std::result::Result<Rendered, String> {
    progress.started(frame);
    // A split frame's brick must fit this frame's volume (a sequence's may differ).
    renderer.part_bounds(volume)?;
    let start = Instant::now();
    let params = plan.frame(frame);
    let (film, samples) = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        renderer.render_counted(volume, &params)
    }))
    .map_err(|p| {
        let what = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        format!("the renderer panicked: {what}")
    })?;
    if let VolumeSource::Paged(v) = volume {
        if let Some(why) = v.failure() {
            return Err(why.to_string());
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    let error_estimate = film.error_aov.then(|| {
        film.pixels
            .iter()
            .map(|p| p.error as f64)
            .fold(0.0, f64::max)
    });
    let path = plan.output.path(frame);
    let mut meta = plan.frame_meta(frame, params.step, seconds);
    if let Some(brick) = renderer.spec.brick {
        let settings = &renderer.spec.settings;
        meta.part = Some(crate::output::PartMeta {
            brick,
            mode: crate::render::brick::PartMode::of(settings.blend),
            background: settings.background.to_array(),
            entry: renderer.entry_depths(volume, &params),
        });
    }
    let pixels_sha256 = hashes.then(|| film_pixels_hash(&film));
    let encoded = Encoded::new(&film, &meta, format)
        .map_err(|m| format!("{}: cannot encode: {m}", path.display()))?;
    drop(film);
    while_writing(|| encoded.write(&path)).map_err(|e| e.message)?;
    Ok(Rendered {
        seconds,
        samples,
        error_estimate,
        // A device or FIFO written in place cannot be read back (and holds no file).
        file_sha256: (hashes && path.is_file())
            .then(|| file_hash(&path).ok())
            .flatten(),
        pixels_sha256,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(statuses: &[&'static str], interrupted: Option<u8>) -> JobReport {
        let entries = statuses
            .iter()
            .enumerate()
            .map(|(i, &status)| FrameEntry {
                frame: i as i64,
                file: format!("out/f.{i:04}.exr"),
                status,
                seconds: None,
                file_sha256: None,
                pixels_sha256: None,
                volume: None,
                error: (status == "failed").then(|| "disk full".to_string()),
            })
            .collect();
        JobReport {
            entries,
            interrupted,
            seconds: 1.0,
            manifest: None,
            resume_command: resume_command(&[
                "volbatch".into(),
                "s.toml".into(),
                "--frames".into(),
                "0-3".into(),
                "-o".into(),
                "my out/f.####.exr".into(),
            ]),
        }
    }

    /// What failed and what was rendered, as it is; the hint repeats the job's arguments.
    #[test]
    fn failures_say_truthfully_what_was_rendered() {
        let hint = "run: volbatch s.toml --frames 0-3 -o 'my out/f.####.exr' --resume";
        let error = |statuses: &[&'static str], interrupted| {
            report(statuses, interrupted).into_result().unwrap_err()
        };
        let starts = |e: &Error, want: &str| assert!(e.message.starts_with(want), "{}", e.message);
        let e = error(&["failed", "failed"], None);
        starts(
            &e,
            "2 of 2 frames failed (no frame was rendered): 0 (disk full), 1 (disk full)",
        );
        assert!(e.message.ends_with(hint), "{}", e.message);
        let e = error(&["rendered", "failed", "skipped"], None);
        starts(&e, "1 of 3 frames failed (1 rendered, 1 already complete)");
        let e = error(&["rendered", "not-rendered", "not-rendered"], Some(2));
        starts(
            &e,
            "interrupted by SIGINT: 1 of 3 frames done (1 rendered, 0 already complete)",
        );
        assert!(e.message.ends_with(hint), "{}", e.message);
        assert_eq!(e.kind.exit_code(), 130);
    }
}
