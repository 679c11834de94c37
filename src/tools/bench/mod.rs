//! `volbatch bench`: a fixed set of generated scenes (the Marschner-Lobb field sampled on
//! a float32 grid; dense and sparse transfer functions, shaded and unshaded, 128^3 and
//! 256^3, 512x512, step 0.5 and 1 voxel, 1 and 2 threads), timed in this process (median
//! of `runs` renders after one excluded warm-up render), with samples per second per core,
//! the peak resident memory of each scene, and with `--vtk` VTK's
//! vtkFixedPointVolumeRayCastMapper timed on the same scene files by
//! `scripts/bench_vtk.py` in the same run. Also rows for features declared but unused,
//! empty-space skipping off, linear vs 8^3-bricked layout from three views, macrocell
//! edges, equal-error rows (timed against VTK's step-0.5 frame), a trilinear-sampling
//! ceiling microbenchmark, the frame-writing table ([`write`]) and the table of the work
//! done once per volume ([`prep`]), one frame split into bricks ([`split`]); with
//! `--scaling`, time and memory against volume size up to 1024^3 ([`scaling`]); with `--mitsuba`, multiple scattering against
//! Mitsuba 3 at equal error ([`mitsuba`]) (docs/performance.md).

pub(crate) mod mitsuba;
mod paged;
pub(crate) mod prep;
mod scaling;
mod split;
pub(crate) mod write;

use crate::error::{Error, Result};
use crate::plan::Plan;
use crate::render::clip_to_box;
use crate::scene::Scene;
use crate::volume::grid::{Field, GridView, Trilinear};
use crate::volume::sparse::SparseVolume;
use crate::volume::VolumeSource;
use crate::volume::Voxel;
use glam::{DVec3, Vec3};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub struct BenchOptions {
    /// Only step 0.5, 2 threads: 256^3 dense and sparse unshaded, 128^3 dense/sparse x
    /// shaded/unshaded (plus the feature rows and the ceiling).
    pub quick: bool,
    pub vtk: bool,
    /// Also the multiple-scattering table against Mitsuba 3 ([`mitsuba`]).
    pub mitsuba: bool,
    /// Also the table of time and memory against volume size, up to 1024^3 ([`scaling`]).
    pub scaling: bool,
    /// Also the table of volumes twice the memory limit read by bricks ([`paged`]).
    pub beyond_memory: bool,
    /// Timed renders per scene (the first render is extra and excluded).
    pub runs: usize,
    /// Where the scene files and bench.md go.
    pub out_dir: PathBuf,
    /// Only the rows whose name contains this text.
    pub only: Option<String>,
}

/// What a row changes against its base scene.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Variant {
    Base,
    /// A clip plane that keeps the whole volume.
    UnusedClipPlane,
    /// A `[scalar_clip]` range that keeps every value.
    UnusedScalarClip,
    /// A directional light in an unshaded scene.
    UnusedLight,
    /// `skip_empty = false`.
    SkipOff,
    /// `early_termination = 0` and `skip_empty = false`: every nominal sample is taken
    /// (the row the renderer's share of the sampling ceiling is computed from).
    EverySample,
    /// Macrocells of this edge instead of accel::SIZE.
    Macrocell(usize),
    /// The volume in linear or 8^3-bricked layout (a SparseVolume), seen from `view`.
    Layout {
        bricked: bool,
        view: View,
    },
    /// The step at which volbatch has VTK's error ([`EQUAL_ERROR_STEP`]), timed against
    /// VTK at step 0.5 in the same run.
    EqualError,
}

/// The coarsest step (voxels) on a quarter-voxel ladder at which `exact` on the 128^3 dense
/// unshaded scene has no more error against the converged reference than VTK at 0.5 voxels:
/// RMSE 3.87e-3 against VTK's 3.92e-3 (7.5 voxels: 4.75e-3; `volbatch converge
/// out/bench_full/scenes/ml128_dense_unshaded_s0.5.toml --vtk --steps 8,7.5,7.25,7,6,0.5
/// --integrators exact`, docs/performance.md "Equal error").
const EQUAL_ERROR_STEP: f64 = 7.25;

/// Where the camera looks from, for the layout rows: rays along the grid's rows (x, the
/// linear layout's best case), across slices (z, its worst) or diagonally (the base camera).
#[derive(Clone, Copy, Debug, PartialEq)]
enum View {
    Diagonal,
    AlongX,
    AlongZ,
}

