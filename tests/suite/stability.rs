//! Stability on stiff and extreme cases (docs/accuracy.md, "Stability guarantees"): every
//! integrator, extinction from 0 to +inf, steps from 1e-6 voxel (1e7 steps on one ray) to
//! 100 voxels, huge and tiny world coordinates, degenerate volumes, cameras inside and on a
//! face, rays parallel to a face, NaN and Inf voxels, vertical transfer-function steps;
//! property tests of the invariants; convergence orders and the error estimate.

use crate::common::{box_scene, plan, render, scratch};
use glam::{DVec3, Vec3};
use libm::erf;
use proptest::prelude::*;
use volbatch::render::film::Film;
use volbatch::render::integrate::{
    march, Accumulator, MarchSettings, PreintegrationTable, Sample, TABLE_RESOLUTION,
};
use volbatch::render::settings::{Integrator, OpticalModel, Order};
use volbatch::transfer::{Opacity, Piecewise, TransferFunction};
use volbatch::volume::{Geometry, Volume, VoxelData};

const BG: [f64; 3] = [0.25, 0.5, 0.75];

pub(crate) fn assert_sane(film: &Film, what: &str) {
    for p in &film.pixels {
        for v in p.rgba {
            assert!(v.is_finite() && v >= 0.0, "{what}: pixel {:?}", p.rgba);
        }
        assert!(p.rgba[3] <= 1.0, "{what}: alpha {}", p.rgba[3]);
        assert!(
            p.error.is_finite() && p.error >= 0.0,
            "{what}: error {}",
            p.error
        );
    }
}

fn model_name(m: OpticalModel) -> &'static str {
    match m {
        OpticalModel::Emission => "emission",
        OpticalModel::Absorption => "absorption",
        OpticalModel::EmissionAbsorption => "emission-absorption",
        OpticalModel::SingleScattering => "single-scattering",
        OpticalModel::MultipleScattering => "multiple-scattering",
    }
}

