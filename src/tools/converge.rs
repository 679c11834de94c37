//! `volbatch converge scene.toml [--frame N]`: error against run time, per integrator.
//!
//! Renders one frame of a scene with every integrator over a ladder of steps (and, for
//! `adaptive`, of tolerances), times each (median of several runs), measures the error
//! (RMSE and max over R, G, B, A) against the `reference` integrator (whose shadow rays are
//! converged, so it shares no approximation under test), the share of pixels whose error is
//! within `adaptive`'s estimate ([`coverage`]), and reports the
//! observed convergence order (the least-squares slope of log RMSE against log step, as in
//! Etiene, Kirby, Silva 2014) next to the expected one. Writes `converge.csv` to the output
//! directory and prints the table; `scripts/plot_converge.py` plots the CSV (log-log error
//! against time, one line per integrator). See docs/accuracy.md.
//!
//! For `model = "multiple-scattering"` the ladder is of paths per pixel instead ([`run`]
//! with [`ConvergeOptions::spp`]): RMSE against the same scene at many more paths with
//! another seed, the slope of log RMSE against log paths (expected -0.5), and the coverage
//! of the standard-error channel `E` at one and two standard errors ([`error_coverage`]).

use crate::error::{Error, Result};
use crate::plan::Plan;
use crate::render::film::Film;
use crate::render::settings::{Integrator, OpticalModel};
use crate::scene::Scene;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

/// What to measure.
#[derive(Clone, Debug)]
pub struct ConvergeOptions {
    pub scene: PathBuf,
    pub frame: Option<i64>,
    /// Where the CSV goes (default `out/converge/<scene name>`).
    pub out_dir: Option<PathBuf>,
    /// Fixed-step ladder, in voxels.
    pub steps: Vec<f64>,
    /// `adaptive` ladder.
    pub tolerances: Vec<f64>,
    /// The largest step of `adaptive`, in voxels.
    pub adaptive_step: f64,
    /// Timed runs per point (the median is reported).
    pub runs: usize,
    pub integrators: Vec<Integrator>,
    /// Also time and measure VTK (scripts/vtk_render.py) at each step of the ladder.
    pub vtk: bool,
    /// Multiple scattering: the ladder of paths per pixel.
    pub spp: Vec<u32>,
    /// Multiple scattering: paths per pixel of the reference (default 16 times the most of
    /// the ladder).
    pub reference_spp: Option<u32>,
}

impl ConvergeOptions {
    pub fn new(scene: PathBuf) -> Self {
        ConvergeOptions {
            scene,
            frame: None,
            out_dir: None,
            steps: vec![4.0, 2.0, 1.0, 0.5, 0.25, 0.125],
            tolerances: vec![3e-2, 1e-2, 3e-3, 1e-3, 3e-4, 1e-4],
            adaptive_step: 2.0,
            runs: 3,
            integrators: vec![
                Integrator::Riemann,
                Integrator::Exact,
                Integrator::Preintegrated,
                Integrator::Adaptive,
            ],
            vtk: false,
            spp: vec![4, 16, 64, 256, 1024],
            reference_spp: None,
        }
    }
}

/// One measured point.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    /// `riemann`, `exact`, ... or `vtk`.
    pub integrator: String,
    pub step_voxels: f64,
    /// `adaptive` only.
    pub tolerance: Option<f64>,
    pub seconds: f64,
    pub rmse: f64,
    pub max: f64,
    /// `adaptive`: RMS of the per-pixel error estimate (the `E` channel).
    pub estimate_rms: Option<f64>,
    /// `adaptive`: the share of the pixels whose true error is within the estimate
    /// ([`coverage`]); multiple scattering: within one standard error ([`error_coverage`]).
    pub coverage: Option<f64>,
    /// Multiple scattering: paths per pixel.
    pub spp: Option<u32>,
    /// Multiple scattering: the share within two standard errors ([`error_coverage`]).
    pub coverage_2se: Option<f64>,
}

/// The convergence order an integrator is expected to show on a smooth field.
pub fn expected_order(name: &str) -> &'static str {
    match name {
        "riemann" | "vtk" => "1",
        "exact" | "preintegrated" | "reference" => "2",
        "adaptive" => "1 (in tol)",
        "multiple-scattering" => "-0.5 (in paths)",
        _ => "?",
    }
}