impl View {
    fn name(self) -> &'static str {
        match self {
            View::Diagonal => "diagonal",
            View::AlongX => "x",
            View::AlongZ => "z",
        }
    }

    fn position(self) -> &'static str {
        match self {
            View::Diagonal => "[2.4, 1.8, 3.4]",
            View::AlongX => "[4.5, 0.3, 0.2]",
            View::AlongZ => "[0.2, 0.3, 4.5]",
        }
    }
}

impl Variant {
    fn label(self) -> String {
        match self {
            Variant::Base => "".into(),
            Variant::UnusedClipPlane => " +unused clip plane".into(),
            Variant::UnusedScalarClip => " +unused scalar_clip".into(),
            Variant::UnusedLight => " +unused light".into(),
            Variant::SkipOff => " skip_empty=off".into(),
            Variant::EverySample => " ET=0 skip=off".into(),
            Variant::Macrocell(edge) => format!(" macrocell {edge}"),
            Variant::Layout { bricked, view } => format!(
                " {} layout, view {}",
                if bricked { "bricked" } else { "linear" },
                view.name()
            ),
            Variant::EqualError => " equal error (VTK at s0.5)".into(),
        }
    }
}

#[derive(Clone, Debug)]
struct Spec {
    n: usize,
    dense: bool,
    shaded: bool,
    step: f64,
    threads: usize,
    variant: Variant,
}

impl Spec {
    fn name(&self) -> String {
        format!(
            "{}^3 {} {} s{} t{}{}",
            self.n,
            if self.dense { "dense" } else { "sparse" },
            if self.shaded { "shaded" } else { "unshaded" },
            self.step,
            self.threads,
            self.variant.label()
        )
    }

    fn slug(&self) -> String {
        let layout;
        format!(
            "ml{}_{}_{}_s{}{}",
            self.n,
            if self.dense { "dense" } else { "sparse" },
            if self.shaded { "shaded" } else { "unshaded" },
            self.step,
            match self.variant {
                Variant::Base => "",
                Variant::UnusedClipPlane => "_clipplane",
                Variant::UnusedScalarClip => "_scalarclip",
                Variant::UnusedLight => "_light",
                Variant::SkipOff => "_noskip",
                Variant::EverySample => "_every",
                Variant::Macrocell(_) => "_mc",
                Variant::EqualError => "_equal_error",
                Variant::Layout { bricked, view } => {
                    layout = format!(
                        "_{}_{}",
                        if bricked { "bricked" } else { "linear" },
                        view.name()
                    );
                    &layout
                }
            }
        )
    }

    /// The scene VTK's mapper renders for this row's comparison: the row's own, where VTK
    /// can render it (no scalar clip or skip_empty key; the light row is the same as the
    /// base for VTK); for the equal-error row, the base scene at step 0.5.
    fn vtk_spec(&self) -> Option<Spec> {
        match self.variant {
            Variant::Base | Variant::UnusedClipPlane => Some(self.clone()),
            Variant::EqualError => Some(Spec {
                step: 0.5,
                variant: Variant::Base,
                ..self.clone()
            }),
            _ => None,
        }
    }

