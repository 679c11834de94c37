//! The command line: clap definitions and the dispatch from validated arguments to the
//! library. `volbatch scene.toml` is short for `volbatch render scene.toml`.

use crate::anim::frames::parse_frames;
use crate::error::{Error, Result};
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
    /// Print the SHA-256 of each EXR frame's pixels (R, G, B, A, Z as f32), to check that
    /// frames from different machines or runs are bit-identical.
    PixelHash {
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
    /// Compare two images: mean abs, RMS, max abs, PSNR, SSIM and the share of pixels over
    /// the threshold; exit 0 ok, 1 warn, 2 fail, 3 size mismatch, 4 file error (as OIIO idiff).
    Diff(DiffArgs),
    /// Error against run time per integrator: a ladder of steps, timed, against the
    /// reference integrator (multiple scattering: a ladder of paths per pixel against many
    /// more); prints a table and writes converge.csv (plotted by scripts/plot_converge.py
    /// CSV PNG).
    Converge(ConvergeArgs),
    /// Write EXR frames as one sRGB PNG, in a grid (for looking at frames and figures).
    Png {
        /// EXR files, placed left to right, row by row.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// The PNG to write.
        #[arg(long, short)]
        output: PathBuf,
        /// Exposure in stops (the image is scaled by 2^exposure).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        exposure: f32,
        /// Frames per row (0: all in one row).
        #[arg(long, default_value_t = 8)]
        columns: usize,
        /// Draw each frame's number (its `volbatch/frame` header) in its top-left corner.
        #[arg(long)]
        labels: bool,
    },
    /// Describe a file: a VTK file's geometry and arrays (range, histogram, percentiles,
    /// sum), a .vdb file's grids, or a frame (.exr or .png: size, channels, header
    /// attributes).
    Info {
        file: PathBuf,
        /// No effect: .vdb files are always validated and read by OpenVDB in a child process
        /// (docs/vdb.md); kept so that old command lines work.
        #[arg(long, hide = true)]
        isolate: bool,
    },
    /// Convert a volume: IN (.vtk, .vti or .vdb) -> OUT (.vdb float grid, or .vti).
    Convert(ConvertArgs),
    /// Combine the parts of a split frame (`render --bricks N --brick I`) in depth order
    /// along each ray into the frame (docs/farm.md).
    Composite {
        /// Every part of one frame (`out/f.0001.brick-*-of-8.exr`), in any order.
        #[arg(required = true)]
        parts: Vec<PathBuf>,
        /// The frame to write (.exr, or .png for 8-bit sRGB).
        #[arg(long, short)]
        output: PathBuf,
    },
    /// Time a fixed set of generated scenes (and VTK's fixed-point mapper with --vtk);
    /// prints the table of docs/performance.md.
    Bench(BenchArgs),
    /// Internal: the child process that reads a .vdb file with OpenVDB and writes the
    /// result to stdout in volbatch's pipe format (docs/vdb.md).
    #[command(name = "__vdb-load", hide = true)]
    VdbLoad {
        file: PathBuf,
        #[arg(long)]
        grid: Option<String>,
        #[arg(long)]
        list: bool,
    },
}

/// `volbatch bench [--quick] [--vtk]` (see [`crate::tools::bench`], docs/performance.md).
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Only the 256^3, step 0.5, 2-thread scenes (plus the feature rows and the ceiling).
    #[arg(long)]
    pub quick: bool,
    /// Also time VTK's vtkFixedPointVolumeRayCastMapper (scripts/bench_vtk.py) on the same scenes.
    #[arg(long)]
    pub vtk: bool,
    /// Also time multiple scattering against Mitsuba 3 (scripts/mitsuba_render.py) at equal
    /// error (run from the repository root).
    #[arg(long)]
    pub mitsuba: bool,
    /// Also time frames against volume size, 128^3 to 1024^3 (about 10 minutes and 5 GiB
    /// here).
    #[arg(long)]
    pub scaling: bool,
    /// Also render volumes twice the memory limit by bricks against memory, 512^3 and 1024^3,
    /// timing the first frame from raw and zlib .vti files and a .vdb (about 12 minutes and
    /// 13 GiB of disk here), then a grid larger than the machine's memory (2048^3 here: 32
    /// GiB of disk).
    #[arg(long)]
    pub beyond_memory: bool,
    /// Timed renders per scene; the median is reported (one more, first, render is excluded).
    #[arg(long, default_value_t = 5)]
    pub runs: usize,
    /// Directory for the generated scene files and bench.md.
    #[arg(long, default_value = "out/bench")]
    pub out: PathBuf,
    /// Only the rows whose name contains this text (e.g. "layout", "256^3 dense").
    #[arg(long)]
    pub only: Option<String>,
}

