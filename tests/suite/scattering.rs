//! Single scattering's accuracy: every integrator against a closed form (a homogeneous slab
//! lit along its normal) and against an exact integration of a trilinear Gaussian
//! (`tests/fixtures/accuracy/scatter_exact.exr`, made by `scripts/scatter_reference.py`);
//! `auto`'s choice of shadow method; `converge` against a reference that shares no shadow
//! approximation.

use crate::common::{plan, repo, volbatch};
use volbatch::plan::Plan;
use volbatch::render::film::Film;
use volbatch::render::scatter::ShadowMethod;
use volbatch::render::settings::Integrator;
use volbatch::scene::Scene;
use volbatch::tools::converge::{self, ConvergeOptions};

/// A box of extinction `sigma` spanning [-1, 1]^3 (17^3 grid) lit straight down -z by a
/// directional light of irradiance `e`, seen from +z (orthographic): inside the slab the
/// light and view paths to depth s are both s long.
fn slab(sigma: f64, e: f64, render_keys: &str, scattering_keys: &str) -> String {
    format!(
        r#"
[output]
path = "target/test-scratch/slab.exr"
width = 6
height = 4
[camera]
projection = "orthographic"
position = [0.0, 0.0, 5.0]
parallel_scale = 0.5
[volume.box]
[volume.grid]
dimensions = [17, 17, 17]
[transfer]
color = [[0.0, 0.9, 0.6, 0.3]]
extinction = [[0.0, {sigma}]]
[render]
model = "single-scattering"
early_termination = 0.0
background = [0.2, 0.3, 0.5]
{render_keys}
[[light]]
kind = "directional"
direction = [0.0, 0.0, -1.0]
intensity = {e}
[scattering]
albedo = 0.8
{scattering_keys}
"#
    )
}

/// The slab's closed form (isotropic phase 1/(4 pi), albedo 0.8, thickness 2): radiance
/// `w c p E (1 - exp(-4 sigma)) / 2` over the background seen through `exp(-2 sigma)`.
fn slab_truth(sigma: f64, e: f64) -> [f64; 4] {
    let p = 1.0 / (4.0 * std::f64::consts::PI);
    let t = (-2.0 * sigma).exp();
    let scattered = 0.8 * p * e * (1.0 - (-4.0 * sigma).exp()) / 2.0;
    let c = [0.9, 0.6, 0.3];
    let bg = [0.2, 0.3, 0.5];
    [
        c[0] * scattered + bg[0] * t,
        c[1] * scattered + bg[1] * t,
        c[2] * scattered + bg[2] * t,
        1.0 - t,
    ]
}

/// The largest channel difference of `film` from `want` at every pixel.
fn worst(film: &Film, want: [f64; 4]) -> f64 {
    film.pixels
        .iter()
        .flat_map(|p| (0..4).map(move |k| (p.rgba[k] as f64 - want[k]).abs()))
        .fold(0.0, f64::max)
}

fn render(plan: &Plan) -> Film {
    plan.renderer().render(&plan.volume, &plan.frame(0))
}

#[test]
fn reference_matches_the_slab_closed_form() {
    let (sigma, e) = (1.1, 6.0);
    for method in ["auto", "rays"] {
        let p = plan(&slab(
            sigma,
            e,
            "integrator = \"reference\"\nstep = 0.25",
            &format!("shadow_method = \"{method}\""),
        ));
        let err = worst(&render(&p), slab_truth(sigma, e));
        eprintln!("reference, {method}: error {err:.2e}");
        assert!(err < 1e-6, "{method}: {err:e}");
    }
}

/// `adaptive` with its largest step 4 voxels, on the grid (shadow rays in closed form per
/// cell) and on the analytic field (step-controlled shadow rays, which get half the
/// tolerance): the error is within the tolerance and within 2x the estimate.
#[test]
fn adaptive_meets_its_tolerance_on_the_slab() {
    let (sigma, e) = (1.1, 6.0);
    for evaluate in ["grid", "analytic"] {
        for tol in [1e-3, 1e-4, 1e-5] {
            let text = slab(
                sigma,
                e,
                &format!("integrator = \"adaptive\"\nstep = 4.0\ntolerance = {tol}"),
                "",
            )
            .replace(
                "[volume.box]",
                &format!("[volume]\nevaluate = \"{evaluate}\"\n[volume.box]"),
            );
            let film = render(&plan(&text));
            let err = worst(&film, slab_truth(sigma, e));
            let estimate = film.error().unwrap().into_iter().fold(0.0f32, f32::max);
            eprintln!(
                "adaptive, {evaluate}, tol {tol:e}: error {err:.2e}, estimate {estimate:.2e}"
            );
            assert!(err <= tol, "{evaluate}, tolerance {tol}: error {err:e}");
            assert!(
                err <= 2.0 * estimate as f64 + 1e-7,
                "{err:e} > 2 x estimate {estimate:e}"
            );
        }
    }
}