    fn toml(&self) -> String {
        let opacity = if self.dense {
            "[[0.0, 0.01], [0.5, 0.03], [1.0, 0.08]]"
        } else {
            "[[0.0, 0.0], [0.84, 0.0], [0.86, 0.5], [1.0, 0.5]]"
        };
        let mut s = format!(
            r#"# Generated by `volbatch bench`: {name}
[output]
path = "frame.####.exr"
width = 512
height = 512
frames = "0"

[camera]
position = {position}
focal_point = [0.0, 0.0, 0.0]
up = [0.0, 1.0, 0.0]
fov = 34.0
clipping_range = [2.0, 7.5]

[volume.marschner-lobb]
fm = 6.0
alpha = 0.25

[volume.grid]
dimensions = [{n}, {n}, {n}]

[transfer]
color = [[0.0, 0.1, 0.2, 0.8], [0.5, 0.9, 0.6, 0.2], [1.0, 1.0, 1.0, 0.9]]
opacity = {opacity}
unit_distance = 0.02
"#,
            name = self.name(),
            n = self.n,
            position = match self.variant {
                Variant::Layout { view, .. } => view.position(),
                _ => View::Diagonal.position(),
            },
        );
        if self.shaded {
            s += "\n[shading]\nambient = 0.1\ndiffuse = 0.7\nspecular = 0.2\nspecular_power = 10.0\n";
        }
        match self.variant {
            Variant::UnusedClipPlane => {
                s += "\n[[clip_plane]]\norigin = [0.0, -5.0, 0.0]\nnormal = [0.0, 1.0, 0.0]\n"
            }
            Variant::UnusedScalarClip => s += "\n[scalar_clip]\nranges = [[-10.0, 10.0]]\n",
            Variant::UnusedLight => {
                s += "\n[[light]]\nkind = \"directional\"\ndirection = [0.0, -1.0, 0.0]\n"
            }
            _ => {}
        }
        // VTK stops a ray at transmittance < 255/32767; volbatch is given the same threshold.
        let et = if self.variant == Variant::EverySample {
            0.0
        } else {
            255.0 / 32767.0
        };
        s += &format!(
            "\n[render]\nstep = {}\nearly_termination = {et}\nbackground = [0.0, 0.0, 0.0]\n",
            self.step
        );
        if matches!(self.variant, Variant::SkipOff | Variant::EverySample) {
            s += "skip_empty = false\n";
        }
        s
    }
}

fn specs(quick: bool) -> Vec<Spec> {
    let mut v = Vec::new();
    let base = |n, dense, shaded, step, threads| Spec {
        n,
        dense,
        shaded,
        step,
        threads,
        variant: Variant::Base,
    };
    if quick {
        // The issue's VTK reference points (256^3, 2 threads, step 0.5), then 128^3.
        v.push(base(256, true, false, 0.5, 2));
        v.push(base(256, false, false, 0.5, 2));
        for dense in [true, false] {
            for shaded in [false, true] {
                v.push(base(128, dense, shaded, 0.5, 2));
            }
        }
    } else {
        for n in [128, 256] {
            for dense in [true, false] {
                for shaded in [false, true] {
                    for step in [0.5, 1.0] {
                        for threads in [1, 2] {
                            v.push(base(n, dense, shaded, step, threads));
                        }
                    }
                }
            }
        }
    }
    let with = |s: Spec, variant| Spec { variant, ..s };
    // Feature rows on 128^3 (ratios against the base row of the same size).
    let dense = base(128, true, false, 0.5, 2);
    let sparse = base(128, false, false, 0.5, 2);
    v.push(with(dense.clone(), Variant::UnusedClipPlane));
    v.push(with(dense.clone(), Variant::UnusedScalarClip));
    v.push(with(dense.clone(), Variant::UnusedLight));
    v.push(with(dense.clone(), Variant::SkipOff));
    v.push(with(sparse.clone(), Variant::UnusedScalarClip));
    v.push(with(sparse, Variant::SkipOff));
    v.push(with(
        Spec {
            threads: 1,
            ..dense
        },
        Variant::EverySample,
    ));
    // Layouts: linear (the base row is linear, diagonal) and bricked, three views.
    for (bricked, view) in [
        (false, View::AlongX),
        (false, View::AlongZ),
        (true, View::Diagonal),
        (true, View::AlongX),
        (true, View::AlongZ),
    ] {
        v.push(with(
            base(256, true, false, 0.5, 2),
            Variant::Layout { bricked, view },
        ));
    }
    for threads in [1, 2] {
        v.push(with(
            base(128, true, false, EQUAL_ERROR_STEP, threads),
            Variant::EqualError,
        ));
    }
    for edge in [4, 8, 16] {
        v.push(with(
            base(256, false, false, 0.5, 2),
            Variant::Macrocell(edge),
        ));
        v.push(with(
            base(256, false, true, 0.5, 2),
            Variant::Macrocell(edge),
        ));
    }
    v
}

/// One measured row.
#[derive(Clone, Debug)]
struct Row {
    spec: Spec,
    /// The scene file VTK renders for the comparison ([`Spec::vtk_spec`]).
    vtk_scene: Option<PathBuf>,
    median: f64,
    min: f64,
    /// Samples a ray would take through the volume (box and clipping, no early
    /// termination, no skipping): the same count for volbatch and VTK.
    nominal_samples: f64,
    peak_mib: f64,
    volume_mib: f64,
    vtk: Option<f64>,
}