/// `volbatch convert IN OUT`.
#[derive(Debug, clap::Args)]
pub struct ConvertArgs {
    pub input: PathBuf,
    pub output: PathBuf,
    /// The VTK array, or the .vdb grid, to read (default: the active scalars; `density`,
    /// else the first float grid).
    #[arg(long, alias = "grid")]
    pub array: Option<String>,
    /// The component of a multi-component array: an index (0, 1, ...) or `magnitude`
    /// (required for such an array: convert writes one scalar).
    #[arg(long)]
    pub component: Option<String>,
    /// Name of the grid (.vdb) or array (.vti) written (default: `density` for .vdb, the
    /// array's own name for .vti).
    #[arg(long)]
    pub name: Option<String>,
    /// .vdb output: voxels within this of 0 become inactive background, and constant
    /// regions within it become tiles (0 keeps every value but exact zeros).
    #[arg(long, default_value_t = 0.0)]
    pub tolerance: f32,
    /// No effect (see `info --isolate`); kept so that old command lines work.
    #[arg(long, hide = true)]
    pub isolate: bool,
    /// .vti output: `zlib` (smaller), or `none`: values stored as they are, which a render
    /// reads by bricks when the volume exceeds the memory limit.
    #[arg(long, value_enum, default_value_t = crate::volume::vtk::Compression::Zlib)]
    pub compression: crate::volume::vtk::Compression,
}

#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// The scene file (TOML).
    pub scene: PathBuf,
    /// Frames to render instead of the scene's: `1-100`, `1-100x5`, `1,5,10-20`, `0-99:2`.
    #[arg(long)]
    pub frames: Option<String>,
    /// Render the frames at positions p (in the frame list) with p mod N == I: `I/N`, or
    /// `slurm` for SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT.
    #[arg(long, value_name = "I/N", conflicts_with = "chunk")]
    pub shard: Option<String>,
    /// Render the I-th of N contiguous runs of the frame list: `I/N`, or `slurm`.
    #[arg(long, value_name = "I/N")]
    pub chunk: Option<String>,
    /// Skip frames whose EXR exists and is complete (header scene hash and frame match).
    #[arg(long)]
    pub resume: bool,
    /// Print each frame's evaluated camera and parameters as JSON lines; render nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// The memory the job may take: bytes, or with K, M, G or T (e.g. `8G`). Default: what
    /// the machine or the cgroup leaves (or VOLBATCH_MEMORY_LIMIT). A volume file larger
    /// than half of it whose values are stored uncompressed is read by bricks on demand.
    #[arg(long, value_name = "SIZE")]
    pub memory_limit: Option<String>,
    /// Frames rendered at once (default 0: several when frames are small, else 1).
    #[arg(long, default_value_t = 0)]
    pub frames_in_flight: usize,
    /// Output path pattern instead of the scene's (`#` runs are the frame number); `.exr`
    /// or `.png` (8-bit sRGB).
    #[arg(long, short)]
    pub output: Option<String>,
    /// Scale the scene's image size by this factor (e.g. 0.25 for a quick look).
    #[arg(long, conflicts_with = "resolution")]
    pub scale: Option<f64>,
    /// Render at this image size instead of the scene's: `WxH`, e.g. `320x240`.
    #[arg(long, value_name = "WxH")]
    pub resolution: Option<String>,
    /// Frame the volume: as `[camera] fit = true` (ParaView's reset camera).
    #[arg(long)]
    pub fit: bool,
    /// Treat the planner's warnings as errors (exit 2).
    #[arg(long)]
    pub strict: bool,
    /// Progress output: a bar on a terminal, JSON lines on stdout otherwise (auto).
    #[arg(long, value_enum, default_value_t = crate::job::progress::ProgressMode::Auto)]
    pub progress: crate::job::progress::ProgressMode,
    /// Do not write the manifest JSON next to the frames.
    #[arg(long)]
    pub no_manifest: bool,
    /// Progressive preview: every 2^level-th pixel first (written at once), then refined
    /// where neighbours differ by more than --preview-threshold (docs/farm.md).
    #[arg(long)]
    pub preview: bool,
    /// --preview: the first pass traces every 2^level-th pixel.
    #[arg(long, default_value_t = 3)]
    pub preview_level: u32,
    /// --preview: largest neighbour RGBA difference interpolated instead of traced (0: exact).
    #[arg(long, default_value_t = 0.01)]
    pub preview_threshold: f32,
    /// --preview: also write each frame's first pass, the traced pixels only (1/2^level of
    /// the size), to this path pattern (.exr or .png).
    #[arg(long, requires = "preview")]
    pub preview_output: Option<String>,
    /// No progress output (same as --progress none).
    #[arg(long, short)]
    pub quiet: bool,
    /// Split each frame into N bricks of the volume and render only brick --brick's part
    /// of every ray, to the output name with `.brick-I-of-N.exr` (combined by `volbatch
    /// composite`; docs/farm.md).
    #[arg(long, value_name = "N", requires = "brick", conflicts_with = "preview")]
    pub bricks: Option<u32>,
    /// --bricks: the brick this process renders, 0 to N-1, or `slurm` for the job array's
    /// task (SLURM_ARRAY_TASK_ID).
    #[arg(long, value_name = "I", requires = "bricks")]
    pub brick: Option<String>,
}