/// The result of a run.
#[derive(Clone, Debug)]
pub struct Report {
    pub scene: String,
    pub reference_seconds: f64,
    pub points: Vec<Point>,
    /// Observed order per integrator (slope of log RMSE against log step, or log tolerance).
    pub orders: Vec<(String, f64)>,
    /// For each adaptive point: time over the time `exact` needs for the same RMSE
    /// (interpolated log-log on the exact ladder; true when extrapolated below its smallest
    /// error), when that RMSE is not above the ladder.
    pub adaptive_vs_exact: Vec<(f64, Option<(f64, bool)>)>,
    /// Where the CSV was written.
    pub csv: PathBuf,
    /// Multiple scattering: the reference's paths per pixel and the RMS of its `E`.
    pub reference_paths: Option<(u32, f64)>,
}

fn median_time(runs: usize, mut f: impl FnMut() -> Film) -> (f64, Film) {
    let mut times = Vec::new();
    let mut film = None;
    for _ in 0..runs.max(1) {
        let start = Instant::now();
        let f = f();
        times.push(start.elapsed().as_secs_f64());
        film = Some(f);
    }
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    (times[times.len() / 2], film.unwrap())
}

/// f32 rounding of a pixel: true errors within this of the estimate count as within it.
pub const ROUNDING: f64 = 1e-7;

/// The share of the pixels of `film` the volume reaches (the reference's alpha above 0, or,
/// for the emission-only model, whose alpha is 0, an estimate above 0) whose true error
/// (largest over R, G, B, A against `reference`) is at most the estimate `E` plus
/// [`ROUNDING`]; None without an estimate or without such pixels.
pub fn coverage(film: &Film, reference: &Film) -> Option<f64> {
    let estimate = film.error()?;
    let (mut covered, mut n) = (0usize, 0usize);
    for ((p, q), e) in film.pixels.iter().zip(&reference.pixels).zip(estimate) {
        let err = (0..4)
            .map(|k| (p.rgba[k] as f64 - q.rgba[k] as f64).abs())
            .fold(0.0, f64::max);
        if !(q.rgba[3] > 0.0 || e > 0.0) {
            continue;
        }
        n += 1;
        covered += (err <= e as f64 + ROUNDING) as usize;
    }
    (n > 0).then(|| covered as f64 / n as f64)
}

/// The shares of the pixels the medium reaches (an `E` above 0 in either film, or the
/// reference's alpha above 0) whose error (largest over R, G, B, A) against `reference` is
/// within one and within two combined standard errors `sqrt(E^2 + E_ref^2)` (the reference
/// is noisy too): about 68% and 95% for Gaussian errors, less where the largest error over
/// the channels is not the channel of the largest `E`. None without such pixels.
pub fn error_coverage(film: &Film, reference: &Film) -> Option<(f64, f64)> {
    let (mut one, mut two, mut n) = (0usize, 0usize, 0usize);
    for (p, q) in film.pixels.iter().zip(&reference.pixels) {
        if !(q.rgba[3] > 0.0 || p.error > 0.0 || q.error > 0.0) {
            continue;
        }
        let err = (0..4)
            .map(|k| (p.rgba[k] as f64 - q.rgba[k] as f64).abs())
            .fold(0.0, f64::max);
        let se = (p.error as f64).hypot(q.error as f64);
        n += 1;
        one += (err <= se + ROUNDING) as usize;
        two += (err <= 2.0 * se + ROUNDING) as usize;
    }
    (n > 0).then(|| (one as f64 / n as f64, two as f64 / n as f64))
}

/// The RMS of a film's error channel (None without one).
fn estimate_rms(film: &Film) -> Option<f64> {
    film.error().map(|e| {
        (e.iter().map(|v| (*v as f64).powi(2)).sum::<f64>() / e.len().max(1) as f64).sqrt()
    })
}

