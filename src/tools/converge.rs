//! `volbatch converge scene.toml [--frame N]`: error against run time, per integrator.
//!
//! Renders one frame of a scene with every integrator over a ladder of steps (and, for
//! `adaptive`, of tolerances), times each (median of several runs), measures the error
//! (RMSE and max over R, G, B, A) against the `reference` integrator, and reports the
//! observed convergence order (the least-squares slope of log RMSE against log step, as in
//! Etiene, Kirby, Silva 2014) next to the expected one. Writes `converge.csv` and
//! `converge.png` (log-log error against time, one line per integrator) to the output
//! directory and prints the table. See docs/accuracy.md.

use crate::error::{Error, Result};
use crate::plan::Plan;
use crate::render::film::Film;
use crate::render::settings::Integrator;
use crate::scene::Scene;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to measure.
#[derive(Clone, Debug)]
pub struct ConvergeOptions {
    pub scene: PathBuf,
    pub frame: Option<i64>,
    /// Where the CSV and PNG go (default `out/converge/<scene name>`).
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
}

/// The convergence order an integrator is expected to show on a smooth field.
pub fn expected_order(name: &str) -> &'static str {
    match name {
        "riemann" | "vtk" => "1",
        "exact" | "preintegrated" | "reference" => "2",
        "adaptive" => "1 (in tol)",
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

/// Runs the measurement and writes the CSV and PNG.
pub fn run(opts: &ConvergeOptions) -> Result<Report> {
    let scene = Scene::load(&opts.scene)?;
    let base = Plan::new(&scene)?;
    let frame = opts.frame.unwrap_or(base.frames[0]);
    let voxel = base.volume.geometry().min_spacing();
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
    let (reference_seconds, reference) =
        median_time(1, render(Integrator::Reference, finest / 4.0, 1e-3));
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
            let estimate_rms = film.error().map(|e| {
                (e.iter().map(|v| (*v as f64).powi(2)).sum::<f64>() / e.len().max(1) as f64).sqrt()
            });
            points.push(Point {
                integrator: integrator.name().into(),
                step_voxels: step,
                tolerance,
                seconds,
                rmse,
                max,
                estimate_rms,
            });
        }
    }
    if opts.vtk {
        points.extend(vtk_points(opts, &scene, frame, &reference)?);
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
    let report = Report {
        scene: name,
        reference_seconds,
        points,
        orders,
        adaptive_vs_exact,
    };
    let csv = out_dir.join("converge.csv");
    std::fs::write(&csv, to_csv(&report))
        .map_err(|e| Error::output(&csv, format!("cannot write: {e}")))?;
    let png = out_dir.join("converge.png");
    plot(&report, &png)?;
    Ok(report)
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
    let mut s =
        String::from("scene,integrator,step_voxels,tolerance,seconds,rmse,max,estimate_rms\n");
    for p in &r.points {
        let _ = writeln!(
            s,
            "{},{},{},{},{:.6},{:.6e},{:.6e},{}",
            r.scene,
            p.integrator,
            p.step_voxels,
            p.tolerance.map_or(String::new(), |t| t.to_string()),
            p.seconds,
            p.rmse,
            p.max,
            p.estimate_rms.map_or(String::new(), |e| format!("{e:.6e}"))
        );
    }
    s
}