/// `volbatch converge scene.toml [--frame N]` (see [`crate::tools::converge`], docs/accuracy.md).
#[derive(Debug, clap::Args)]
pub struct ConvergeArgs {
    pub scene: PathBuf,
    /// The frame to measure (default: the scene's first).
    #[arg(long)]
    pub frame: Option<i64>,
    /// Directory for converge.csv (default out/converge/<scene name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Fixed-step ladder in voxels, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "4,2,1,0.5,0.25,0.125")]
    pub steps: Vec<f64>,
    /// Tolerance ladder of the adaptive integrator, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "3e-2,1e-2,3e-3,1e-3,3e-4,1e-4"
    )]
    pub tolerances: Vec<f64>,
    /// Largest step of the adaptive integrator, in voxels.
    #[arg(long, default_value_t = 2.0)]
    pub adaptive_step: f64,
    /// Integrators to measure, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "riemann,exact,preintegrated,adaptive"
    )]
    pub integrators: Vec<String>,
    /// Timed runs per point; the median is reported.
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    /// Also render each step with VTK (scripts/vtk_render.py), when it can.
    #[arg(long)]
    pub vtk: bool,
    /// Multiple scattering: the ladder of paths per pixel, comma-separated (instead of the
    /// steps and integrators).
    #[arg(long, value_delimiter = ',', default_value = "4,16,64,256,1024")]
    pub spp: Vec<u32>,
    /// Multiple scattering: paths per pixel of the reference (default 16 times the most of
    /// --spp), rendered with the scene's seed + 1.
    #[arg(long)]
    pub reference_spp: Option<u32>,
}

/// `volbatch diff A.exr B.exr ...` (see [`crate::tools::diff`] for the metrics and the decision).
#[derive(Debug, clap::Args)]
pub struct DiffArgs {
    pub a: PathBuf,
    pub b: PathBuf,
    /// The figure --fail and --warn apply to.
    #[arg(long, value_enum, default_value_t = crate::tools::diff::Metric::Max)]
    pub metric: crate::tools::diff::Metric,
    /// Failure threshold (max: per-pixel channel difference, default 1e-3, a quarter of
    /// an 8-bit step; rmse: RMS; psnr/ssim: the minimum; without it only max fails).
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
    /// Apply every threshold of a tolerance file (`reference/<scene>/tolerance.toml`:
    /// max_abs with max_percent, rmse, ssim, mask_border) instead of --metric and --fail.
    #[arg(long, conflicts_with_all = ["metric", "fail", "warn", "fail_percent", "mask_border"])]
    pub tolerances: Option<PathBuf>,
}

/// Subcommand names, for telling `volbatch scene.toml` from `volbatch render ...`.
const SUBCOMMANDS: &[&str] = &[
    "render",
    "diff",
    "png",
    "pixel-hash",
    "info",
    "convert",
    "converge",
    "bench",
    "composite",
    "help",
    "__vdb-load",
];

/// Inserts the implicit `render` when the first argument is a scene file (a file that
/// exists, or a name ending in `.toml`); another word is an unknown subcommand, named with
/// the nearest one.
pub fn with_implicit_render(mut args: Vec<OsString>) -> Result<Vec<OsString>, String> {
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
            let scene = first.ends_with(".toml") || std::path::Path::new(first).exists();
            if !scene {
                return Err(unknown_subcommand(first));
            }
            args.insert(1, "render".into());
        }
    }
    Ok(args)
}

/// `unknown subcommand 'rendr' (did you mean 'render'?)`.
fn unknown_subcommand(word: &str) -> String {
    // Internal subcommands (`__vdb-load`) are never suggested.
    let public: Vec<&str> = SUBCOMMANDS
        .iter()
        .copied()
        .filter(|s| !s.starts_with("__"))
        .collect();
    let nearest = public
        .iter()
        .map(|s| (edit_distance(word, s), *s))
        .min()
        .filter(|(d, s)| *d <= 2.max(s.len() / 3));
    match nearest {
        Some((_, s)) => format!("unknown subcommand '{word}' (did you mean '{s}'?)"),
        None => format!(
            "unknown subcommand '{word}'; the subcommands are {}, and a scene file (a name \
             ending in .toml) is rendered",
            public.join(", ")
        ),
    }
}

/// Levenshtein distance.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let here = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != cb)).min(row[j] + 1).min(here + 1);
            prev = here;
        }
    }
    row[b.len()]
}