impl Row {
    fn samples_per_core(&self) -> f64 {
        self.nominal_samples / self.median / self.spec.threads as f64
    }
}

/// Resets the process's peak RSS (VmHWM) where the kernel allows it.
fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// A `/proc/self/status` field in MiB.
fn status_mib(key: &str) -> f64 {
    crate::memory::status(key).map_or(f64::NAN, |b| b as f64 / (1024.0 * 1024.0))
}

/// Wall seconds of each of `runs` calls of `work`, after one excluded call (dropping a
/// call's result is not timed).
/// `text` written to `dir/name.toml` and planned (the split-frame and scaling tables'
/// scenes).
fn scene_plan(dir: &Path, name: &str, text: String) -> std::result::Result<Plan, String> {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, &text).map_err(|e| format!("{}: {e}", path.display()))?;
    let scene = Scene::parse(&path, text).map_err(|e| e.message)?;
    Plan::new(&scene).map_err(|e| e.message)
}

pub(crate) fn timed_runs<R>(runs: usize, work: impl Fn() -> R) -> Vec<f64> {
    std::hint::black_box(work());
    (0..runs)
        .map(|_| {
            let t = Instant::now();
            let result = work();
            let s = t.elapsed().as_secs_f64();
            std::hint::black_box(result);
            s
        })
        .collect()
}

pub(crate) fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn measure(spec: &Spec, dir: &Path, runs: usize) -> Result<Row> {
    let path = dir.join(format!("{}.toml", spec.slug()));
    let text = spec.toml();
    let write = |path: &Path, text: &str| {
        std::fs::write(path, text).map_err(|e| Error::usage(format!("{}: {e}", path.display())))
    };
    write(&path, &text)?;
    let vtk_scene = match spec.vtk_spec() {
        Some(v) if v.slug() != spec.slug() => {
            let p = dir.join(format!("{}.toml", v.slug()));
            write(&p, &v.toml())?;
            Some(p)
        }
        Some(_) => Some(path.clone()),
        None => None,
    };
    reset_peak_rss();
    let scene = Scene::parse(&path, text)?;
    let mut plan = Plan::new(&scene)?;
    if let (Variant::Layout { bricked: true, .. }, VolumeSource::Grid(v)) =
        (spec.variant, &plan.volume)
    {
        // The Marschner-Lobb field has no constant brick: every brick becomes a leaf.
        plan.volume = VolumeSource::Sparse(
            SparseVolume::from_volume(v, 0.0)
                .map_err(|e| Error::usage(format!("{}: {}", path.display(), e.message)))?,
        );
    }
    if let (Variant::Macrocell(edge), VolumeSource::Grid(v)) = (spec.variant, &mut plan.volume) {
        v.rebuild_macrocells(edge);
    }
    let frame = plan.frame(plan.frames[0]);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(spec.threads)
        .build()
        .map_err(|e| Error::usage(format!("thread pool: {e}")))?;
    let renderer = plan.renderer();
    let mut times = pool.install(|| timed_runs(runs, || renderer.render(&plan.volume, &frame)));
    let peak_mib = status_mib("VmHWM:");
    let volume_mib = match &plan.volume {
        VolumeSource::Grid(v) => v.data.size_bytes() as f64 / (1024.0 * 1024.0),
        VolumeSource::Sparse(v) => v.memory_bytes() as f64 / (1024.0 * 1024.0),
        VolumeSource::Paged(v) => v.memory_bytes() as f64 / (1024.0 * 1024.0),
        VolumeSource::Analytic { .. } => f64::NAN,
    };
    let min = times.iter().cloned().fold(f64::INFINITY, f64::min);
    Ok(Row {
        spec: spec.clone(),
        vtk_scene,
        median: median(&mut times),
        min,
        nominal_samples: crate::render::nominal_samples(
            plan.volume.geometry(),
            &frame,
            plan.render.width,
            plan.render.height,
        ) as f64,
        peak_mib,
        volume_mib,
        vtk: None,
    })
}