/// RMSE and max abs difference over R, G, B, A.
pub fn film_error(a: &Film, b: &Film) -> (f64, f64) {
    let (mut sum, mut max, mut n) = (0.0f64, 0.0f64, 0usize);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        for k in 0..4 {
            let d = (p.rgba[k] as f64 - q.rgba[k] as f64).abs();
            let d = if d.is_finite() { d } else { f64::INFINITY };
            sum += d * d;
            max = max.max(d);
            n += 1;
        }
    }
    ((sum / n.max(1) as f64).sqrt(), max)
}

/// The least-squares slope of log y against log x over the points with y > 0.
pub fn loglog_slope(xy: &[(f64, f64)]) -> f64 {
    let pts: Vec<(f64, f64)> = xy
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if pts.len() < 2 {
        return f64::NAN;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    sxy / sxx
}

/// Time `exact` needs for `rmse`, interpolated log-log between its ladder points, or below
/// its smallest error extrapolated log-log from its two finest points (then flagged true).
fn exact_time_at(points: &[Point], rmse: f64) -> Option<(f64, bool)> {
    let mut ex: Vec<&Point> = points
        .iter()
        .filter(|p| p.integrator == "exact" && p.rmse > 0.0)
        .collect();
    ex.sort_by(|a, b| b.rmse.partial_cmp(&a.rmse).unwrap());
    let at = |a: &Point, b: &Point| {
        let f = (rmse.ln() - a.rmse.ln()) / (b.rmse.ln() - a.rmse.ln());
        (a.seconds.ln() + f * (b.seconds.ln() - a.seconds.ln())).exp()
    };
    let inside = ex.windows(2).find_map(|w| {
        let (a, b) = (w[0], w[1]);
        (rmse <= a.rmse && rmse >= b.rmse).then(|| (at(a, b), false))
    });
    match ex.as_slice() {
        [.., a, b] if inside.is_none() && rmse < b.rmse && b.rmse < a.rmse => {
            Some((at(a, b), true))
        }
        _ => inside,
    }
}

/// The step (voxels) of the reference render for a ladder whose finest step is `finest`: a
/// quarter of it, so `reference` (16 sub-segments per step) is `exact` at 1/64 of it. With
/// shadowed single scattering every sub-segment takes a converged shadow ray, so the finest
/// step itself (`exact` at 1/16 of it, whose error is about 1/256 of the finest point's).
/// `reference` never shares the shadow approximation under test: its shadow rays are
/// converged whatever `shadow_method` says.
pub fn reference_step(plan: &Plan, finest: f64) -> f64 {
    let shadowed = plan.render.settings.model == OpticalModel::SingleScattering
        && plan.render.scattering.as_ref().is_some_and(|s| s.shadows);
    if shadowed {
        finest
    } else {
        finest / 4.0
    }
}

/// Runs the measurement and writes the CSV.
pub fn run(opts: &ConvergeOptions) -> Result<Report> {
    let scene = Scene::load(&opts.scene)?;
    let base = Plan::new(&scene)?;
    let frame = opts.frame.unwrap_or(base.frames[0]);
    let name = opts
        .scene
        .file_stem()
        .map_or("scene".into(), |s| s.to_string_lossy().to_string());
    let out_dir = opts
        .out_dir
        .clone()
        .unwrap_or_else(|| PathBuf::from("out/converge").join(&name));
    std::fs::create_dir_all(&out_dir)
        .map_err(|e| Error::output(&out_dir, format!("cannot create: {e}")))?;
    let csv = out_dir.join("converge.csv");
    let report = if base.render.settings.model == OpticalModel::MultipleScattering {
        run_paths(opts, &base, frame, name, csv)?
    } else {
        run_steps(opts, &scene, &base, frame, name, csv)?
    };
    let text = to_csv(&report);
    crate::output::write_atomically(&report.csv, |tmp| {
        std::fs::write(tmp, text).map_err(|e| e.to_string())
    })?;
    Ok(report)
}

/// The integrators over the ladder of steps, against `reference`.
fn run_steps(
    opts: &ConvergeOptions,
    scene: &Scene,
    base: &Plan,
    frame: i64,
    name: String,
    csv: PathBuf,
) -> Result<Report> {
    let voxel = base.volume.geometry().min_spacing();
    let render = |integrator: Integrator, step_voxels: f64, tolerance: f64| {
        let mut plan = base.clone();
        plan.render.settings.integrator = integrator;
        plan.render.settings.tolerance = tolerance;
        plan.animation.step = step_voxels * voxel;
        let mut params = plan.frame(frame);
        params.step = step_voxels * voxel;
        let renderer = plan.renderer();
        move || renderer.render(&plan.volume, &params)
    };
    let finest = opts.steps.iter().copied().fold(f64::INFINITY, f64::min);
    let (reference_seconds, reference) = median_time(
        1,
        render(Integrator::Reference, reference_step(base, finest), 1e-3),
    );
    let mut points = Vec::new();
    for &integrator in &opts.integrators {
        let ladder: Vec<(f64, Option<f64>)> = match integrator {
            Integrator::Adaptive => opts
                .tolerances
                .iter()
                .map(|&t| (opts.adaptive_step, Some(t)))
                .collect(),
            _ => opts.steps.iter().map(|&s| (s, None)).collect(),
        };
        for (step, tolerance) in ladder {
            let (seconds, film) = median_time(
                opts.runs,
                render(integrator, step, tolerance.unwrap_or(1e-3)),
            );
            let (rmse, max) = film_error(&film, &reference);
            points.push(Point {
                integrator: integrator.name().into(),
                step_voxels: step,
                tolerance,
                seconds,
                rmse,
                max,
                estimate_rms: estimate_rms(&film),
                coverage: coverage(&film, &reference),
                spp: None,
                coverage_2se: None,
            });
        }
    }
    if opts.vtk {
        points.extend(vtk_points(opts, scene, frame, &reference)?);
    }
    let mut orders = Vec::new();
    let mut names: Vec<String> = Vec::new();
    for p in &points {
        if !names.contains(&p.integrator) {
            names.push(p.integrator.clone());
        }
    }
    for n in &names {
        let xy: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| &p.integrator == n)
            .map(|p| (p.tolerance.unwrap_or(p.step_voxels), p.rmse))
            .collect();
        orders.push((n.clone(), loglog_slope(&xy)));
    }
    let adaptive_vs_exact = points
        .iter()
        .filter(|p| p.integrator == "adaptive")
        .map(|p| {
            (
                p.tolerance.unwrap_or(0.0),
                exact_time_at(&points, p.rmse).map(|(t, beyond)| (p.seconds / t, beyond)),
            )
        })
        .collect();
    Ok(Report {
        scene: name,
        reference_seconds,
        points,
        orders,
        adaptive_vs_exact,
        csv,
        reference_paths: None,
    })
}