/// Runs a parsed command; `Ok` carries the process exit code (non-zero only for `diff`'s
/// warn / fail / size-mismatch / file-error outcomes).
pub fn run(cli: Cli) -> Result<u8> {
    crate::simd::check_env().map_err(Error::usage)?;
    crate::memory::check_env().map_err(Error::usage)?;
    // OpenVDB reads .vdb files in a child process (VOLBATCH_VDB_IN_PROCESS=1: in this one).
    crate::volume::vdb::use_child_reader();
    match cli.command {
        Command::Render(args) => render(args).map(|()| 0),
        Command::PixelHash { files } => {
            for f in &files {
                let hash = crate::output::manifest::exr_pixels_hash(f)?;
                out(&format!("{hash}  {}\n", f.display()))?;
            }
            Ok(0)
        }
        Command::Diff(args) => Ok(diff(args)),
        Command::Converge(args) => converge(args).map(|()| 0),
        Command::Png {
            inputs,
            output,
            exposure,
            columns,
            labels,
        } => {
            let inputs: Vec<&std::path::Path> = inputs.iter().map(PathBuf::as_path).collect();
            let sheet = crate::tools::png::Sheet {
                exposure,
                gap: 4,
                columns,
                labels,
            };
            crate::tools::png::contact_sheet(&inputs, &output, sheet).map(|()| 0)
        }
        Command::Info { file, isolate: _ } => {
            out(&crate::tools::info::describe(&file)?)?;
            Ok(0)
        }
        Command::Bench(args) => {
            let opts = crate::tools::bench::BenchOptions {
                quick: args.quick,
                vtk: args.vtk,
                mitsuba: args.mitsuba,
                scaling: args.scaling,
                beyond_memory: args.beyond_memory,
                runs: args.runs,
                out_dir: args.out,
                only: args.only,
            };
            out(&crate::tools::bench::run(&opts)?)?;
            Ok(0)
        }
        Command::Convert(args) => convert(&args).map(|()| 0),
        Command::Composite { parts, output } => {
            let done = crate::tools::composite::run(&parts, &output, Default::default())?;
            eprintln!(
                "volbatch: composited {} parts ({}x{}) into {}",
                done.parts,
                done.width,
                done.height,
                output.display()
            );
            Ok(0)
        }
        Command::VdbLoad { file, grid, list } => {
            crate::volume::vdb::serve_child(&file, grid.as_deref(), list).map(|()| 0)
        }
    }
}

/// `volbatch convert IN OUT`.
fn convert(args: &ConvertArgs) -> Result<()> {
    use crate::volume::vdb;
    use crate::volume::vtk::Component;
    let ext = args
        .output
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if !["vdb", "vti"].contains(&ext.as_str()) {
        return Err(Error::usage(format!(
            "{}: the output must be a .vdb or .vti file",
            args.output.display()
        )));
    }
    let component = match args.component.as_deref().map(str::trim) {
        None => None,
        Some("magnitude") => Some(Component::Magnitude),
        Some(c) => Some(c.parse().map(Component::Index).map_err(|_| {
            Error::usage(format!(
                "--component {c}: write an index (0, 1, ...) or `magnitude`"
            ))
        })?),
    };
    let select = crate::volume::vtk::ArraySelect {
        array: args.array.clone(),
        component: component.unwrap_or_default(),
    };
    let (volume, array) = if vdb::is_vdb_path(&args.input) {
        if component.is_some() {
            return Err(Error::usage(
                "--component: a .vdb grid is scalar (remove it)",
            ));
        }
        let v = crate::plan::load_file(&args.input, &select)?;
        (v, None)
    } else {
        let (v, info) = crate::volume::vtk::load_array(&args.input, &select)?;
        if info.components > 1 && component.is_none() {
            return Err(Error::usage(format!(
                "{}: array \"{}\" has {} components and {} holds one: choose one with \
                 --component 0..{} or --component magnitude",
                args.input.display(),
                info.name,
                info.components,
                args.output.display(),
                info.components - 1
            )));
        }
        (v, Some(info))
    };
    let name = match (&args.name, &array, ext.as_str()) {
        (Some(n), _, _) => n.clone(),
        (None, Some(a), "vti") => match (a.components, component) {
            (1, _) | (_, None) => a.name.clone(),
            (_, Some(Component::Magnitude)) => format!("{}_magnitude", a.name),
            (_, Some(Component::Index(i))) => format!("{}_{i}", a.name),
        },
        _ => "density".to_string(),
    };
    match ext.as_str() {
        "vdb" => vdb::write(&args.output, &volume, &name, args.tolerance),
        _ => crate::volume::vtk::write_vti_as(&args.output, &volume, &name, args.compression),
    }
}