/// The printed table (Markdown).
pub fn to_table(r: &Report) -> String {
    let mut s = format!(
        "scene `{}`: reference {:.2} s\n\n",
        r.scene, r.reference_seconds
    );
    s.push_str("| integrator | step (voxels) | tolerance | time (s) | RMSE | max | estimate RMS |\n|---|---|---|---|---|---|---|\n");
    for p in &r.points {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.4} | {:.3e} | {:.3e} | {} |",
            p.integrator,
            p.step_voxels,
            p.tolerance.map_or("".into(), |t| format!("{t:e}")),
            p.seconds,
            p.rmse,
            p.max,
            p.estimate_rms.map_or("".into(), |e| format!("{e:.3e}"))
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

// ------------------------------------------------------------------------------- the plot

/// Line colours, in the order riemann, exact, preintegrated, adaptive, reference, vtk.
pub const COLORS: [(&str, [u8; 3]); 6] = [
    ("riemann", [214, 39, 40]),
    ("exact", [31, 119, 180]),
    ("preintegrated", [44, 160, 44]),
    ("adaptive", [255, 127, 14]),
    ("reference", [148, 103, 189]),
    ("vtk", [0, 0, 0]),
];

/// A 3x5 bitmap font for the tick labels and the legend (rows top down, 3 bits each).
fn glyph(c: char) -> [u8; 5] {
    match c.to_ascii_uppercase() {
        '0' | 'O' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' | 'S' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '-' => [0, 0, 7, 0, 0],
        '.' => [0, 0, 0, 0, 2],
        '(' => [1, 2, 2, 2, 1],
        ')' => [4, 2, 2, 2, 4],
        'A' => [2, 5, 7, 5, 5],
        'B' => [6, 5, 6, 5, 6],
        'C' => [7, 4, 4, 4, 7],
        'D' => [6, 5, 5, 5, 6],
        'E' => [7, 4, 7, 4, 7],
        'F' => [7, 4, 7, 4, 4],
        'G' => [7, 4, 5, 5, 7],
        'H' => [5, 5, 7, 5, 5],
        'I' => [7, 2, 2, 2, 7],
        'K' => [5, 5, 6, 5, 5],
        'L' => [4, 4, 4, 4, 7],
        'M' => [5, 7, 7, 5, 5],
        'N' => [6, 5, 5, 5, 5],
        'P' => [7, 5, 7, 4, 4],
        'R' => [6, 5, 6, 5, 5],
        'T' => [7, 2, 2, 2, 2],
        'U' => [5, 5, 5, 5, 7],
        'V' => [5, 5, 5, 5, 2],
        'W' => [5, 5, 7, 7, 5],
        'X' => [5, 5, 2, 5, 5],
        'Y' => [5, 5, 2, 2, 2],
        _ => [0; 5],
    }
}

struct Canvas {
    w: usize,
    h: usize,
    rgb: Vec<u8>,
}

impl Canvas {
    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let i = 3 * (y as usize * self.w + x as usize);
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    fn rect(&mut self, x: i64, y: i64, w: i64, h: i64, c: [u8; 3]) {
        for yy in y..y + h {
            for xx in x..x + w {
                self.put(xx, yy, c);
            }
        }
    }

    fn line(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: [u8; 3], width: i64) {
        let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
        for k in 0..=n {
            let f = k as f64 / n as f64;
            let (x, y) = (x0 + (x1 - x0) * f, y0 + (y1 - y0) * f);
            self.rect(
                x.round() as i64 - width / 2,
                y.round() as i64 - width / 2,
                width,
                width,
                c,
            );
        }
    }

    /// Text at scale 2 (each glyph 6 x 10 pixels, 8 apart).
    fn text(&mut self, x: i64, y: i64, s: &str, c: [u8; 3]) {
        for (i, ch) in s.chars().enumerate() {
            let g = glyph(ch);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..3 {
                    if bits >> (2 - col) & 1 == 1 {
                        self.rect(x + i as i64 * 8 + col * 2, y + row as i64 * 2, 2, 2, c);
                    }
                }
            }
        }
    }
}

fn decade_label(e: i32) -> String {
    format!("1e{e}")
}

