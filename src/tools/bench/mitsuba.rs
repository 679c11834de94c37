//! `volbatch bench --mitsuba`: multiple scattering against Mitsuba 3 at equal error. On
//! scenes of scenes/mitsuba/ at 128x128 and 2 threads, volbatch and Mitsuba's `volpath`
//! (`scalar_rgb`, and `llvm_ad_rgb` where Dr.Jit finds libLLVM) each render a ladder of
//! paths per pixel; the RMSE of each image against a converged volbatch image (whose own
//! noise is subtracted) and the render time give each renderer's cost of an error
//! (time x RMSE^2, constant for Monte Carlo), and so the time each needs for the same RMSE.
//! Each scene's points also go to `<out>/mitsuba/<scene>.csv`, which
//! `scripts/plot_converge.py` plots as error against time.

use crate::error::{Error, Result};
use crate::output::read_exr;
use crate::plan::Plan;
use crate::render::film::seed_statistics;
use crate::scene::Scene;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The scenes measured (relative to the repository root).
const SCENES: [&str; 2] = [
    "scenes/mitsuba/albedo08-isotropic.toml",
    "scenes/mitsuba/albedo099-hg.toml",
];

/// Image size and threads of every render.
const SIZE: u32 = 128;
const THREADS: usize = 2;

/// The reference: this many seeds of [`REFERENCE_SPP`] paths, averaged.
const REFERENCE_SEEDS: u64 = 4;
const REFERENCE_SPP: u32 = 1024;

/// The ladder of paths per pixel (Mitsuba renders each twice, see [`mitsuba_point`]).
const LADDER: [u32; 3] = [16, 64, 256];

/// One render on the ladder.
struct Point {
    renderer: String,
    spp: u32,
    seconds: f64,
    rmse: f64,
}

impl Point {
    /// Seconds for an RMSE of `target`, from this point's time x RMSE^2.
    fn seconds_for(&self, target: f64) -> f64 {
        self.seconds * (self.rmse / target).powi(2)
    }
}

/// A converged image (RGB, row-major) and the mean variance of its pixels' values.
struct Reference {
    rgb: Vec<[f64; 3]>,
    variance: f64,
}

impl Reference {
    /// The RMSE over R, G, B of `rgb` against the true image: the mean square difference
    /// to the reference less the reference's own variance.
    fn rmse(&self, rgb: &[[f64; 3]]) -> f64 {
        let n = (self.rgb.len() * 3) as f64;
        let sq: f64 = self
            .rgb
            .iter()
            .zip(rgb)
            .flat_map(|(a, b)| (0..3).map(move |c| (a[c] - b[c]).powi(2)))
            .sum();
        (sq / n - self.variance).max(0.0).sqrt()
    }
}

/// `scene` at [`SIZE`], with `spp` paths of seed `seed`, its volume source made absolute
/// and its output in `dir`: the scene file written there, and its text.
fn variant(scene: &Path, dir: &Path, spp: u32, seed: u64) -> Result<(PathBuf, String)> {
    let text = std::fs::read_to_string(scene).map_err(|e| Error::input(scene, e.to_string()))?;
    let mut table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| Error::input(scene, e.to_string()))?;
    let base = scene.parent().unwrap_or(Path::new("."));
    let stem = scene.file_stem().unwrap_or_default().to_string_lossy();
    let set = |table: &mut toml::Table, section: &str, key: &str, value: toml::Value| {
        if let Some(t) = table.get_mut(section).and_then(toml::Value::as_table_mut) {
            t.insert(key.into(), value);
        }
    };
    let source = table
        .get("volume")
        .and_then(|v| v.get("source"))
        .and_then(toml::Value::as_str)
        .map(|s| base.join(s));
    if let Some(source) = source {
        let absolute =
            std::fs::canonicalize(&source).map_err(|e| Error::input(&source, e.to_string()))?;
        set(
            &mut table,
            "volume",
            "source",
            absolute.display().to_string().into(),
        );
    }
    let out = dir.join(format!("{stem}-{spp}-{seed}.exr"));
    set(
        &mut table,
        "output",
        "path",
        out.display().to_string().into(),
    );
    set(&mut table, "output", "width", i64::from(SIZE).into());
    set(&mut table, "output", "height", i64::from(SIZE).into());
    set(&mut table, "scattering", "spp", i64::from(spp).into());
    set(&mut table, "scattering", "seed", (seed as i64).into());
    let path = dir.join(format!("{stem}-{spp}-{seed}.toml"));
    let text = table.to_string();
    std::fs::write(&path, &text).map_err(|e| Error::output(&path, e.to_string()))?;
    Ok((path, text))
}