fn converge(args: ConvergeArgs) -> Result<()> {
    use crate::render::settings::Integrator;
    let mut opts = crate::tools::converge::ConvergeOptions::new(args.scene);
    opts.frame = args.frame;
    opts.out_dir = args.out;
    opts.steps = args.steps;
    opts.tolerances = args.tolerances;
    opts.adaptive_step = args.adaptive_step;
    opts.runs = args.runs;
    opts.vtk = args.vtk;
    opts.spp = args.spp;
    opts.reference_spp = args.reference_spp;
    opts.integrators = args
        .integrators
        .iter()
        .map(|n| {
            Integrator::ALL
                .into_iter()
                .find(|i| i.name() == n.trim())
                .ok_or_else(|| Error::usage(format!("--integrators: unknown integrator `{n}`")))
        })
        .collect::<Result<_>>()?;
    if opts
        .steps
        .iter()
        .chain(&opts.tolerances)
        .any(|v| !(*v > 0.0 && v.is_finite()))
    {
        return Err(Error::usage("--steps and --tolerances must be positive"));
    }
    let report = crate::tools::converge::run(&opts)?;
    out(&crate::tools::converge::to_table(&report))?;
    let csv = report.csv.display();
    eprintln!(
        "volbatch converge: wrote {csv}; plot it with scripts/plot_converge.py {csv} {}",
        report.csv.with_extension("png").display()
    );
    Ok(())
}

/// `volbatch diff`: prints the report and returns the exit code (0..4, as OIIO idiff).
fn diff(args: DiffArgs) -> u8 {
    use crate::tools::diff::{compare, exceeds, Metric, Planes, Tolerance, Verdict};
    let read = |p: &std::path::Path| crate::output::read_exr(p).map(|i| Planes::from_exr(&i));
    let (a, b) = match (read(&args.a), read(&args.b)) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => {
            eprintln!("volbatch: error: {}", e.message);
            return 4;
        }
    };
    let tolerance = match args.tolerances.as_deref().map(Tolerance::load).transpose() {
        Ok(t) => t,
        Err(e) => {
            eprintln!("volbatch: error: {}", e.message);
            return 4;
        }
    };
    // The per-pixel threshold counted in the report.
    let fail = match args.metric {
        Metric::Max => Some(args.fail.unwrap_or(crate::tools::diff::DEFAULT_MAX_ABS)),
        _ => args.fail,
    };
    let (mask_border, threshold) = match &tolerance {
        Some(t) => (t.mask_border, t.threshold()),
        None if args.metric == Metric::Max => (args.mask_border, fail.unwrap_or(0.0)),
        None => (args.mask_border, 0.0),
    };
    let stats = match compare(&a, &b, mask_border, threshold) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("volbatch: error: {}: {e}", args.a.display());
            return if matches!(e, crate::tools::diff::DiffError::SizeMismatch { .. }) {
                3
            } else {
                4
            };
        }
    };
    if let Some(out) = &args.out {
        let written = crate::tools::diff::abs_difference(&a, &b)
            .map_err(|e| crate::Error::usage(e.to_string()))
            .and_then(|d| crate::tools::diff::write_planes(out, &d));
        if let Err(e) = written {
            eprintln!("volbatch: error: {}", e.message);
            return 4;
        }
    }
    let mut text = format!("{} vs {}\n", args.a.display(), args.b.display());
    let verdict = if let Some(t) = &tolerance {
        text += &format!(
            "{}\n",
            crate::tools::diff::report(&stats, Metric::Max, t.max_abs)
        );
        let checks = t.check(&stats);
        for (held, what) in &checks {
            text += &format!("  {} {what}\n", if *held { "ok  " } else { "FAIL" });
        }
        if checks.iter().all(|c| c.0) {
            Verdict::Ok
        } else {
            Verdict::Fail
        }
    } else {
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
        text += &format!(
            "{}\n",
            crate::tools::diff::report(&stats, args.metric, fail)
        );
        if over(fail) {
            Verdict::Fail
        } else if over(args.warn) {
            Verdict::Warn
        } else {
            Verdict::Ok
        }
    };
    text += &format!(
        "{}\n",
        match verdict {
            Verdict::Ok => "PASS",
            Verdict::Warn => "WARNING",
            Verdict::Fail => "FAILURE",
        }
    );
    if let Err(e) = out(&text) {
        eprintln!("volbatch: error: {}", e.message);
        return 4;
    }
    verdict.exit_code()
}

/// Writes a command's output to stdout. A reader that has gone (`| head`) is not an error:
/// the rest is dropped and the command's exit code stays its result's; any other write
/// error is one.
fn out(text: &str) -> Result<()> {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    match stdout
        .write_all(text.as_bytes())
        .and_then(|()| stdout.flush())
    {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(Error::usage(format!("cannot write to stdout: {e}")))
        }
        _ => Ok(()),
    }
}

