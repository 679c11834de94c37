//! The foundation's ray caster against closed forms: homogeneous box, a missed ray, the
//! emission-only limit, a Gaussian's erf integral; and bit-identical frames for any
//! number of threads.

use crate::common::{box_scene, plan, render};
use libm::erf;

const STEPS: &[&str] = &[
    "step = 0.1",
    "step = 0.37",
    "step = 1.0",
    "step = 3.3",
    "step = 7.9", // more than the 8 voxels across
    "step = 100.0\nstep_unit = \"world\"",
];

#[test]
fn homogeneous_box_matches_beer_lambert_at_every_step() {
    let (sigma, length) = (1.3f64, 2.0f64);
    let c = [0.9, 0.6, 0.3];
    let bg = [0.25, 0.5, 0.75];
    let t = (-sigma * length).exp();
    for step in STEPS {
        let tf = format!(
            "color = [[0.0, {}, {}, {}]]\nextinction = [[0.0, {sigma}]]",
            c[0], c[1], c[2]
        );
        let film = render(&plan(&box_scene(&tf, step, 8, 6)), 0);
        for p in &film.pixels {
            for k in 0..3 {
                let want = c[k] * (1.0 - t) + bg[k] * t;
                let rel = (p.rgba[k] as f64 - want).abs() / want;
                assert!(
                    rel < 1e-5,
                    "{step}: channel {k} is {} want {want}",
                    p.rgba[k]
                );
            }
            assert!(((p.rgba[3] as f64) - (1.0 - t)).abs() < 1e-6);
            // The first sample is at the middle of the first segment.
            assert!(p.depth > 4.0 && p.depth <= 6.0, "depth {}", p.depth);
        }
    }
}

#[test]
fn opacity_per_unit_distance_follows_vtk_convention() {
    // Opacity 0.4 per 0.5 world units: T = (1 - 0.4)^(L / 0.5).
    let tf = "color = [[0.0, 1.0, 1.0, 1.0]]\nopacity = [[0.0, 0.4]]\nunit_distance = 0.5";
    let t = 0.6f64.powf(2.0 / 0.5);
    for step in STEPS {
        let film = render(&plan(&box_scene(tf, step, 8, 6)), 0);
        let a = film.pixels[0].rgba[3] as f64;
        assert!(
            (a - (1.0 - t)).abs() < 1e-6,
            "{step}: alpha {a} want {}",
            1.0 - t
        );
    }
}

#[test]
fn a_ray_that_misses_gives_exactly_the_background() {
    let tf = "color = [[0.0, 1.0, 1.0, 1.0]]\nextinction = [[0.0, 50.0]]";
    let text = box_scene(tf, "step = 0.5", 8, 6).replace(
        "position = [0.0, 0.0, 5.0]",
        "position = [3.0, 0.0, 5.0]\nfocal_point = [3.0, 0.0, 0.0]",
    );
    let film = render(&plan(&text), 0);
    for p in &film.pixels {
        assert_eq!(p.rgba, [0.25, 0.5, 0.75, 0.0]);
        assert_eq!(p.depth, f32::INFINITY);
    }
}

#[test]
fn emission_only_limit_is_c_sigma_l() {
    let sigma = 1e-8;
    let tf = format!("color = [[0.0, 0.8, 0.4, 0.2]]\nextinction = [[0.0, {sigma}]]");
    for step in STEPS {
        let text = box_scene(&tf, step, 8, 6).replace(
            "background = [0.25, 0.5, 0.75]",
            "background = [0.0, 0.0, 0.0]",
        );
        let film = render(&plan(&text), 0);
        for (k, c) in [0.8, 0.4, 0.2].iter().enumerate() {
            let want = c * sigma * 2.0;
            let got = film.pixels[3].rgba[k] as f64;
            assert!(
                (got - want).abs() / want < 1e-6,
                "{step}: {got} want {want}"
            );
        }
    }
}

/// Optical depth along the line x = (r, 0, z), z from z0 to z1, through a unit Gaussian
/// of width s centred at the origin, with sigma_t = k * value.
fn gaussian_depth(k: f64, s: f64, r: f64, z0: f64, z1: f64) -> f64 {
    let q = s * std::f64::consts::SQRT_2;
    k * s
        * (std::f64::consts::PI / 2.0).sqrt()
        * (-r * r / (2.0 * s * s)).exp()
        * (erf(z1 / q) - erf(z0 / q))
}