/// Multiple scattering over the ladder of paths per pixel (without `target_error`, so every
/// pixel takes them all), against the reference at `reference_spp` with the seed after the
/// scene's: its noise is independent of the ladder's, and at 16 times the ladder's most
/// paths its mean-square error is 1/16 of the last point's (the RMSE of that point reads
/// at most 3% high; the table prints the reference's RMS `E`).
fn run_paths(
    opts: &ConvergeOptions,
    base: &Plan,
    frame: i64,
    name: String,
    csv: PathBuf,
) -> Result<Report> {
    let most = opts.spp.iter().copied().max().unwrap_or(1);
    let reference_spp = opts.reference_spp.unwrap_or(most.saturating_mul(16));
    if opts.spp.is_empty() || opts.spp.contains(&0) || reference_spp == 0 {
        return Err(Error::usage(
            "--spp and --reference-spp: give positive paths per pixel, e.g. --spp 4,16,64",
        ));
    }
    let render = |spp: u32, seed_offset: u64| {
        let mut plan = base.clone();
        if let Some(paths) = plan
            .render
            .scattering
            .as_mut()
            .and_then(|s| s.paths.as_mut())
        {
            paths.spp = spp;
            paths.seed = paths.seed.wrapping_add(seed_offset);
            paths.target_error = None;
        }
        let params = plan.frame(frame);
        let renderer = plan.renderer();
        move || renderer.render(&plan.volume, &params)
    };
    let (reference_seconds, reference) = median_time(1, render(reference_spp, 1));
    let mut points = Vec::new();
    for &spp in &opts.spp {
        let (seconds, film) = median_time(opts.runs, render(spp, 0));
        let (rmse, max) = film_error(&film, &reference);
        let within = error_coverage(&film, &reference);
        points.push(Point {
            integrator: "multiple-scattering".into(),
            step_voxels: 0.0,
            tolerance: None,
            seconds,
            rmse,
            max,
            estimate_rms: estimate_rms(&film),
            coverage: within.map(|c| c.0),
            spp: Some(spp),
            coverage_2se: within.map(|c| c.1),
        });
    }
    let xy: Vec<(f64, f64)> = points
        .iter()
        .map(|p| (p.spp.unwrap_or(0) as f64, p.rmse))
        .collect();
    Ok(Report {
        scene: name,
        reference_seconds,
        orders: vec![("multiple-scattering".into(), loglog_slope(&xy))],
        points,
        adaptive_vs_exact: Vec::new(),
        csv,
        reference_paths: Some((reference_spp, estimate_rms(&reference).unwrap_or(0.0))),
    })
}