/// A warning when `--frames` asks for frames outside the scene's `[output] frames` range
/// (they render, with the camera motion and tracks held or extrapolated past their ends).
fn frames_outside_scene(asked: &[i64], scene: &[i64]) -> Option<String> {
    let (lo, hi) = (*scene.iter().min()?, *scene.iter().max()?);
    let outside: Vec<i64> = asked
        .iter()
        .copied()
        .filter(|f| !(lo..=hi).contains(f))
        .collect();
    let first = outside.first()?;
    Some(format!(
        "--frames asks for {} frame(s) outside the scene's range {lo}-{hi} (first: {first}); \
         they render as the animation continues past its ends",
        outside.len()
    ))
}

/// The image size `--scale` or `--resolution` asks for, given the scene's.
fn image_size(args: &RenderArgs, scene: (u32, u32)) -> Result<Option<(u32, u32)>> {
    if let Some(k) = args.scale {
        if !(k > 0.0 && k.is_finite()) {
            return Err(Error::usage(format!(
                "--scale {k}: give a positive factor, e.g. 0.25"
            )));
        }
        let scaled = |n: u32| ((n as f64 * k).round() as u32).max(1);
        return Ok(Some((scaled(scene.0), scaled(scene.1))));
    }
    let Some(r) = &args.resolution else {
        return Ok(None);
    };
    let bad = || {
        Error::usage(format!(
            "--resolution {r}: write the size as WxH in whole pixels, e.g. 320x240"
        ))
    };
    let (w, h) = r.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    Ok(Some((w, h)))
}

/// Prints the plan's warnings to stderr; with `--strict` they are an error (exit 2).
fn report_warnings(plan: &Plan, strict: bool) -> Result<()> {
    for w in &plan.warnings {
        eprintln!("volbatch: warning: {w}");
    }
    if strict && !plan.warnings.is_empty() {
        return Err(Error::usage(format!(
            "--strict: the scene has {} warning(s) (above); nothing was rendered",
            plan.warnings.len()
        )));
    }
    Ok(())
}

fn render(args: RenderArgs) -> Result<()> {
    use crate::job::farm::{parse_split_index, Split};
    if let Some(m) = &args.memory_limit {
        crate::memory::set_limit(m).map_err(Error::usage)?;
    }
    let mut scene = Scene::load(&args.scene)?;
    // Overrides of the scene's values: the size (recorded in the manifest) and `fit`.
    let out = &mut scene.file.output;
    let size = (*out.width.get_ref(), *out.height.get_ref());
    if let Some((w, h)) = image_size(&args, size)? {
        out.width = Spanned::new(0..0, w);
        out.height = Spanned::new(0..0, h);
    }
    scene.file.camera.fit |= args.fit;
    // The job's frames first: a time-varying source loads the file of the first one.
    let all_frames = match &args.frames {
        Some(f) => parse_frames(f).map_err(|m| Error::usage(format!("--frames: {m}")))?,
        None => {
            let f = &scene.file.output.frames;
            parse_frames(f.get_ref()).map_err(|m| scene.error_at(f.span(), m))?
        }
    };
    let env = |k: &str| std::env::var(k).ok();
    let split = match (&args.shard, &args.chunk) {
        (Some(s), _) => {
            let (index, count) =
                parse_split_index(s, env).map_err(|m| Error::usage(format!("--shard: {m}")))?;
            Some(Split::Shard { index, count })
        }
        (None, Some(c)) => {
            let (index, count) =
                parse_split_index(c, env).map_err(|m| Error::usage(format!("--chunk: {m}")))?;
            Some(Split::Chunk { index, count })
        }
        (None, None) => None,
    };
    let frames = split.map_or(all_frames.clone(), |s| s.select(&all_frames));
    // The job's threads also load the volume (a compressed file's blocks in parallel).
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .map_err(|e| Error::usage(format!("--threads: {e}")))?;
    let mut plan = pool.install(|| Plan::for_job(&scene, Some(&frames)))?;
    if args.frames.is_some() {
        if let Some(w) = frames_outside_scene(&frames, &plan.frames) {
            eprintln!("volbatch: warning: {w}");
        }
    }
    report_warnings(&plan, args.strict)?;
    if let Some(pattern) = &args.output {
        // Relative to the current directory, as a path given on the command line is.
        let cwd_scene = Scene {
            path: PathBuf::from("./scene"),
            ..scene.clone()
        };
        plan.output = output_pattern(
            &cwd_scene,
            &Spanned::new(0..0, pattern.clone()),
            all_frames.len(),
        )
        .map_err(|e| {
            Error::usage(format!(
                "--output: {}",
                e.message.trim_start_matches("./scene: ")
            ))
        })?;
    }
    if let Some(count) = args.bricks {
        let index = args.brick.as_deref().unwrap_or_default();
        let brick =
            brick_of(index, count, env).map_err(|m| Error::usage(format!("--brick: {m}")))?;
        plan.render.brick = Some(brick);
        plan.output = plan.output.for_part(&brick.tag());
        plan.renderer()
            .part_bounds(&plan.volume)
            .map_err(Error::usage)?;
    }
    if args.preview && !args.dry_run {
        return preview(&plan, &frames, &args, &pool);
    }
    if args.dry_run {
        use std::io::Write;
        let mut out = std::io::stdout().lock();
        let renderer = plan.renderer();
        let voxel = plan.volume.geometry().min_spacing();
        for &f in &frames {
            let p = plan.frame(f);
            let mut v = crate::anim::to_json(&p);
            // `step` is in world units; also in voxels of the smallest spacing.
            v["step_voxels"] = (p.step / voxel).into();
            v["voxel"] = voxel.into();
            v["output"] = plan.output.path(f).display().to_string().into();
            v["kernel"] = match renderer.vector_path(&plan.volume, &p) {
                Ok(()) => "avx2".into(),
                Err(why) => format!("scalar: {why}").into(),
            };
            let shadows = renderer.shadow_choices(&plan.volume, &p);
            if !shadows.is_empty() {
                v["shadows"] = shadows.iter().map(|c| c.to_json()).collect();
            }
            if let Err(m) = plan.check_frame(&p) {
                v["error"] = m.into();
            }
            // A closed pipe (`| head`) ends the listing quietly.
            if writeln!(out, "{v}").is_err() {
                break;
            }
        }
        return Ok(());
    }
    crate::job::install_signal_handlers()?;
    let options = crate::job::JobOptions {
        frames,
        resume: args.resume,
        progress: if args.quiet {
            crate::job::progress::ProgressMode::None
        } else {
            args.progress
        },
        frames_in_flight: args.frames_in_flight,
        split,
        // `args_os`: a path that is not UTF-8 is shown lossily, never a panic.
        command: std::env::args_os()
            .map(|a| a.to_string_lossy().into_owned())
            .collect(),
        write_manifest: !args.no_manifest,
    };
    pool.install(|| crate::job::run_job(plan, &options))?
        .into_result()
        .map(|_| ())
}