#[test]
fn gaussian_emission_converges_to_its_erf_integral() {
    let (k, s) = (3.0, 0.3);
    let scene = |step: f64| {
        format!(
            r#"
[output]
path = "target/test-scratch/gauss.exr"
width = 5
height = 1
[camera]
projection = "orthographic"
position = [0.0, 0.0, 4.0]
parallel_scale = 0.1
[volume]
evaluate = "analytic"
[volume.gaussian]
sigma = {s}
[volume.grid]
dimensions = [33, 33, 33]
[transfer]
color = [[0.0, 1.0, 1.0, 1.0]]
extinction = [[0.0, 0.0], [1.0, {k}]]
[render]
step = {step}
early_termination = 0.0
"#
        )
    };
    let mut errors = Vec::new();
    for step in [4.0, 2.0, 1.0, 0.5] {
        let p = plan(&scene(step));
        let film = render(&p, 0);
        let mut worst = 0.0f64;
        for x in 0..5 {
            // Ray x positions: parallel_scale 0.1 * aspect 5 spans [-0.5, 0.5].
            let r = (2.0 * (x as f64 + 0.5) / 5.0 - 1.0) * 0.5;
            let tau = gaussian_depth(k, s, r, -1.0, 1.0);
            let want = 1.0 - (-tau).exp();
            let got = film.pixels[x].rgba[0] as f64;
            worst = worst.max((got - want).abs() / want);
        }
        errors.push(worst);
    }
    // Midpoint rule: second order, the error falls about 4x per halving.
    for w in errors.windows(2) {
        assert!(
            w[1] < w[0] / 3.0,
            "errors {errors:?} do not converge at second order"
        );
    }
    assert!(errors[3] < 5e-6, "errors {errors:?}");
}

#[test]
fn frames_are_bit_identical_for_any_thread_count() {
    let text =
        std::fs::read_to_string(crate::common::repo().join("scenes/quickstart.toml")).unwrap();
    let text = text
        .replace("width = 256", "width = 97")
        .replace("height = 256", "height = 61");
    let p = plan(&text);
    let films: Vec<_> = [1, 2, 8]
        .iter()
        .map(|&n| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap();
            pool.install(|| render(&p, 3))
        })
        .collect();
    assert!(
        films[0].pixels.iter().any(|p| p.rgba[3] > 0.1),
        "the test frame should show the volume"
    );
    for f in &films[1..] {
        let same = f.pixels.iter().zip(&films[0].pixels).all(|(a, b)| {
            a.rgba.map(f32::to_bits) == b.rgba.map(f32::to_bits)
                && a.depth.to_bits() == b.depth.to_bits()
        });
        assert!(same, "frames differ between thread counts");
    }
}

/// The samples a frame counts while it traces are the retrace's ([`nominal_samples`]): with
/// the camera outside and inside the volume, with a clip plane and in VTK compat mode.
#[test]
fn frames_count_the_nominal_samples_as_they_trace() {
    use volbatch::render::nominal_samples;
    let read = |p: &str| std::fs::read_to_string(crate::common::repo().join(p)).unwrap();
    let quickstart = read("scenes/quickstart.toml")
        .replace("width = 256", "width = 67")
        .replace("height = 256", "height = 45");
    let inside = quickstart.replace(
        "position = [0.0, -5.5, 2.5]",
        "position = [0.1, -0.2, 0.05]",
    );
    let clipped = format!(
        "{quickstart}\n[[clip_plane]]\norigin = [0.0, 0.0, 0.1]\nnormal = [0.3, 0.0, 1.0]\n"
    );
    let vtk = read("scenes/ref_ml_persp.toml");
    for (name, text) in [
        ("outside", &quickstart),
        ("inside", &inside),
        ("clipped", &clipped),
        ("vtk", &vtk),
    ] {
        let p = plan(text);
        let frame = p.frame(p.frames[0]);
        let (film, counted) = p.renderer().render_counted(&p.volume, &frame);
        let retraced =
            nominal_samples(p.volume.geometry(), &frame, p.render.width, p.render.height);
        assert_eq!(counted, retraced, "{name}");
        assert!(counted > 1000, "{name}: {counted} samples");
        let plain = p.renderer().render(&p.volume, &frame);
        let same = film
            .pixels
            .iter()
            .zip(&plain.pixels)
            .all(|(a, b)| a.rgba.map(f32::to_bits) == b.rgba.map(f32::to_bits));
        assert!(same, "{name}: counting changed the pixels");
    }
}