/// Times the VTK-comparable rows with scripts/bench_vtk.py (run from the repository root).
fn run_vtk(rows: &mut [Row], runs: usize) -> std::result::Result<String, String> {
    let python = crate::tools::converge::vtk_python()
        .ok_or("no Python venv (run scripts/setup from the repository root)")?;
    // Each scene and thread count once (the equal-error rows share the base rows' scenes).
    let mut args: Vec<String> = Vec::new();
    for r in rows.iter() {
        if let Some(p) = &r.vtk_scene {
            let arg = format!("{}:{}", p.display(), r.spec.threads);
            if !args.contains(&arg) {
                args.push(arg);
            }
        }
    }
    let out = std::process::Command::new(&python)
        .arg("scripts/bench_vtk.py")
        .arg("--runs")
        .arg(runs.to_string())
        .args(&args)
        .env("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")
        .stderr(std::process::Stdio::inherit())
        .output()
        .map_err(|e| format!("cannot run scripts/bench_vtk.py: {e}"))?;
    if !out.status.success() {
        return Err(format!("scripts/bench_vtk.py failed ({})", out.status));
    }
    let mut version = String::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        if let Some(ver) = v["vtk_version"].as_str() {
            version = ver.to_string();
            continue;
        }
        if let Some(e) = v["error"].as_str() {
            eprintln!("bench: VTK: {}: {e}", v["scene"]);
            continue;
        }
        let (Some(scene), Some(threads), Some(med)) = (
            v["scene"].as_str(),
            v["threads"].as_u64(),
            v["median"].as_f64(),
        ) else {
            continue;
        };
        for r in rows.iter_mut() {
            let same = r
                .vtk_scene
                .as_ref()
                .is_some_and(|p| p.display().to_string() == scene);
            if same && r.spec.threads as u64 == threads {
                r.vtk = Some(med);
            }
        }
    }
    Ok(version)
}

/// xorshift64*: a small deterministic generator for the microbenchmark.
struct Rng(u64);

impl Rng {
    fn next_f32(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40) as f32) / (1u64 << 24) as f32
    }
}

/// Trilinear samples per second on one core over an `n`^3 grid of `T`: along coherent
/// rays (bundles of 16x16 parallel rays one voxel apart, traced one after the other as the
/// renderer's 16x16 tiles are, in random directions, at 0.5-voxel steps), or at uniformly
/// random positions.
/// With `lanes`, the coherent rays take their samples eight at a time from the renderer's
/// AVX2 sampler in a loop compiled for AVX2 ([`crate::render::kernel::ray_sum`]; NaN without AVX2).
fn ceiling<T: Voxel>(data: &[T], n: usize, coherent: bool, lanes: bool) -> f64 {
    let field = Trilinear(GridView::new(data, [n, n, n]));
    let lane_grid = field.lane_grid().filter(|_| lanes && crate::simd::avx2());
    if lanes && lane_grid.is_none() {
        return f64::NAN;
    }
    let hi = field.index_max();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut sum = 0.0f32;
    let mut count = 0u64;
    let target = 40_000_000u64;
    let start;
    if coherent {
        start = Instant::now();
        while count < target {
            let c = DVec3::new(
                rng.next_f32() as f64,
                rng.next_f32() as f64,
                rng.next_f32() as f64,
            ) * hi.as_dvec3();
            let d = DVec3::new(
                rng.next_f32() as f64 - 0.5,
                rng.next_f32() as f64 - 0.5,
                rng.next_f32() as f64 - 0.5,
            )
            .normalize_or(DVec3::X);
            let u = d.any_orthonormal_vector();
            let v = d.cross(u);
            for b in 0..256 {
                let o = c + u * (b % 16) as f64 + v * (b / 16) as f64 - d * (4 * n) as f64;
                let Some((t0, t1)) = clip_to_box(o, d, hi.as_dvec3()) else {
                    continue;
                };
                let mut t = t0 + 0.25;
                if let Some(g) = &lane_grid {
                    let (s, n) =
                        crate::render::kernel::ray_sum(g, o, d, (t, t1), 0.5).unwrap_or_default();
                    sum += s;
                    count += n;
                    continue;
                }
                while t < t1 {
                    sum += field.sample((o + d * t).as_vec3());
                    t += 0.5;
                    count += 1;
                }
            }
        }
    } else {
        let points: Vec<Vec3> = (0..(1 << 22))
            .map(|_| Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * hi)
            .collect();
        start = Instant::now();
        while count < target / 4 {
            for &p in &points {
                sum += field.sample(p);
            }
            count += points.len() as u64;
        }
    }
    let s = start.elapsed().as_secs_f64();
    std::hint::black_box(sum);
    count as f64 / s
}