/// `--brick I` (or `slurm`: the job array's task, whose array must have `count` tasks) of
/// `--bricks count`.
fn brick_of(
    index: &str,
    count: u32,
    env: impl Fn(&str) -> Option<String>,
) -> std::result::Result<crate::render::brick::Brick, String> {
    use crate::render::brick::Brick;
    if index.trim() == "slurm" {
        let (i, n) = crate::job::farm::parse_split_index("slurm", env)?;
        if n != count as usize {
            return Err(format!(
                "the job array has {n} tasks and --bricks is {count}: submit it with \
                 --array=0-{}",
                count.saturating_sub(1)
            ));
        }
        return Brick::new(i as u32, count);
    }
    let i = index.trim().parse::<u32>().map_err(|_| {
        format!(
            "`{index}` is not a brick number (0 to {}) or `slurm`",
            count.saturating_sub(1)
        )
    })?;
    Brick::new(i, count)
}

/// `volbatch render --preview`: each frame progressively (the first image is written
/// first, then replaced as it refines: multiple scattering's passes of 1, 4, 16, ... paths,
/// or the other models' refined lattice; with `--preview-output` the first pass also goes
/// there); progress on the bar or as JSON lines, the timings to stderr. The first signal
/// stops after the pass (multiple scattering) or frame in flight.
fn preview(plan: &Plan, frames: &[i64], args: &RenderArgs, pool: &rayon::ThreadPool) -> Result<()> {
    use crate::job::{interrupted, stop_requested, while_writing};
    use crate::output::write_frame;
    use crate::render::preview::{lattice, render_preview, render_sample_passes};
    let opts = crate::render::preview::PreviewOptions {
        level: args.preview_level,
        threshold: args.preview_threshold,
    };
    let small = match &args.preview_output {
        Some(p) => {
            let pattern = crate::output::OutputPattern::parse(p)
                .map_err(|m| Error::usage(format!("--preview-output: {m}")))?;
            pattern
                .format()
                .map_err(|m| Error::usage(format!("--preview-output: {m}")))?;
            Some(pattern)
        }
        None => None,
    };
    // Multiple scattering refines over paths, the other models over pixels.
    let spp = plan
        .render
        .scattering
        .as_ref()
        .and_then(|s| s.paths.as_ref())
        .filter(|_| {
            plan.render.settings.model == crate::render::settings::OpticalModel::MultipleScattering
        })
        .map(|p| p.spp);
    crate::job::install_signal_handlers()?;
    let progress = crate::job::progress::Progress::new(
        if args.quiet {
            crate::job::progress::ProgressMode::None
        } else {
            args.progress
        },
        frames.len(),
    );
    let renderer = plan.renderer();
    let tiles = crate::render::tiles_per_frame(plan.render.width, plan.render.height);
    progress.track_tiles(tiles * frames.len() as u64, renderer.tiles_done());
    let start = std::time::Instant::now();
    let summary = |rendered: usize, signal: Option<u8>| {
        serde_json::json!({
            "rendered": rendered, "skipped": 0, "failed": [],
            "not_rendered": frames.len() - rendered, "seconds": start.elapsed().as_secs_f64(),
            "interrupted": signal.map(crate::job::signal_name), "manifest": null,
        })
    };
    for (done, &f) in frames.iter().enumerate() {
        if let Some(signal) = stop_requested() {
            progress.summary(summary(done, Some(signal)));
            let what = format!("{done} of {} frames previewed", frames.len());
            return Err(interrupted(signal, &what));
        }
        let params = plan.frame(f);
        plan.check_frame(&params)
            .map_err(|m| Error::usage(format!("frame {f}: {m}")))?;
        let volume = match (&params.volume_file, &plan.volume_file) {
            (Some(p), Some(q)) if p != q => pool
                .install(|| crate::plan::load_file(p, &plan.array_select))
                .map(crate::volume::VolumeSource::Grid)?,
            _ => plan.volume.clone(),
        };
        let path = plan.output.path(f);
        let file = path.display().to_string();
        let meta = |seconds: f64| plan.frame_meta(f, params.step, seconds);
        // What a preview writes before its last pass: `--resume` renders it again.
        let partial = |seconds: f64| crate::output::FrameMeta {
            partial: true,
            ..meta(seconds)
        };
        progress.started(f);
        let frame_start = std::time::Instant::now();
        let mut written = Ok(());
        let mut first_seconds = 0.0;
        let (film, note) = match spp {
            Some(spp) => {
                let (film, reached) = pool.install(|| {
                    render_sample_passes(&renderer, &volume, &params, spp, |pass, paths| {
                        let seconds = frame_start.elapsed().as_secs_f64();
                        if paths == 1 {
                            first_seconds = seconds;
                            if let Some(pattern) = &small {
                                written = while_writing(|| {
                                    write_frame(&pattern.path(f), pass, &partial(seconds))
                                });
                            }
                        }
                        // The last pass is the frame, written below.
                        if paths < spp && written.is_ok() {
                            written = while_writing(|| write_frame(&path, pass, &partial(seconds)));
                            progress.pass(f, &file, paths, seconds);
                        }
                        written.is_ok() && stop_requested().is_none()
                    })
                });
                written?;
                if reached < spp {
                    let signal = stop_requested().unwrap_or(0);
                    progress.summary(summary(done, Some(signal)));
                    let what = format!(
                        "frame {f} stopped after {reached} of {spp} paths per pixel (written to \
                         {file}); {done} of {} frames previewed",
                        frames.len()
                    );
                    return Err(interrupted(signal, &what));
                }
                (
                    film,
                    format!("{spp} paths per pixel in passes of 1, 4, 16, ..."),
                )
            }
            None => {
                let (film, stats) = pool.install(|| {
                    render_preview(&renderer, &volume, &params, opts, |first| {
                        written = while_writing(|| write_frame(&path, first, &partial(0.0)));
                        if let (Ok(()), Some(pattern)) = (&written, &small) {
                            let lattice = lattice(first, opts.level);
                            written = while_writing(|| {
                                write_frame(&pattern.path(f), &lattice, &partial(0.0))
                            });
                        }
                    })
                });
                written?;
                first_seconds = stats.first_image_seconds;
                let share =
                    stats.traced as f64 / (plan.render.width as f64 * plan.render.height as f64);
                (film, format!("traced {:.1}% of pixels", 100.0 * share))
            }
        };
        let seconds = frame_start.elapsed().as_secs_f64();
        while_writing(|| write_frame(&path, &film, &meta(seconds)))?;
        let error_estimate = film.error_aov.then(|| {
            film.pixels
                .iter()
                .map(|p| p.error as f64)
                .fold(0.0, f64::max)
        });
        progress.finished(f, &file, seconds, None, error_estimate);
        eprintln!(
            "volbatch: preview frame {f}: first image {first_seconds:.3} s, refined {seconds:.3} s, {note} -> {file}"
        );
    }
    progress.summary(summary(frames.len(), None));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::brick_of;

    #[test]
    fn brick_of_reads_the_number_or_the_job_array() {
        let none = |_: &str| None;
        assert_eq!(brick_of("3", 8, none).unwrap().index, 3);
        assert!(brick_of("8", 8, none)
            .unwrap_err()
            .contains("numbered 0 to 7"));
        let array = |n: &'static str| {
            move |k: &str| match k {
                "SLURM_ARRAY_TASK_ID" => Some("2".to_string()),
                "SLURM_ARRAY_TASK_COUNT" => Some(n.to_string()),
                _ => None,
            }
        };
        assert_eq!(brick_of("slurm", 4, array("4")).unwrap().index, 2);
        let e = brick_of("slurm", 8, array("4")).unwrap_err();
        assert_eq!(
            e,
            "the job array has 4 tasks and --bricks is 8: submit it with --array=0-7"
        );
    }
}