/// The Python of `scripts/setup`'s venv (which has VTK), run from the repository root; None
/// when the script fails or prints no venv with a `bin/python`.
pub fn vtk_python() -> Option<PathBuf> {
    let out = std::process::Command::new("bash")
        .arg("scripts/setup")
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()).join("bin/python"))
        .filter(|p| p.exists())
}

/// VTK at each step of the ladder, through scripts/vtk_render.py on a copy of the scene
/// with `[render] step` replaced (skipped with a note when VTK is not installed).
fn vtk_points(
    opts: &ConvergeOptions,
    scene: &Scene,
    frame: i64,
    reference: &Film,
) -> Result<Vec<Point>> {
    let Some(python) = vtk_python() else {
        eprintln!(
            "volbatch converge: --vtk: scripts/setup found no Python with VTK; VTK points skipped"
        );
        return Ok(Vec::new());
    };
    let mut table: toml::Table = scene
        .text
        .parse()
        .map_err(|e| Error::usage(format!("{e}")))?;
    let mut out = Vec::new();
    for &step in &opts.steps {
        let render = table
            .entry("render")
            .or_insert(toml::Value::Table(Default::default()));
        if let Some(r) = render.as_table_mut() {
            r.insert("step".into(), toml::Value::Float(step));
            r.insert("step_unit".into(), toml::Value::String("voxel".into()));
        }
        let copy = scene
            .base_dir()
            .join(format!(".converge-vtk-{}.toml", std::process::id()));
        let exr = std::env::temp_dir().join(format!("converge-vtk-{}.exr", std::process::id()));
        std::fs::write(&copy, toml::to_string(&table).unwrap_or_default())
            .map_err(|e| Error::output(&copy, e.to_string()))?;
        let mut times = Vec::new();
        let mut ok = true;
        for _ in 0..opts.runs.max(1) {
            let start = Instant::now();
            let status = std::process::Command::new(&python)
                .args(["scripts/vtk_render.py"])
                .arg(&copy)
                .args(["--frame", &frame.to_string(), "-o"])
                .arg(&exr)
                .status();
            times.push(start.elapsed().as_secs_f64());
            ok &= status.is_ok_and(|s| s.success());
        }
        let _ = std::fs::remove_file(&copy);
        if !ok {
            eprintln!("volbatch converge: --vtk: VTK cannot render this scene; VTK points skipped");
            return Ok(out);
        }
        let img = crate::output::read_exr(&exr)?;
        let film = film_from_exr(&img);
        let _ = std::fs::remove_file(&exr);
        times.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let (rmse, max) = film_error(&film, reference);
        out.push(Point {
            integrator: "vtk".into(),
            step_voxels: step,
            tolerance: None,
            seconds: times[times.len() / 2],
            rmse,
            max,
            estimate_rms: None,
            coverage: None,
            spp: None,
            coverage_2se: None,
        });
    }
    Ok(out)
}