/// On the slab, shadow rays at any step are exact (the extinction is constant) while the
/// grid interpolates an exponential: `auto` takes the rays although the grid is cheaper, and
/// says why; a given `volume` is kept, with its estimated error. (The grid's floor in the
/// frame: `exact_converges_with_auto_and_the_given_grid_has_a_floor`.)
#[test]
fn auto_does_not_take_a_grid_less_accurate_than_the_rays() {
    // Enough pixels that the grid's 32^3 points cost fewer samples than the rays.
    let larger = |text: String| {
        text.replace("width = 6", "width = 40")
            .replace("height = 4", "height = 30")
    };
    let p = plan(&larger(slab(1.1, 6.0, "step = 0.5", "")));
    let choices = p.renderer().shadow_choices(&p.volume, &p.frame(0));
    assert_eq!(choices.len(), 1);
    assert_eq!(choices[0].method, ShadowMethod::Rays, "{choices:?}");
    let e = choices[0].estimate.expect("probed");
    assert!(e.grid > 1e-4 && e.rays < 1e-6, "{e:?}");
    let given = plan(&larger(slab(
        1.1,
        6.0,
        "step = 0.5",
        "shadow_method = \"volume\"",
    )));
    let choices = given
        .renderer()
        .shadow_choices(&given.volume, &given.frame(0));
    assert_eq!(choices[0].method, ShadowMethod::Volume);
    assert!(
        choices[0].why.contains("estimated error"),
        "{}",
        choices[0].why
    );
}