#[test]
fn extinction_from_zero_to_infinity_every_integrator_and_model() {
    let c = 0.8f64;
    let length = 2.0f64;
    // sigma * dt from 0 to +inf (dt = 0.125 world units at step 0.5 voxel).
    let sigmas = [
        0.0,
        1e-30,
        1e-8,
        1e-4,
        1e-2,
        1.0,
        8.0,
        1e3,
        1e30,
        f64::INFINITY,
    ];
    for &sigma in &sigmas {
        let tf = if sigma.is_infinite() {
            format!("color = [[0.0, {c}, {c}, {c}]]\nopacity = [[0.0, 1.0]]")
        } else {
            format!("color = [[0.0, {c}, {c}, {c}]]\nextinction = [[0.0, {sigma:e}]]")
        };
        for model in [
            OpticalModel::EmissionAbsorption,
            OpticalModel::Emission,
            OpticalModel::Absorption,
        ] {
            for integrator in Integrator::ALL {
                for step in ["step = 0.5", "step = 100.0"] {
                    let keys = format!(
                        "{step}\nintegrator = \"{}\"\nmodel = \"{}\"",
                        integrator.name(),
                        model_name(model)
                    );
                    let film = render(&plan(&box_scene(&tf, &keys, 4, 3)), 0);
                    let what = format!("sigma {sigma:e} {model:?} {} {step}", integrator.name());
                    assert_sane(&film, &what);
                    let t = (-sigma * length).exp();
                    for p in &film.pixels {
                        for (k, bg) in BG.iter().enumerate() {
                            let want = match model {
                                OpticalModel::Emission if sigma.is_infinite() => c,
                                OpticalModel::Emission => bg + c * sigma * length,
                                OpticalModel::Absorption => bg * t,
                                _ => c * (1.0 - t) + bg * t,
                            };
                            let got = p.rgba[k] as f64;
                            assert!(
                                (got - want).abs() <= 1e-5 * want.max(1.0),
                                "{what}: channel {k} {got} want {want}"
                            );
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn zero_extinction_with_emission_colour_shows_exactly_the_background() {
    for integrator in Integrator::ALL {
        let keys = format!("step = 0.37\nintegrator = \"{}\"", integrator.name());
        let film = render(
            &plan(&box_scene(
                "color = [[0.0, 1.0, 1.0, 1.0]]\nextinction = [[0.0, 0.0]]",
                &keys,
                4,
                3,
            )),
            0,
        );
        for p in &film.pixels {
            assert_eq!(p.rgba, [0.25, 0.5, 0.75, 0.0], "{}", integrator.name());
        }
    }
}

/// One ray through 10 voxels of a box with steps of 1e-6 voxel: 10^7 segments.
#[test]
fn ten_million_steps_on_one_ray_stay_accurate() {
    let text = r#"
[output]
path = "target/test-scratch/stability-1e7.exr"
width = 1
height = 1
[camera]
projection = "orthographic"
position = [0.0, 0.0, 5.0]
parallel_scale = 0.5
[volume.box]
value = 1.0
[volume.grid]
dimensions = [11, 11, 11]
[transfer]
color = [[0.0, 0.9, 0.6, 0.3]]
extinction = [[0.0, 0.7]]
[render]
step = 1e-6
early_termination = 0.0
background = [0.25, 0.5, 0.75]
"#;
    let p = plan(text);
    let film = render(&p, 0);
    let t = (-0.7f64 * 2.0).exp();
    let mut worst = 0.0f64;
    for (k, c) in [0.9, 0.6, 0.3].iter().enumerate() {
        let want = c * (1.0 - t) + BG[k] * t;
        worst = worst.max((film.pixels[0].rgba[k] as f64 - want).abs());
    }
    worst = worst.max((film.pixels[0].rgba[3] as f64 - (1.0 - t)).abs());
    eprintln!("1e7 steps: largest error {worst:e}");
    assert!(worst < 1e-4, "{worst}");
    // The same ray in the emission-only limit (sigma tiny): the sum of 1e7 tiny terms.
    let film = render(
        &plan(
            &text
                .replace("0.7]]", "1e-6]]")
                .replace("[render]", "[render]\nmodel = \"emission\""),
        ),
        0,
    );
    let want = BG[0] + 0.9 * 1e-6 * 2.0;
    assert!(
        (film.pixels[0].rgba[0] as f64 - want).abs() < 1e-6,
        "{:?}",
        film.pixels[0]
    );
}

#[test]
fn huge_and_tiny_world_coordinates() {
    // 8 voxels of 1e-6 at 1e7 from the origin; extinction so that tau = 1.6 across.
    let text = r#"
[output]
path = "target/test-scratch/stability-far.exr"
width = 3
height = 3
[camera]
projection = "orthographic"
position = [10000000.000004, 10000000.000004, 10000001.0]
focal_point = [10000000.000004, 10000000.000004, 10000000.0]
parallel_scale = 2e-6
[volume.box]
value = 1.0
[volume.grid]
dimensions = [9, 9, 9]
origin = [10000000.0, 10000000.0, 10000000.0]
spacing = [1e-6, 1e-6, 1e-6]
[transfer]
color = [[0.0, 1.0, 1.0, 1.0]]
extinction = [[0.0, 200000.0]]
[render]
step = 0.5
early_termination = 0.0
background = [0.25, 0.5, 0.75]
"#;
    for integrator in Integrator::ALL {
        let film = render(
            &plan(&text.replace(
                "step = 0.5",
                &format!("step = 0.5\nintegrator = \"{}\"", integrator.name()),
            )),
            0,
        );
        assert_sane(&film, integrator.name());
        let t = (-200000.0f64 * 8e-6).exp();
        let a = film.pixels[4].rgba[3] as f64;
        assert!(
            (a - (1.0 - t)).abs() < 1e-4,
            "{}: alpha {a} want {}",
            integrator.name(),
            1.0 - t
        );
    }
}

fn write_volume(name: &str, dims: [usize; 3], values: Vec<f32>) -> std::path::PathBuf {
    let dir = scratch(name);
    let path = dir.join("v.vti");
    let g = Geometry::new(dims, DVec3::ZERO, DVec3::ONE);
    let v = Volume::new(g, VoxelData::F32(values)).unwrap();
    volbatch::volume::vtk::write_vti(&path, &v, "v").unwrap();
    path
}

fn file_scene(path: &std::path::Path, camera: &str, extra: &str) -> String {
    format!(
        r#"
[output]
path = "target/test-scratch/stability-file.exr"
width = 5
height = 4
[camera]
{camera}
[volume]
source = "{}"
[transfer]
color = [[0.0, 0.2, 0.4, 1.0], [1.0, 1.0, 0.5, 0.2]]
opacity = [[0.0, 0.0], [0.5, 0.0], [0.5, 0.6], [1.0, 1.0]]
[render]
step = 0.5
early_termination = 0.0
background = [0.25, 0.5, 0.75]
{extra}
"#,
        path.display()
    )
}

#[test]
fn degenerate_volumes_nan_inf_voxels_and_vertical_steps() {
    let nan_inf: Vec<f32> = (0..64)
        .map(|i| match i % 7 {
            0 => f32::NAN,
            3 => f32::INFINITY,
            5 => f32::NEG_INFINITY,
            _ => (i % 5) as f32 / 4.0,
        })
        .collect();
    let volumes = [
        (
            "stab-1x1xN",
            [1, 1, 16],
            (0..16).map(|i| i as f32 / 15.0).collect::<Vec<f32>>(),
        ),
        (
            "stab-2x2x2",
            [2, 2, 2],
            vec![0.0, 1.0, 0.5, 0.75, 1.0, 0.0, 0.25, 0.6],
        ),
        ("stab-naninf", [4, 4, 4], nan_inf),
    ];
    let cameras = [
        // Outside, perspective.
        "position = [3.0, 2.5, 8.0]\nfocal_point = [1.5, 1.5, 1.5]",
        // Inside the volume.
        "position = [0.5, 0.5, 0.5]\nfocal_point = [0.5, 0.5, 5.0]\nfov = 90.0",
        // Exactly on a face, looking in.
        "position = [0.5, 0.5, 0.0]\nfocal_point = [0.5, 0.5, 5.0]\nfov = 60.0",
        // Orthographic along a face (rays parallel to the faces x = 0 and y = 0).
        "projection = \"orthographic\"\nposition = [0.0, 0.0, -5.0]\nfocal_point = [0.0, 0.0, 0.0]\nparallel_scale = 0.5",
    ];
    for (name, dims, values) in volumes {
        let path = write_volume(name, dims, values);
        for camera in cameras {
            for integrator in Integrator::ALL {
                for extra in ["", "[shading]"] {
                    if integrator == Integrator::Preintegrated && !extra.is_empty() {
                        continue;
                    }
                    let keys = format!("integrator = \"{}\"\n{extra}", integrator.name());
                    let film = render(&plan(&file_scene(&path, camera, &keys)), 0);
                    assert_sane(
                        &film,
                        &format!("{name} {camera} {} {extra}", integrator.name()),
                    );
                }
            }
        }
    }
}

#[test]
fn camera_inside_and_on_a_face_and_rays_along_a_face_match_the_closed_form() {
    let tf = "color = [[0.0, 1.0, 1.0, 1.0]]\nextinction = [[0.0, 0.9]]";
    // (camera, the length of the centre ray inside the box)
    let cases = [
        ("projection = \"perspective\"\nposition = [0.0, 0.0, 0.0]\nfocal_point = [0.0, 0.0, -1.0]\nfov = 10.0", 1.0),
        ("projection = \"perspective\"\nposition = [0.0, 0.0, 1.0]\nfocal_point = [0.0, 0.0, -1.0]\nfov = 10.0", 2.0),
        ("projection = \"orthographic\"\nposition = [1.0, 0.0, 5.0]\nfocal_point = [1.0, 0.0, 0.0]\nparallel_scale = 1e-9", 2.0),
    ];
    for (camera, length) in cases {
        for integrator in Integrator::ALL {
            let text = box_scene(
                tf,
                &format!("step = 0.5\nintegrator = \"{}\"", integrator.name()),
                1,
                1,
            )
            .replace(
                "projection = \"orthographic\"\nposition = [0.0, 0.0, 5.0]\nparallel_scale = 0.5",
                camera,
            );
            let film = render(&plan(&text), 0);
            assert_sane(&film, camera);
            let a = film.pixels[0].rgba[3] as f64;
            let want = 1.0 - (-0.9f64 * length).exp();
            assert!(
                (a - want).abs() < 1e-5,
                "{camera} {}: alpha {a} want {want}",
                integrator.name()
            );
        }
    }
}

// ------------------------------------------------------------------ convergence and AOV

fn gauss_scene(integrator: Integrator, step: f64, extra: &str) -> String {
    format!(
        r#"
[output]
path = "target/test-scratch/stability-gauss.exr"
width = 12
height = 9
[camera]
projection = "orthographic"
position = [3.0, 2.0, 4.0]
focal_point = [0.0, 0.0, 0.0]
parallel_scale = 0.9
[volume]
evaluate = "analytic"
[volume.gaussian]
sigma = 0.35
[volume.grid]
dimensions = [33, 33, 33]
[transfer]
color = [[0.0, 0.1, 0.2, 0.8], [0.5, 0.9, 0.6, 0.2], [1.0, 1.0, 1.0, 0.9]]
extinction = [[0.0, 0.0], [0.2, 0.5], [0.6, 4.0], [1.0, 8.0]]
[render]
step = {step}
integrator = "{}"
early_termination = 0.0
background = [0.1, 0.1, 0.1]
{extra}
"#,
        integrator.name()
    )
}

fn rmse(a: &Film, b: &Film) -> f64 {
    volbatch::tools::converge::film_error(a, b).0
}

#[test]
fn each_integrator_converges_at_its_expected_order_on_a_smooth_field() {
    let reference = render(&plan(&gauss_scene(Integrator::Reference, 0.03, "")), 0);
    // Steps fine enough to be in the asymptotic range (at 2 voxels riemann still shows
    // slope ~1.4 here).
    let steps = [1.0, 0.5, 0.25, 0.125];
    let mut failures = Vec::new();
    for (integrator, lo, hi) in [
        (Integrator::Riemann, 0.8, 1.3),
        (Integrator::Exact, 1.7, 2.3),
        (Integrator::Preintegrated, 1.7, 2.4),
    ] {
        let xy: Vec<(f64, f64)> = steps
            .iter()
            .map(|&s| {
                (
                    s,
                    rmse(
                        &render(&plan(&gauss_scene(integrator, s, "")), 0),
                        &reference,
                    ),
                )
            })
            .collect();
        let slope = volbatch::tools::converge::loglog_slope(&xy);
        eprintln!("{}: {xy:?} slope {slope:.2}", integrator.name());
        if !(slope > lo && slope < hi) {
            failures.push(format!(
                "{}: slope {slope} not in ({lo}, {hi}): {xy:?}",
                integrator.name()
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
    // Adaptive: the error falls with the tolerance and stays below it.
    let mut last = f64::INFINITY;
    for tol in [1e-2, 1e-3, 1e-4] {
        let e = rmse(
            &render(
                &plan(&gauss_scene(
                    Integrator::Adaptive,
                    4.0,
                    &format!("tolerance = {tol}"),
                )),
                0,
            ),
            &reference,
        );
        eprintln!("adaptive tol {tol}: rmse {e:e}");
        assert!(e < tol && e < last, "tolerance {tol}: rmse {e}");
        last = e;
    }
}

/// Pre-integration with a stiff transfer function (extinction 0 up to the value 0.3, then
/// rising to 2e4 per unit length, the kinks off the old table's nodes) along a ray that
/// grazes the 0.3 contour of a Gaussian (its value linearised per segment misses the peak
/// at coarse steps): the error keeps falling with the step at second order. With the kink
/// between table nodes it was smeared over a bin, and `scenes/accuracy_stiff.toml` showed an
/// error floor (2.3e-3 RMSE from 1 voxel down).
#[test]
fn preintegrated_has_no_error_floor_on_a_stiff_transfer_function() {
    let tf = TransferFunction::new(
        Piecewise::new(&[
            (0.0, [0.1, 0.2, 0.8]),
            (0.5, [0.9, 0.6, 0.2]),
            (1.0, [1.0, 1.0, 0.9]),
        ])
        .unwrap(),
        Opacity::Extinction(
            Piecewise::new(&[
                (0.0, [0.0]),
                (0.3, [0.0]),
                (0.5, [2000.0]),
                (1.0, [20000.0]),
            ])
            .unwrap(),
        ),
    );
    let source = |t: f64| {
        let v = (0.3005 * (-t * t / (2.0 * 0.35 * 0.35)).exp()) as f32;
        let (color, sigma_t) = tf.classify(v);
        Sample {
            color,
            sigma_t,
            value: v,
            step_opacity: f32::NAN,
            source_error: 0.0,
        }
    };
    let ea = OpticalModel::EmissionAbsorption;
    let bg = Vec3::splat(0.1);
    let mut truth = Accumulator::default();
    let reference = MarchSettings {
        integrator: Integrator::Reference,
        ..MarchSettings::exact(ea, Order::FrontToBack, 1e-4, 0.0)
    };
    march(&reference, -1.0, 1.0, &mut truth, source);
    let want = truth.finish(bg).0;
    let errors: Vec<f64> = [0.01, 0.005, 0.0025]
        .iter()
        .map(|&step| {
            let table = PreintegrationTable::build(&tf, ea, step, TABLE_RESOLUTION);
            let s = MarchSettings {
                integrator: Integrator::Preintegrated,
                table: Some(&table),
                ..MarchSettings::exact(ea, Order::FrontToBack, step, 0.0)
            };
            let mut acc = Accumulator::default();
            march(&s, -1.0, 1.0, &mut acc, source);
            let got = acc.finish(bg).0;
            (0..4)
                .map(|k| (got[k] as f64 - want[k] as f64).abs())
                .fold(0.0, f64::max)
        })
        .collect();
    let slope = (errors[0] / errors[2]).log2() / 2.0;
    eprintln!("alpha {}: errors {errors:?}, slope {slope:.2}", want[3]);
    assert!(
        want[3] > 0.05,
        "the ray must see the fringe: alpha {}",
        want[3]
    );
    assert!(slope > 1.5 && errors[2] < 2e-3, "{errors:?}");
}

/// Optical depth along x = (r, 0, z), z from z0 to z1, through exp(-|x|^2 / 2 s^2) * k.
fn gaussian_depth(k: f64, s: f64, r: f64, z0: f64, z1: f64) -> f64 {
    let q = s * std::f64::consts::SQRT_2;
    k * s
        * (std::f64::consts::PI / 2.0).sqrt()
        * (-r * r / (2.0 * s * s)).exp()
        * (erf(z1 / q) - erf(z0 / q))
}

#[test]
fn the_error_estimate_is_within_3x_of_the_true_error_on_closed_form_scenes() {
    let (k, s) = (3.0, 0.3);
    let text = |tol: f64, step: f64| {
        format!(
            r#"
[output]
path = "target/test-scratch/stability-aov/f.####.exr"
width = 7
height = 1
[camera]
projection = "orthographic"
position = [0.0, 0.0, 4.0]
parallel_scale = 0.12
[volume]
evaluate = "analytic"
[volume.gaussian]
sigma = {s}
[volume.grid]
dimensions = [33, 33, 33]
[transfer]
color = [[0.0, 0.9, 0.6, 0.3]]
extinction = [[0.0, 0.0], [1.0, {k}]]
[render]
step = {step}
integrator = "adaptive"
tolerance = {tol}
early_termination = 0.0
background = [0.25, 0.5, 0.75]
"#
        )
    };
    let mut checked = 0;
    for (tol, step) in [(1e-3, 8.0), (1e-4, 8.0), (3e-3, 16.0)] {
        let p = plan(&text(tol, step));
        let film = render(&p, 0);
        assert!(film.error_aov);
        let cam = p.frame(0).camera;
        let rays = cam.rays(7, 1);
        for x in 0..7 {
            let ray = rays.ray(x, 0);
            let r = (ray.origin.x.powi(2) + ray.origin.y.powi(2)).sqrt();
            let t = (-gaussian_depth(k, s, r, -1.0, 1.0)).exp();
            let px = film.pixel(x, 0);
            let mut truth = 0.0f64;
            for (kk, c) in [0.9, 0.6, 0.3].iter().enumerate() {
                truth = truth.max((px.rgba[kk] as f64 - (c * (1.0 - t) + BG[kk] * t)).abs());
            }
            truth = truth.max((px.rgba[3] as f64 - (1.0 - t)).abs());
            if truth > 2e-6 {
                let ratio = px.error as f64 / truth;
                eprintln!("tol {tol} step {step} pixel {x}: true {truth:.3e} estimate {:.3e} ratio {ratio:.2}", px.error);
                assert!(
                    ratio > 1.0 / 3.0 && ratio < 3.0,
                    "tol {tol} pixel {x}: estimate {} true {truth}",
                    px.error
                );
                checked += 1;
            }
        }
        // The estimate reaches the EXR as channel E.
        let path = p.output.path(0);
        let meta = p.frame_meta(0, p.animation.step, 0.0);
        volbatch::output::write_frame(&path, &film, &meta).unwrap();
        let img = volbatch::output::read_exr(&path).unwrap();
        assert_eq!(
            img.channel(volbatch::output::ERROR_CHANNEL).unwrap()[3],
            film.pixel(3, 0).error
        );
    }
    assert!(checked >= 8, "only {checked} pixels had a measurable error");
}

// ------------------------------------------------------------------------ property tests

/// A transfer function from random nodes (values sorted; repeated values make vertical
/// steps; opacities include exactly 0 and 1).
fn transfer(nodes: &[(f64, f64, f64)]) -> TransferFunction {
    let mut xs: Vec<f64> = nodes.iter().map(|n| n.0).collect();
    xs.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let color: Vec<(f64, [f64; 3])> = xs
        .iter()
        .zip(nodes)
        .map(|(&x, n)| (x, [n.1, 1.0 - n.1, 0.5]))
        .collect();
    let opacity: Vec<(f64, [f64; 1])> = xs.iter().zip(nodes).map(|(&x, n)| (x, [n.2])).collect();
    TransferFunction::new(
        Piecewise::new(&color).unwrap(),
        Opacity::PerUnitDistance {
            opacity: Piecewise::new(&opacity).unwrap(),
            unit_distance: 1.0,
        },
    )
}

fn opacity_value() -> impl Strategy<Value = f64> {
    prop_oneof![Just(0.0), Just(1.0), 0.0..1.0f64, 0.999..1.0f64]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// Along any ray, any integrator and model: the pixel is finite and non-negative, the
    /// transmittance never grows, and (emission-absorption) radiance stays within the
    /// largest colour and the background.
    #[test]
    fn invariants_hold_for_random_transfer_functions_and_steps(
        nodes in prop::collection::vec((-1.0..2.0f64, 0.0..1.0f64, opacity_value()), 1..6),
        step in prop_oneof![1e-4..1e-2f64, 1e-2..1.0f64, 1.0..50.0f64],
        freq in 0.0..20.0f64,
        length in 0.0..10.0f64,
        pieces in 1usize..5,
        integrator in prop::sample::select(Integrator::ALL.to_vec()),
        model in prop::sample::select(vec![OpticalModel::EmissionAbsorption, OpticalModel::Emission, OpticalModel::Absorption]),
        order in prop::sample::select(vec![Order::FrontToBack, Order::BackToFront]),
    ) {
        let tf = transfer(&nodes);
        let table = (integrator == Integrator::Preintegrated).then(|| PreintegrationTable::build(&tf, model, step, 64));
        let settings = MarchSettings { model, order, step, early_termination: 0.0, integrator, tolerance: 1e-3, table: table.as_ref(), kinks: &[] };
        let value = |t: f64| (0.5 + 0.8 * (freq * t).sin()) as f32;
        let source = |t: f64| {
            let v = value(t);
            let (color, sigma_t) = tf.classify(v);
            Sample { color, sigma_t, value: v, step_opacity: f32::NAN, source_error: 0.0 }
        };
        let mut acc = Accumulator::default();
        let mut last_t = 1.0f64;
        // Several sub-intervals in a row, as overlays cut a ray.
        for k in 0..pieces {
            let (a, b) = (length * k as f64 / pieces as f64, length * (k + 1) as f64 / pieces as f64);
            if order == Order::BackToFront {
                continue;
            }
            march(&settings, a, b, &mut acc, source);
            prop_assert!(acc.transmittance <= last_t + 1e-12 && acc.transmittance >= 0.0, "T {} after {}", acc.transmittance, last_t);
            last_t = acc.transmittance;
        }
        if order == Order::BackToFront {
            for k in (0..pieces).rev() {
                let (a, b) = (length * k as f64 / pieces as f64, length * (k + 1) as f64 / pieces as f64);
                march(&settings, a, b, &mut acc, source);
                prop_assert!(acc.transmittance <= last_t + 1e-12 && acc.transmittance >= 0.0);
                last_t = acc.transmittance;
            }
        }
        let bg = Vec3::new(0.25, 0.5, 0.75);
        let (rgba, _) = acc.finish(bg);
        prop_assert!(rgba.iter().all(|v| v.is_finite() && *v >= 0.0), "{:?}", rgba);
        prop_assert!(rgba[3] <= 1.0);
        let e = acc.error_estimate(bg);
        prop_assert!(e.is_finite() && e >= 0.0);
        if model == OpticalModel::EmissionAbsorption {
            for (k, v) in rgba.iter().take(3).enumerate() {
                prop_assert!(*v <= 1.0 + 1e-4, "channel {} = {}", k, v);
            }
        }
    }

    /// The table's entries are the direct integral: at two node values a lookup is the
    /// direct integral over the same bins; between nodes it is the bilinear interpolation
    /// of the four surrounding entries with its opacity made exact, so its transmittance is
    /// the direct integral's and its colour (radiance over opacity) lies within the four
    /// entries' colours. (How close the interpolation comes to the direct integral depends
    /// on the transfer function's slopes; the unit test `table_resolution_error_is_small`
    /// measures it.)
    #[test]
    fn table_lookups_match_direct_integration(
        nodes in prop::collection::vec((0.0..1.0f64, 0.0..1.0f64, 0.0..0.95f64), 2..6),
        step in 0.05..4.0f64,
        front in 0.0..1.0f64,
        back in 0.0..1.0f64,
    ) {
        let tf = transfer(&nodes);
        let table = PreintegrationTable::build(&tf, OpticalModel::EmissionAbsorption, step, TABLE_RESOLUTION);
        let (lo, hi) = table.range();
        let top = (table.node_count() - 1) as f64;
        let node = |k: f64| (lo + (hi - lo) * k / top) as f32;
        let (x, y) = (front * top, back * top);
        let (i, j) = (x.floor().min(top - 1.0), y.floor().min(top - 1.0));
        // At nodes: the entry is the direct integral (f32 storage).
        let (a, b) = (table.lookup(node(i), node(j)), table.ramp(node(i), node(j), step));
        prop_assert!((a.transmittance - b.transmittance).abs() < 1e-6, "{:?} {:?}", a, b);
        prop_assert!((a.radiance - b.radiance).abs().max_element() < 1e-5, "{:?} {:?}", a, b);
        // Between nodes.
        let (f, g) = (lo + (hi - lo) * front, lo + (hi - lo) * back);
        let (f, g) = (f as f32, g as f32);
        let (a, b) = (table.lookup(f, g), table.ramp(f, g, step));
        prop_assert!((a.transmittance - b.transmittance).abs() < 1e-6, "{:?} {:?}", a, b);
        let (mut cmin, mut cmax) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        for (p, q) in [(i, j), (i, j + 1.0), (i + 1.0, j), (i + 1.0, j + 1.0)] {
            let c = table.ramp(node(p), node(q), step);
            let alpha = 1.0 - c.transmittance;
            if alpha > 1e-6 {
                cmin = cmin.min(c.radiance / alpha);
                cmax = cmax.max(c.radiance / alpha);
            }
        }
        let alpha = 1.0 - a.transmittance;
        if cmin.x.is_finite() {
            let slack = 1e-5 * (1.0 + cmax.max_element());
            prop_assert!(
                (a.radiance - cmin * alpha).min_element() > -slack && (cmax * alpha - a.radiance).min_element() > -slack,
                "{:?} outside colours {} .. {} at opacity {}", a, cmin, cmax, alpha
            );
        } else {
            prop_assert!(a.radiance.max_element() < 1e-5, "{:?}", a);
        }
    }
}

/// Thin features of a grid: a Gaussian sampled on a 12^3 grid under a transfer function
/// that is transparent up to 0.93 and then steps to opacity 0.9 (the grid's peak is about
/// 0.97, so the visible blob is under a voxel thick on most rays). `adaptive` with a
/// largest step of 4 voxels splits each ray where the trilinear value crosses 0.93, so it
/// sees the blob on every ray; `exact` at 4/3 voxel (the pieces `adaptive` would take
/// without the split) misses it on many.
#[test]
fn adaptive_sees_thin_features_of_a_grid() {
    let scene = |keys: &str| {
        format!(
            r#"
[output]
path = "target/test-scratch/thin.exr"
width = 24
height = 24
[camera]
projection = "orthographic"
position = [3.0, 2.0, 4.0]
parallel_scale = 0.3
[volume.gaussian]
center = [0.03, -0.02, 0.01]
sigma = 0.5
[volume.grid]
dimensions = [12, 12, 12]
[transfer]
color = [[0.0, 0.2, 0.4, 1.0], [1.0, 1.0, 0.6, 0.2]]
opacity = [[0.0, 0.0], [0.93, 0.0], [0.93, 0.9], [1.0, 0.9]]
[render]
early_termination = 0.0
background = [0.0, 0.0, 0.0]
{keys}
"#
        )
    };
    let reference = render(&plan(&scene("integrator = \"reference\"\nstep = 0.01")), 0);
    let blob = reference.pixels.iter().filter(|p| p.rgba[3] > 1e-3).count();
    assert!(blob > 20, "the blob covers {blob} pixels");
    let exact = rmse(
        &render(&plan(&scene("integrator = \"exact\"\nstep = 1.3333")), 0),
        &reference,
    );
    let adaptive = render(
        &plan(&scene(
            "integrator = \"adaptive\"\nstep = 4.0\ntolerance = 1e-4",
        )),
        0,
    );
    let err = rmse(&adaptive, &reference);
    eprintln!("thin blob ({blob} pixels): exact rmse {exact:e}, adaptive rmse {err:e}");
    assert!(exact > 1e-2, "exact rmse {exact}");
    assert!(err < 1e-4, "adaptive rmse {err}");
}
