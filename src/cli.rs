//! The command line: clap definitions and the dispatch from validated arguments to the
//! library. `volbatch scene.toml` is short for `volbatch render scene.toml`.

use crate::error::{Error, Result};
use crate::farm::parse_frames;
use crate::plan::{output_pattern, Plan};
use crate::scene::Scene;
use clap::{Parser, Subcommand};
use std::ffi::OsString;
use std::path::PathBuf;
use toml::Spanned;

#[derive(Debug, Parser)]
#[command(
    name = "volbatch",
    version,
    about = "Batch volume renderer: scene.toml -> EXR frames"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Render the frames of a scene to EXR.
    Render(RenderArgs),
    /// Compare two images: mean abs, RMS, max abs, PSNR, SSIM and the share of pixels over
    /// the threshold; exit 0 ok, 1 warn, 2 fail, 3 size mismatch, 4 file error (as OIIO idiff).
    Diff(DiffArgs),
    /// Write EXR frames side by side as one sRGB PNG (for looking at frames and figures).
    Png {
        /// EXR files, placed left to right.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// The PNG to write.
        #[arg(long, short)]
        output: PathBuf,
        /// Exposure in stops (the image is scaled by 2^exposure).
        #[arg(long, default_value_t = 0.0)]
        exposure: f32,
    },
}

#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// The scene file (TOML).
    pub scene: PathBuf,
    /// Frames to render instead of the scene's, e.g. `0-9`, `1-100x5`, `1,5,10-20`.
    #[arg(long)]
    pub frames: Option<String>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output path pattern instead of the scene's (`#` runs are the frame number).
    #[arg(long)]
    pub output: Option<String>,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `volbatch diff A.exr B.exr ...` (see [`crate::diff`] for the metrics and the decision).
#[derive(Debug, clap::Args)]
pub struct DiffArgs {
    pub a: PathBuf,
    pub b: PathBuf,
    /// The figure --fail and --warn apply to.
    #[arg(long, value_enum, default_value_t = crate::diff::Metric::Max)]
    pub metric: crate::diff::Metric,
    /// Failure threshold (max: per-pixel channel difference; rmse: RMS; psnr/ssim: minimum).
    #[arg(long)]
    pub fail: Option<f64>,
    /// With --metric max: the percentage of pixels allowed over --fail (or --warn).
    #[arg(long, default_value_t = 0.0)]
    pub fail_percent: f64,
    /// Warning threshold, in the same metric.
    #[arg(long)]
    pub warn: Option<f64>,
    /// Leave out this many pixels at each image edge.
    #[arg(long, default_value_t = 0)]
    pub mask_border: usize,
    /// Write |A - B| per channel to this EXR.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Subcommand names, for telling `volbatch scene.toml` from `volbatch render ...`.
const SUBCOMMANDS: &[&str] = &["render", "diff", "png", "help"];

/// Inserts the implicit `render` when the first argument is a scene file.
pub fn with_implicit_render(mut args: Vec<OsString>) -> Vec<OsString> {
    let first_positional = args
        .iter()
        .skip(1)
        .filter_map(|a| a.to_str())
        .find(|a| !a.starts_with('-'));
    let help_or_version = args
        .iter()
        .skip(1)
        .any(|a| ["-h", "--help", "-V", "--version"].contains(&a.to_str().unwrap_or("")));
    if let Some(first) = first_positional {
        if !SUBCOMMANDS.contains(&first) && !help_or_version {
            args.insert(1, "render".into());
        }
    }
    args
}

/// Runs a parsed command; `Ok` carries the process exit code (non-zero only for `diff`'s
/// warn / fail / size-mismatch / file-error outcomes).
pub fn run(cli: Cli) -> Result<u8> {
    match cli.command {
        Command::Render(args) => render(args).map(|()| 0),
        Command::Diff(args) => Ok(diff(args)),
        Command::Png {
            inputs,
            output,
            exposure,
        } => {
            let inputs: Vec<&std::path::Path> = inputs.iter().map(PathBuf::as_path).collect();
            crate::preview::contact_sheet(&inputs, &output, exposure, 4).map(|()| 0)
        }
    }
}

/// `volbatch diff`: prints the report and returns the exit code (0..4, as OIIO idiff).
fn diff(args: DiffArgs) -> u8 {
    use crate::diff::{compare, exceeds, Metric, Planes, Verdict};
    let read = |p: &std::path::Path| crate::output::read_exr(p).map(|i| Planes::from_exr(&i));
    let (a, b) = match (read(&args.a), read(&args.b)) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => {
            eprintln!("volbatch: error: {}", e.message);
            return 4;
        }
    };
    // The per-pixel threshold counted in the report.
    let threshold = match args.metric {
        Metric::Max => args.fail.or(args.warn).unwrap_or(0.0),
        _ => 0.0,
    };
    let stats = match compare(&a, &b, args.mask_border, threshold) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("volbatch: error: {}: {e}", args.a.display());
            return if matches!(e, crate::diff::DiffError::SizeMismatch { .. }) { 3 } else { 4 };
        }
    };
    if let Some(out) = &args.out {
        let written = crate::diff::abs_difference(&a, &b)
            .map_err(|e| crate::Error::usage(e.to_string()))
            .and_then(|d| crate::diff::write_planes(out, &d));
        if let Err(e) = written {
            eprintln!("volbatch: error: {}", e.message);
            return 4;
        }
    }
    let over = |t: Option<f64>| {
        t.is_some_and(|t| {
            let s = if args.metric == Metric::Max {
                compare(&a, &b, args.mask_border, t).unwrap_or_else(|_| stats.clone())
            } else {
                stats.clone()
            };
            exceeds(&s, args.metric, t, args.fail_percent)
        })
    };
    let verdict = if over(args.fail) {
        Verdict::Fail
    } else if over(args.warn) {
        Verdict::Warn
    } else {
        Verdict::Ok
    };
    println!("{} vs {}", args.a.display(), args.b.display());
    println!("{}", crate::diff::report(&stats));
    println!(
        "{}",
        match verdict {
            Verdict::Ok => "PASS",
            Verdict::Warn => "WARNING",
            Verdict::Fail => "FAILURE",
        }
    );
    verdict.exit_code()
}

fn render(args: RenderArgs) -> Result<()> {
    let scene = Scene::load(&args.scene)?;
    let mut plan = Plan::new(&scene)?;
    let frames = match &args.frames {
        Some(f) => parse_frames(f).map_err(|m| Error::usage(format!("--frames: {m}")))?,
        None => plan.frames.clone(),
    };
    if let Some(pattern) = &args.output {
        // Relative to the current directory, as a path given on the command line is.
        let cwd_scene = Scene {
            path: PathBuf::from("./scene"),
            ..scene.clone()
        };
        plan.output = output_pattern(
            &cwd_scene,
            &Spanned::new(0..0, pattern.clone()),
            frames.len(),
        )
        .map_err(|e| {
            Error::usage(format!(
                "--output: {}",
                e.message.trim_start_matches("./scene: ")
            ))
        })?;
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .map_err(|e| Error::usage(format!("--threads: {e}")))?;
    pool.install(|| crate::job::render_sequence(&plan, &frames, args.quiet))
        .map(|_| ())
}