fn film_from_exr(img: &crate::output::ExrImage) -> Film {
    let ch = |n: &str| {
        img.channel(n)
            .map(<[f32]>::to_vec)
            .unwrap_or_else(|| vec![0.0; img.width * img.height])
    };
    let (r, g, b, a) = (ch("R"), ch("G"), ch("B"), ch("A"));
    Film {
        width: img.width as u32,
        height: img.height as u32,
        pixels: (0..r.len())
            .map(|i| crate::render::film::Pixel {
                rgba: [r[i], g[i], b[i], a[i]],
                depth: 0.0,
                error: 0.0,
            })
            .collect(),
        error_aov: false,
    }
}

pub fn to_csv(r: &Report) -> String {
    let mut s = String::from(
        "scene,integrator,step_voxels,tolerance,seconds,rmse,max,estimate_rms,coverage,spp,coverage_2se\n",
    );
    for p in &r.points {
        let _ = writeln!(
            s,
            "{},{},{},{},{:.6},{:.6e},{:.6e},{},{},{},{}",
            r.scene,
            p.integrator,
            p.step_voxels,
            p.tolerance.map_or(String::new(), |t| t.to_string()),
            p.seconds,
            p.rmse,
            p.max,
            p.estimate_rms.map_or(String::new(), |e| format!("{e:.6e}")),
            p.coverage.map_or(String::new(), |c| format!("{c:.4}")),
            p.spp.map_or(String::new(), |n| n.to_string()),
            p.coverage_2se.map_or(String::new(), |c| format!("{c:.4}"))
        );
    }
    s
}

/// The printed table (Markdown).
pub fn to_table(r: &Report) -> String {
    if let Some(reference) = r.reference_paths {
        return paths_table(r, reference);
    }
    let mut s = format!(
        "scene `{}`: reference {:.2} s\n\n",
        r.scene, r.reference_seconds
    );
    s.push_str("| integrator | step (voxels) | tolerance | time (s) | RMSE | max | estimate RMS | coverage |\n|---|---|---|---|---|---|---|---|\n");
    for p in &r.points {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.4} | {:.3e} | {:.3e} | {} | {} |",
            p.integrator,
            p.step_voxels,
            p.tolerance.map_or("".into(), |t| format!("{t:e}")),
            p.seconds,
            p.rmse,
            p.max,
            p.estimate_rms.map_or("".into(), |e| format!("{e:.3e}")),
            p.coverage
                .map_or("".into(), |c| format!("{:.1}%", 100.0 * c))
        );
    }
    s.push_str("\n| integrator | observed order | expected |\n|---|---|---|\n");
    for (n, o) in &r.orders {
        let _ = writeln!(s, "| {n} | {o:.2} | {} |", expected_order(n));
    }
    if !r.adaptive_vs_exact.is_empty() {
        s.push_str("\n| adaptive tolerance | time / exact's time at the same RMSE |\n|---|---|\n");
        for (t, ratio) in &r.adaptive_vs_exact {
            let _ = writeln!(
                s,
                "| {t:e} | {} |",
                match ratio {
                    None => "above exact's range".into(),
                    Some((x, false)) => format!("{x:.2}"),
                    Some((x, true)) =>
                        format!("{x:.2e} (exact extrapolated below its finest step)"),
                }
            );
        }
    }
    s
}

