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

/// Subcommand names, for telling `volbatch scene.toml` from `volbatch render ...`.
const SUBCOMMANDS: &[&str] = &["render", "png", "help"];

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

/// Runs a parsed command.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Render(args) => render(args),
        Command::Png {
            inputs,
            output,
            exposure,
        } => {
            let inputs: Vec<&std::path::Path> = inputs.iter().map(PathBuf::as_path).collect();
            crate::preview::contact_sheet(&inputs, &output, exposure, 4)
        }
    }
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