/// The ceiling rows of the renderer's samplers on the bench's grids: scalar, and AVX2 lanes.
const SCALAR_CEILING: &str = "f32 coherent rays";
const LANE_CEILING: &str = "f32 coherent rays, AVX2 lanes";

/// (grid edge, label, samples per second on one core) of the sampling ceiling.
fn ceilings() -> Vec<(usize, String, f64)> {
    let mut out = Vec::new();
    for n in [128, 256] {
        let mut rng = Rng(7);
        let f: Vec<f32> = (0..n * n * n).map(|_| rng.next_f32()).collect();
        let u: Vec<u8> = f.iter().map(|&x| (x * 255.0) as u8).collect();
        out.push((n, SCALAR_CEILING.into(), ceiling(&f, n, true, false)));
        out.push((n, LANE_CEILING.into(), ceiling(&f, n, true, true)));
        out.push((
            n,
            "f32 random positions".into(),
            ceiling(&f, n, false, false),
        ));
        out.push((n, "u8 coherent rays".into(), ceiling(&u, n, true, false)));
        out.push((
            n,
            "u8 coherent rays, AVX2 lanes".into(),
            ceiling(&u, n, true, true),
        ));
        out.push((
            n,
            "u8 random positions".into(),
            ceiling(&u, n, false, false),
        ));
        for (_, label, s) in &out[out.len() - 6..] {
            eprintln!("bench: ceiling {n}^3 {label}: {:.1} Msamples/s", s / 1e6);
        }
    }
    out
}

/// The frame-writing table ([`write`]) for the 1-thread equal-error frame: a
/// coarse frame, whose encoding is the largest share of its cost.
fn writing(dir: &Path, runs: usize) -> Result<String> {
    let spec = specs(false)
        .into_iter()
        .find(|s| s.variant == Variant::EqualError && s.threads == 1)
        .ok_or_else(|| Error::usage("bench: no equal-error scene"))?;
    let path = dir.join(format!("{}.toml", spec.slug()));
    let scene = Scene::parse(&path, spec.toml())?;
    let plan = Plan::new(&scene)?;
    let frame = plan.frame(plan.frames[0]);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| Error::usage(format!("thread pool: {e}")))?;
    let renderer = plan.renderer();
    let (film, seconds) = pool.install(|| {
        let _ = renderer.render(&plan.volume, &frame); // excluded: first render
        let t = Instant::now();
        let film = renderer.render(&plan.volume, &frame);
        (film, t.elapsed().as_secs_f64())
    });
    let meta = plan.frame_meta(plan.frames[0], frame.step, seconds);
    crate::tools::bench::write::table(&film, &meta, seconds, runs)
        .map_err(|e| Error::usage(format!("bench: writing: {e}")))
}