/// volbatch's image (RGB) of `scene` with `spp` paths of seed `seed`, and its render time.
fn volbatch_render(scene: &Path, dir: &Path, spp: u32, seed: u64) -> Result<(Vec<[f64; 3]>, f64)> {
    let (path, text) = variant(scene, dir, spp, seed)?;
    let plan = Plan::new(&Scene::parse(&path, text)?)?;
    let frame = plan.frame(plan.frames[0]);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(THREADS)
        .build()
        .map_err(|e| Error::usage(format!("thread pool: {e}")))?;
    let renderer = plan.renderer();
    let start = Instant::now();
    let film = pool.install(|| renderer.render(&plan.volume, &frame));
    let seconds = start.elapsed().as_secs_f64();
    let rgb = film
        .pixels
        .iter()
        .map(|p| [p.rgba[0] as f64, p.rgba[1] as f64, p.rgba[2] as f64])
        .collect();
    Ok((rgb, seconds))
}

/// The converged volbatch image of `scene`: [`REFERENCE_SEEDS`] seeds (none of the
/// ladder's) averaged, with the variance of the mean from their spread.
fn reference(scene: &Path, dir: &Path) -> Result<Reference> {
    let mut renders = Vec::new();
    for seed in 0..REFERENCE_SEEDS {
        renders.push(volbatch_render(scene, dir, REFERENCE_SPP, 1000 + seed)?.0);
    }
    let stats = seed_statistics(&renders);
    let variance: f64 = stats.iter().flatten().map(|&(_, v)| v).sum();
    Ok(Reference {
        rgb: stats.iter().map(|px| px.map(|(mean, _)| mean)).collect(),
        variance: variance / (stats.len() * 3) as f64,
    })
}

/// Mitsuba's `variant` at `spp`: two seeds of `spp` paths (their mean, 2 spp paths per
/// pixel) in one process, timed by the script per seed; the time is twice the faster seed,
/// so that loading the scene and the LLVM back end's compilation (in the first render) do
/// not count against Mitsuba.
fn mitsuba_point(
    python: &Path,
    scene: &Path,
    dir: &Path,
    variant_name: &str,
    spp: u32,
    reference: &Reference,
) -> std::result::Result<Point, String> {
    let (path, _) = variant(scene, dir, spp, 0).map_err(|e| e.message)?;
    let out = dir.join(format!("mitsuba-{variant_name}-{spp}.exr"));
    let result = std::process::Command::new(python)
        .arg("scripts/mitsuba_render.py")
        .arg(&path)
        .arg("-o")
        .arg(&out)
        .args(["--spp", &spp.to_string(), "--seeds", "2"])
        .args(["--threads", &THREADS.to_string(), "--variant", variant_name])
        .output()
        .map_err(|e| format!("cannot run scripts/mitsuba_render.py: {e}"))?;
    if !result.status.success() {
        let err = String::from_utf8_lossy(&result.stderr);
        let last = err.lines().last().unwrap_or("").to_string();
        return Err(format!(
            "scripts/mitsuba_render.py failed ({}): {last}",
            result.status
        ));
    }
    let image = read_exr(&out).map_err(|e| e.message)?;
    let seconds = image
        .attributes
        .get("seconds")
        .map(|s| s.split_whitespace().filter_map(|t| t.parse::<f64>().ok()))
        .and_then(|t| t.reduce(f64::min))
        .ok_or("the image has no `seconds` attribute")?;
    let channel = |c: &str| {
        image
            .channel(c)
            .map(<[f32]>::to_vec)
            .ok_or(format!("no {c}"))
    };
    let (r, g, b) = (channel("R")?, channel("G")?, channel("B")?);
    let rgb: Vec<[f64; 3]> = (0..r.len())
        .map(|i| [r[i] as f64, g[i] as f64, b[i] as f64])
        .collect();
    Ok(Point {
        renderer: format!("Mitsuba {variant_name}"),
        spp: 2 * spp,
        seconds: 2.0 * seconds,
        rmse: reference.rmse(&rgb),
    })
}