#[test]
fn dry_run_says_which_shadow_method_each_light_gets() {
    let (code, out, err) = volbatch(&["render", "scenes/accuracy_scatter.toml", "--dry-run"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.lines().next().unwrap()).unwrap();
    let shadows = v["shadows"].as_array().expect("a shadows array");
    assert_eq!(shadows.len(), 1);
    assert!(shadows[0]["method"] == "rays" || shadows[0]["method"] == "volume");
    assert!(shadows[0]["why"].as_str().unwrap().starts_with("auto: "));
    assert!(shadows[0]["grid_error"].is_number(), "{v}");
}

#[test]
fn the_job_event_says_which_shadow_method_each_light_gets() {
    let dir = crate::common::scratch("scatter-job-event");
    let pattern = dir.join("f.####.exr");
    let (code, out, err) = volbatch(&[
        "render",
        "scenes/accuracy_scatter.toml",
        "--output",
        pattern.to_str().unwrap(),
        "--progress",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let job: serde_json::Value = out
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .find(|v| v["event"] == "job")
        .expect("a job event");
    let shadows = job["shadows"].as_array().expect("a shadows array");
    assert_eq!(shadows.len(), 1, "{job}");
    assert!(
        shadows[0]["why"].as_str().unwrap().starts_with("auto: "),
        "{job}"
    );
}

#[test]
fn a_given_grid_is_refused_with_adaptive_and_reference() {
    for integrator in ["adaptive", "reference"] {
        let text = slab(
            1.0,
            1.0,
            &format!("integrator = \"{integrator}\""),
            "shadow_method = \"volume\"",
        );
        let e = crate::common::plan_error(&text);
        assert!(
            e.contains("shadow_method = \"volume\" cannot be used"),
            "{e}"
        );
    }
}

// ------------------------------------------------- the exact reference of a trilinear field

/// scenes/accuracy_scatter.toml with `[render]` keys replaced.
fn scatter_plan(integrator: Integrator, step: f64, tolerance: f64, method: ShadowMethod) -> Plan {
    let scene = Scene::load(&repo().join("scenes/accuracy_scatter.toml")).unwrap();
    let mut p = Plan::new(&scene).unwrap();
    p.render.settings.integrator = integrator;
    p.render.settings.tolerance = tolerance;
    p.animation.step = step * p.volume.geometry().min_spacing();
    if let Some(s) = p.render.scattering.as_mut() {
        s.method = method;
    }
    p
}

/// Every 5th pixel of the exact reference image that the volume covers: (x, y, RGBA).
fn exact_pixels() -> Vec<(u32, u32, [f64; 4])> {
    let img = volbatch::output::read_exr(&repo().join("tests/fixtures/accuracy/scatter_exact.exr"))
        .unwrap();
    let ch = |n: &str| img.channel(n).unwrap().to_vec();
    let (r, g, b, a) = (ch("R"), ch("G"), ch("B"), ch("A"));
    (0..img.width * img.height)
        .step_by(5)
        .filter(|&i| a[i] > 0.0)
        .map(|i| {
            let (x, y) = ((i % img.width) as u32, (i / img.width) as u32);
            (x, y, [r[i], g[i], b[i], a[i]].map(|v| v as f64))
        })
        .collect()
}

/// Largest and RMS error (over R, G, B, A) of `plan`'s render of the exact pixels, and the
/// shares of them whose error is within the estimate and within 10x it (when there is one).
fn against_exact(p: &Plan, pixels: &[(u32, u32, [f64; 4])]) -> (f64, f64, Option<(f64, f64)>) {
    let list: Vec<(u32, u32)> = pixels.iter().map(|&(x, y, _)| (x, y)).collect();
    let ours = p.renderer().render_pixels(&p.volume, &p.frame(0), &list);
    let (mut max, mut sum, mut n) = (0.0f64, 0.0f64, 0usize);
    let (mut covered, mut within_10x) = (0usize, 0usize);
    for (o, (_, _, want)) in ours.iter().zip(pixels) {
        let e = (0..4)
            .map(|k| (o.rgba[k] as f64 - want[k]).abs())
            .fold(0.0, f64::max);
        max = max.max(e);
        sum += (0..4)
            .map(|k| (o.rgba[k] as f64 - want[k]).powi(2))
            .sum::<f64>();
        n += 4;
        covered += (e <= o.error as f64 + 1e-7) as usize;
        within_10x += (e <= 10.0 * o.error as f64 + 1e-7) as usize;
    }
    let share = |k: usize| k as f64 / pixels.len() as f64;
    let coverage = (p.render.settings.integrator == Integrator::Adaptive)
        .then(|| (share(covered), share(within_10x)));
    (max, (sum / n as f64).sqrt(), coverage)
}

#[test]
fn reference_matches_the_exact_integration_of_a_trilinear_field() {
    let pixels = exact_pixels();
    let p = scatter_plan(Integrator::Reference, 1.0, 1e-3, ShadowMethod::Auto);
    let (max, rmse, _) = against_exact(&p, &pixels);
    eprintln!("reference at 1 voxel: max {max:.2e}, RMSE {rmse:.2e}");
    assert!(max < 2e-6, "max {max:e}");
}

/// `adaptive` at a largest step of 4 voxels: the largest error is within 2x the tolerance
/// (1.0-1.5x measured at 1e-4 and 1e-5, docs/accuracy.md), and the estimate is within 10x
/// of the error at 85 % of the pixels or more (it under-reports here: docs/accuracy.md).
#[test]
fn adaptive_meets_its_tolerance_against_the_exact_integration() {
    let pixels = exact_pixels();
    for tol in [1e-3, 1e-4, 1e-5] {
        let p = scatter_plan(Integrator::Adaptive, 4.0, tol, ShadowMethod::Auto);
        let (max, rmse, coverage) = against_exact(&p, &pixels);
        let (covered, within_10x) = coverage.unwrap();
        eprintln!(
            "adaptive tol {tol:e}: max {max:.2e}, RMSE {rmse:.2e}, within the estimate {:.1}%, \
             within 10x it {:.1}%",
            100.0 * covered,
            100.0 * within_10x
        );
        assert!(max <= 2.0 * tol, "tolerance {tol}: max {max:e}");
        assert!(within_10x >= 0.85, "tolerance {tol}: {within_10x}");
    }
}

/// `exact`'s error falls at second order with the step when `auto` chooses; the fixed
/// transmittance grid, given, leaves a floor.
#[test]
fn exact_converges_with_auto_and_the_given_grid_has_a_floor() {
    let pixels = exact_pixels();
    let rmse = |method, step| {
        against_exact(
            &scatter_plan(Integrator::Exact, step, 1e-3, method),
            &pixels,
        )
        .1
    };
    let auto: Vec<f64> = [1.0, 0.5, 0.25]
        .iter()
        .map(|&s| rmse(ShadowMethod::Auto, s))
        .collect();
    let grid: Vec<f64> = [1.0, 0.5, 0.25]
        .iter()
        .map(|&s| rmse(ShadowMethod::Volume, s))
        .collect();
    eprintln!("exact RMSE at 1, 0.5, 0.25 voxel: auto {auto:?}, volume {grid:?}");
    assert!(auto[0] / auto[2] > 10.0, "auto {auto:?}");
    assert!(grid[0] / grid[2] < 2.0, "volume {grid:?}");
}

/// `converge` of a deliberately biased method (the fixed grid) reports its floor: its
/// reference is not the grid.
#[test]
fn converge_shows_the_bias_of_the_fixed_grid() {
    let dir = crate::common::scratch("converge_bias");
    let scene = std::fs::read_to_string(repo().join("scenes/accuracy_scatter.toml"))
        .unwrap()
        .replace("width = 64", "width = 16")
        .replace("height = 48", "height = 12");
    let order = |method: &str| {
        let path = repo().join(format!("scenes/.converge-bias-{method}.toml"));
        std::fs::write(
            &path,
            scene.replace(
                "[scattering]",
                &format!("[scattering]\nshadow_method = \"{method}\""),
            ),
        )
        .unwrap();
        let mut opts = ConvergeOptions::new(path.clone());
        opts.out_dir = Some(dir.join(method));
        opts.steps = vec![1.0, 0.5, 0.25];
        opts.integrators = vec![Integrator::Exact];
        opts.runs = 1;
        let report = converge::run(&opts);
        let _ = std::fs::remove_file(&path);
        let report = report.unwrap();
        eprintln!("{}", converge::to_table(&report));
        report.orders[0].1
    };
    let (grid, rays) = (order("volume"), order("rays"));
    assert!(grid < 0.5, "observed order with the grid {grid}");
    assert!(rays > 1.5, "observed order with rays {rays}");
}