/// Error (RMSE) against time, log-log, one line per integrator; decades labelled on both
/// axes, a legend at the top right.
pub fn plot(r: &Report, path: &Path) -> Result<()> {
    let (w, h) = (820usize, 560usize);
    let mut cv = Canvas {
        w,
        h,
        rgb: vec![255; w * h * 3],
    };
    let (left, right, top, bottom) = (80.0, 200.0, 30.0, 60.0);
    let pts: Vec<&Point> = r
        .points
        .iter()
        .filter(|p| p.rmse > 0.0 && p.seconds > 0.0)
        .collect();
    let lx = |p: &Point| p.seconds.log10();
    let ly = |p: &Point| p.rmse.log10();
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in &pts {
        x0 = x0.min(lx(p));
        x1 = x1.max(lx(p));
        y0 = y0.min(ly(p));
        y1 = y1.max(ly(p));
    }
    if pts.is_empty() {
        (x0, x1, y0, y1) = (-3.0, 0.0, -6.0, 0.0);
    }
    let (x0, x1, y0, y1) = (
        x0.floor(),
        x1.ceil().max(x0.floor() + 1.0),
        y0.floor(),
        y1.ceil().max(y0.floor() + 1.0),
    );
    let (pw, ph) = (w as f64 - left - right, h as f64 - top - bottom);
    let to_px = |x: f64, y: f64| {
        (
            left + (x - x0) / (x1 - x0) * pw,
            top + (y1 - y) / (y1 - y0) * ph,
        )
    };
    let grey = [200, 200, 200];
    let black = [0, 0, 0];
    for e in (x0 as i32)..=(x1 as i32) {
        let (px, _) = to_px(e as f64, y0);
        cv.line((px, top), (px, top + ph), grey, 1);
        let label = decade_label(e);
        cv.text(
            px as i64 - 4 * label.len() as i64,
            (top + ph + 8.0) as i64,
            &label,
            black,
        );
    }
    for e in (y0 as i32)..=(y1 as i32) {
        let (_, py) = to_px(x0, e as f64);
        cv.line((left, py), (left + pw, py), grey, 1);
        let label = decade_label(e);
        cv.text(
            left as i64 - 8 * label.len() as i64 - 6,
            py as i64 - 5,
            &label,
            black,
        );
    }
    cv.line((left, top), (left, top + ph), black, 2);
    cv.line((left, top + ph), (left + pw, top + ph), black, 2);
    cv.text(
        (left + pw / 2.0) as i64 - 40,
        (top + ph + 30.0) as i64,
        "TIME (S)",
        black,
    );
    cv.text(8, 8, "RMSE", black);
    let mut legend_y = top as i64 + 10;
    for (name, color) in COLORS {
        let mut line: Vec<&Point> = pts
            .iter()
            .copied()
            .filter(|p| p.integrator == name)
            .collect();
        if line.is_empty() {
            continue;
        }
        line.sort_by(|a, b| a.seconds.partial_cmp(&b.seconds).unwrap());
        for pair in line.windows(2) {
            if name != "vtk" {
                cv.line(
                    to_px(lx(pair[0]), ly(pair[0])),
                    to_px(lx(pair[1]), ly(pair[1])),
                    color,
                    2,
                );
            }
        }
        for p in &line {
            let (px, py) = to_px(lx(p), ly(p));
            if name == "vtk" {
                cv.line((px - 5.0, py - 5.0), (px + 5.0, py + 5.0), color, 2);
                cv.line((px - 5.0, py + 5.0), (px + 5.0, py - 5.0), color, 2);
            } else {
                cv.rect(px as i64 - 3, py as i64 - 3, 7, 7, color);
            }
        }
        let lx0 = (left + pw + 15.0) as i64;
        cv.rect(lx0, legend_y + 3, 24, 4, color);
        cv.text(lx0 + 30, legend_y, name, black);
        legend_y += 20;
    }
    write_png(path, w, h, &cv.rgb)
}

fn write_png(path: &Path, w: usize, h: usize, rgb: &[u8]) -> Result<()> {
    crate::output::write_atomically(path, |tmp| {
        let file = std::fs::File::create(tmp).map_err(|e| e.to_string())?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(|e| e.to_string())?;
        writer.write_image_data(rgb).map_err(|e| e.to_string())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
        };
        let pts = vec![p(1.0, 1e-2), p(4.0, 1e-4)];
        let (t, beyond) = exact_time_at(&pts, 1e-3).unwrap();
        assert!((t - 2.0).abs() < 1e-9 && !beyond);
        let (t, beyond) = exact_time_at(&pts, 1e-5).unwrap();
        assert!((t - 8.0).abs() < 1e-9 && beyond);
        assert!(exact_time_at(&pts, 1e-1).is_none());
    }
}