/// The Markdown section of the bench.
pub fn table(out_dir: &Path) -> Result<String> {
    let dir = out_dir.join("mitsuba");
    std::fs::create_dir_all(&dir).map_err(|e| Error::output(&dir, e.to_string()))?;
    let python = crate::tools::converge::vtk_python();
    let mut t = format!(
        "\nMultiple scattering against Mitsuba 3 (`volpath`), {SIZE}x{SIZE}, {THREADS} threads. \
         RMSE over R, G, B against volbatch at {} paths per pixel ({REFERENCE_SEEDS} seeds, its \
         own variance subtracted); \"s for RMSE\" is time x (RMSE / target)^2 at the target, \
         volbatch's RMSE at {} spp:\n\n",
        REFERENCE_SEEDS * REFERENCE_SPP as u64,
        LADDER[LADDER.len() - 1]
    );
    t += "| scene | renderer | spp | s | RMSE | s for RMSE | vs volbatch |\n";
    t += "|---|---|---:|---:|---:|---:|---:|\n";
    for scene in SCENES {
        let scene = Path::new(scene);
        if !scene.is_file() {
            return Err(Error::usage(format!(
                "bench --mitsuba: {} not found (run it from the repository root)",
                scene.display()
            )));
        }
        eprintln!("bench: mitsuba: {}: reference...", scene.display());
        let reference = reference(scene, &dir)?;
        let mut points = Vec::new();
        for spp in LADDER {
            let (rgb, seconds) = volbatch_render(scene, &dir, spp, 0)?;
            points.push(Point {
                renderer: "volbatch".into(),
                spp,
                seconds,
                rmse: reference.rmse(&rgb),
            });
        }
        let target = points[points.len() - 1].rmse;
        let ours = points[points.len() - 1].seconds_for(target);
        let mut notes = Vec::new();
        match &python {
            None => notes.push("Mitsuba not measured: scripts/setup found no Python venv".into()),
            Some(python) => {
                for variant_name in ["scalar_rgb", "llvm_ad_rgb"] {
                    for spp in LADDER {
                        eprintln!(
                            "bench: mitsuba: {} {variant_name} {spp} spp...",
                            scene.display()
                        );
                        match mitsuba_point(python, scene, &dir, variant_name, spp / 2, &reference)
                        {
                            Ok(p) => points.push(p),
                            Err(e) => {
                                notes.push(format!("Mitsuba {variant_name} not measured: {e}"));
                                break;
                            }
                        }
                    }
                }
            }
        }
        let name = scene.file_stem().unwrap_or_default().to_string_lossy();
        let mut csv = String::from("scene,integrator,spp,seconds,rmse\n");
        for p in &points {
            let integrator = p.renderer.to_lowercase().replace(' ', "-");
            csv += &format!(
                "{name},{integrator},{},{:.6},{:.6e}\n",
                p.spp, p.seconds, p.rmse
            );
        }
        let csv_path = dir.join(format!("{name}.csv"));
        std::fs::write(&csv_path, csv).map_err(|e| Error::output(&csv_path, e.to_string()))?;
        for p in &points {
            let needs = p.seconds_for(target);
            t += &format!(
                "| {name} | {} | {} | {:.3} | {:.3e} | {:.3} | {:.1}x |\n",
                p.renderer,
                p.spp,
                p.seconds,
                p.rmse,
                needs,
                needs / ours
            );
        }
        for n in notes {
            t += &format!("\n{name}: {n}\n");
        }
    }
    Ok(t)
}