/// [`to_table`] of a multiple-scattering ladder.
fn paths_table(r: &Report, (reference_spp, reference_e): (u32, f64)) -> String {
    let mut s = format!(
        "scene `{}`: reference {reference_spp} paths per pixel (another seed), {:.2} s, RMS standard error {reference_e:.3e}\n\n",
        r.scene, r.reference_seconds
    );
    s.push_str("| paths per pixel | time (s) | RMSE | max | RMS standard error | within 1 se | within 2 se |\n|---|---|---|---|---|---|---|\n");
    let share = |c: Option<f64>| c.map_or("".into(), |c| format!("{:.1}%", 100.0 * c));
    for p in &r.points {
        let _ = writeln!(
            s,
            "| {} | {:.4} | {:.3e} | {:.3e} | {} | {} | {} |",
            p.spp.unwrap_or(0),
            p.seconds,
            p.rmse,
            p.max,
            p.estimate_rms.map_or("".into(), |e| format!("{e:.3e}")),
            share(p.coverage),
            share(p.coverage_2se)
        );
    }
    for (n, o) in &r.orders {
        let _ = writeln!(
            s,
            "\nslope of log RMSE against log paths: {o:.3} ({n}, expected -0.5)"
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pixels with neither alpha nor an estimate do not count (an emission-only frame has no
    /// alpha); the others are covered when the error is at most the estimate.
    #[test]
    fn coverage_counts_the_pixels_the_volume_reaches() {
        use crate::render::film::Pixel;
        let film = |px: &[([f32; 4], f32)], aov| Film {
            width: px.len() as u32,
            height: 1,
            pixels: px
                .iter()
                .map(|&(rgba, error)| Pixel {
                    rgba,
                    depth: f32::INFINITY,
                    error,
                })
                .collect(),
            error_aov: aov,
        };
        let reference = film(
            &[
                ([0.5, 0.0, 0.0, 0.0], 0.0),
                ([0.1; 4], 0.0),
                ([0.0; 4], 0.0),
                ([0.2; 4], 0.0),
            ],
            false,
        );
        let ours = film(
            &[
                ([0.5 + 1e-3, 0.0, 0.0, 0.0], 2e-3), // covered, alpha 0 (emission)
                ([0.1 + 1e-3, 0.1, 0.1, 0.1], 1e-4), // not covered
                ([1e-3, 0.0, 0.0, 0.0], 0.0),        // not reached
                ([0.2; 4], 1e-5),                    // covered, exact
            ],
            true,
        );
        assert_eq!(coverage(&ours, &reference), Some(2.0 / 3.0));
        assert_eq!(coverage(&reference, &reference), None);
    }

    /// Errors are compared with both films' standard errors combined; pixels without an
    /// error in either film and without the reference's alpha do not count.
    #[test]
    fn error_coverage_combines_both_standard_errors() {
        use crate::render::film::Pixel;
        let film = |px: &[(f32, f32, f32)]| Film {
            width: px.len() as u32,
            height: 1,
            pixels: px
                .iter()
                .map(|&(v, a, error)| Pixel {
                    rgba: [v, v, v, a],
                    depth: f32::INFINITY,
                    error,
                })
                .collect(),
            error_aov: true,
        };
        // Combined standard errors 0.05, 0.05, 0.05 (hypot of 0.03 and 0.04), 0.
        let reference = film(&[
            (0.5, 1.0, 0.03),
            (0.5, 1.0, 0.03),
            (0.5, 1.0, 0.03),
            (0.2, 0.0, 0.0),
        ]);
        let ours = film(&[
            (0.54, 1.0, 0.04),
            (0.58, 1.0, 0.04),
            (0.62, 1.0, 0.04),
            (0.2, 0.0, 0.0),
        ]);
        assert_eq!(
            error_coverage(&ours, &reference),
            Some((1.0 / 3.0, 2.0 / 3.0))
        );
        assert_eq!(
            error_coverage(&film(&[(0.2, 0.0, 0.0)]), &film(&[(0.2, 0.0, 0.0)])),
            None
        );
    }

    #[test]
    fn slope_of_a_power_law() {
        let xy: Vec<(f64, f64)> = [1.0, 2.0, 4.0, 8.0]
            .iter()
            .map(|&x| (x, 3.0 * x * x))
            .collect();
        assert!((loglog_slope(&xy) - 2.0).abs() < 1e-12);
        assert!(loglog_slope(&[(1.0, 1.0)]).is_nan());
    }

    #[test]
    fn exact_time_is_interpolated_log_log() {
        let p = |s: f64, r: f64| Point {
            integrator: "exact".into(),
            step_voxels: 1.0,
            tolerance: None,
            seconds: s,
            rmse: r,
            max: r,
            estimate_rms: None,
            coverage: None,
            spp: None,
            coverage_2se: None,
        };
        let pts = vec![p(1.0, 1e-2), p(4.0, 1e-4)];
        let (t, beyond) = exact_time_at(&pts, 1e-3).unwrap();
        assert!((t - 2.0).abs() < 1e-9 && !beyond);
        let (t, beyond) = exact_time_at(&pts, 1e-5).unwrap();
        assert!((t - 8.0).abs() < 1e-9 && beyond);
        assert!(exact_time_at(&pts, 1e-1).is_none());
    }
}