/// Runs the bench and prints (and writes `out_dir/bench.md`) the table.
pub fn run(opts: &BenchOptions) -> Result<String> {
    let dir = opts.out_dir.join("scenes");
    std::fs::create_dir_all(&dir).map_err(|e| Error::usage(format!("{}: {e}", dir.display())))?;
    eprintln!("bench: trilinear sampling ceiling (1 core, 128^3 and 256^3)...");
    let ceil = ceilings();
    let mut rows = Vec::new();
    let wanted = |s: &Spec| {
        opts.only
            .as_ref()
            .is_none_or(|o| s.name().contains(o.as_str()))
    };
    for spec in specs(opts.quick).into_iter().filter(wanted) {
        let row = measure(&spec, &dir, opts.runs.max(1))?;
        eprintln!("bench: {:<44} {:>8.4} s", spec.name(), row.median);
        rows.push(row);
    }
    let vtk_version = if opts.vtk {
        match run_vtk(&mut rows, opts.runs.max(1)) {
            Ok(v) => Some(v),
            Err(e) => {
                eprintln!("bench: VTK not measured: {e}");
                None
            }
        }
    } else {
        None
    };
    let mut t = String::new();
    t += &format!(
        "volbatch bench{}: 512x512, Marschner-Lobb on a float32 grid, median of {} renders (first excluded)\n\n",
        if opts.quick { " --quick" } else { "" },
        opts.runs
    );
    t += "| scene | s/frame (median) | min | Msamples/s/core | peak RSS MiB (volume) | VTK s/frame | VTK / volbatch |\n";
    t += "|---|---:|---:|---:|---:|---:|---:|\n";
    for r in &rows {
        let (vtk, ratio) = match r.vtk {
            Some(v) => (format!("{v:.4}"), format!("{:.2}x", v / r.median)),
            None => ("-".into(), "-".into()),
        };
        t += &format!(
            "| {} | {:.4} | {:.4} | {:.1} | {:.0} ({:.0}) | {} | {} |\n",
            r.spec.name(),
            r.median,
            r.min,
            r.samples_per_core() / 1e6,
            r.peak_mib,
            r.volume_mib,
            vtk,
            ratio
        );
    }
    if let Some(v) = vtk_version {
        t += &format!("\nVTK {v} vtkFixedPointVolumeRayCastMapper via scripts/bench_vtk.py, same scene files.\n");
    }
    t += "\nSamples are nominal: every step of each ray through the volume box and clipping (no early termination, no skipping), the same count for both renderers.\n";
    t += "\nTrilinear sampling ceiling, 1 core (Trilinear::sample in a bare loop; AVX2 lanes: eight samples of a ray per call, as the renderer takes them):\n\n| grid | access | Msamples/s |\n|---|---|---:|\n";
    for (n, label, s) in &ceil {
        t += &format!("| {n}^3 | {label} | {:.1} |\n", s / 1e6);
    }
    if let Some(every) = rows.iter().find(|r| r.spec.variant == Variant::EverySample) {
        // The sampler the renderer uses: the lanes where this CPU has them.
        let label = if crate::simd::avx2() {
            LANE_CEILING
        } else {
            SCALAR_CEILING
        };
        let c = ceil
            .iter()
            .find(|(n, l, _)| *n == every.spec.n && l == label)
            .map_or(f64::NAN, |c| c.2);
        t += &format!(
            "\nRenderer share of the {label} ceiling ({}, every sample taken): {:.1} / {:.1} Msamples/s/core = {:.0}%\n",
            every.spec.name(),
            every.samples_per_core() / 1e6,
            c / 1e6,
            100.0 * every.samples_per_core() / c
        );
    }
    t += &format!(
        "\nMacrocell size: accel::SIZE = {}\n",
        crate::volume::macrocells::SIZE
    );
    if opts
        .only
        .as_ref()
        .is_none_or(|o| "writing".contains(o.as_str()))
    {
        eprintln!("bench: writing a frame...");
        t += &writing(&dir, opts.runs.max(1))?;
    }
    if opts
        .only
        .as_ref()
        .is_none_or(|o| "once per volume".contains(o.as_str()))
    {
        eprintln!("bench: work once per volume...");
        t += &crate::tools::bench::prep::table(opts.runs.max(1))
            .map_err(|e| Error::usage(format!("bench: once per volume: {e}")))?;
    }
    if opts
        .only
        .as_ref()
        .is_none_or(|o| "split frame".contains(o.as_str()))
    {
        eprintln!("bench: split frame...");
        t += &split::table(&dir, opts.runs.max(1))
            .map_err(|e| Error::usage(format!("bench: split frame: {e}")))?;
    }
    if opts.scaling {
        eprintln!("bench: scaling with volume size...");
        t += &scaling::table(&dir, opts.runs.max(1))
            .map_err(|e| Error::usage(format!("bench: scaling: {e}")))?;
    }
    if opts.beyond_memory {
        eprintln!("bench: beyond the memory limit...");
        t += &paged::table(&dir).map_err(|e| Error::usage(format!("bench: beyond memory: {e}")))?;
    }
    if opts.mitsuba {
        t += &mitsuba::table(&opts.out_dir)?;
    }
    let md = opts.out_dir.join("bench.md");
    std::fs::write(&md, &t).map_err(|e| Error::usage(format!("{}: {e}", md.display())))?;
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_scenes_parse_and_plan() {
        let dir = std::env::temp_dir();
        for s in specs(true) {
            let small = Spec { n: 16, ..s };
            let scene = Scene::parse(&dir.join("bench.toml"), small.toml()).unwrap();
            Plan::new(&scene).unwrap();
        }
    }

    #[test]
    fn median_of_odd_and_even() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
