//! Multiple scattering (the path tracer) against physics and against the single-scattering
//! model: the white furnace, one bounce against single scattering pixel by pixel within the
//! Monte Carlo error, bit-identical frames for any thread count, the error channel and
//! `target_error`, stability on extreme media, and the planner's refusals.

use crate::common::{box_scene, plan, plan_error, render};
use crate::stability::assert_sane;
use volbatch::render::film::{seed_statistics, Film};

/// A Gaussian blob on a 24^3 grid (extinction up to 4 per world unit, colour varying with
/// the value), seen in perspective, lit by a directional and a point light; `model` and
/// `scattering` are the scene's model and `[scattering]` keys.
fn blob(model: &str, scattering: &str, size: u32) -> String {
    format!(
        r#"
[output]
path = "target/test-scratch/ms.exr"
width = {size}
height = {size}
[camera]
position = [0.4, -3.0, 1.2]
focal_point = [0.0, 0.0, 0.0]
up = [0.0, 0.0, 1.0]
fov = 38.0
[volume.gaussian]
sigma = 0.45
[volume.grid]
dimensions = [24, 24, 24]
[transfer]
color = [[0.0, 0.9, 0.6, 0.3], [1.0, 0.5, 0.8, 1.0]]
extinction = [[0.0, 0.0], [1.0, 4.0]]
[render]
model = "{model}"
step = 0.1
early_termination = 0.0
background = [0.05, 0.1, 0.2]
[[light]]
kind = "directional"
direction = [-0.5, 0.4, -0.8]
intensity = 3.0
[[light]]
kind = "point"
position = [1.5, -1.0, 1.0]
color = [1.0, 0.7, 0.4]
intensity = 2.0
[scattering]
albedo = 0.8
phase = "henyey-greenstein"
g = 0.4
{scattering}
"#
    )
}

/// Per pixel and channel (R, G, B, A), the mean of `films` and the squared standard error
/// of that mean, from the spread between the films (independent seeds).
pub fn mean_and_variance(films: &[Film]) -> Vec<[(f64, f64); 4]> {
    seed_statistics(&films.iter().map(Film::rgba_f64).collect::<Vec<_>>())
}

#[test]
fn one_bounce_is_single_scattering_within_the_monte_carlo_error() {
    let size = 16u32;
    let single = render(
        &plan(&blob("single-scattering", "shadow_method = \"rays\"", size)),
        0,
    );
    // 16 independent renders of 16 paths: the spread between them is the standard error.
    let films: Vec<Film> = (0..16)
        .map(|seed| {
            let keys = format!("max_bounces = 1\nspp = 16\nseed = {seed}");
            render(&plan(&blob("multiple-scattering", &keys, size)), 0)
        })
        .collect();
    let stats = mean_and_variance(&films);
    // Chi-square per 8x8 block: the mean squared difference in standard errors. With the
    // variance from 16 renders, (diff / se)^2 averages 14 / 12 = 1.17 (Student's t).
    let mut worst: f64 = 0.0;
    let mut seen = 0;
    for by in 0..size / 8 {
        for bx in 0..size / 8 {
            let (mut chi, mut n) = (0.0, 0);
            for y in by * 8..by * 8 + 8 {
                for x in bx * 8..bx * 8 + 8 {
                    let i = (y * size + x) as usize;
                    for (c, &(mean, var)) in stats[i].iter().enumerate() {
                        let want = single.pixels[i].rgba[c] as f64;
                        if var == 0.0 {
                            // Every path saw the same (the background past a thin edge).
                            assert!(
                                (mean - want).abs() < 2e-3,
                                "pixel {x},{y} c{c}: {mean} vs {want}"
                            );
                            continue;
                        }
                        chi += (mean - want).powi(2) / var;
                        n += 1;
                    }
                }
            }
            let chi = chi / n as f64;
            eprintln!("block {bx},{by}: chi-square {chi:.3} over {n} values");
            assert!(n > 100, "block {bx},{by}: only {n} noisy values");
            assert!(
                (0.6..1.9).contains(&chi),
                "block {bx},{by}: chi-square {chi}"
            );
            worst = worst.max((chi - 1.17).abs());
            seen += 1;
        }
    }
    assert_eq!(seen, 4);
    // The error channel is the largest standard error of a pixel's mean over its channels:
    // from one render's 16 paths it estimates sqrt(16) times the 16-render spread.
    let (mut ratio, mut n) = (0.0, 0);
    for (i, p) in films[0].pixels.iter().enumerate() {
        let spread = (0..4).map(|c| stats[i][c].1).fold(0.0, f64::max).sqrt() * 4.0;
        if spread > 0.0 {
            ratio += p.error as f64 / spread;
            n += 1;
        }
    }
    let ratio = ratio / n as f64;
    eprintln!(
        "error channel / observed standard error: {ratio:.3} (worst block off by {worst:.3})"
    );
    assert!(
        (0.75..1.25).contains(&ratio),
        "error channel off by {ratio}"
    );
}

#[test]
fn white_furnace_gives_the_environment_for_any_density() {
    // Albedo 1 and white matter in an environment of radiance L, seen against L: every path
    // ends in the environment with its throughput intact, so every pixel is L (exactly:
    // the white furnace's variance is zero).
    let env = [0.3, 0.5, 0.7];
    for sigma in ["0.0", "1e-3", "0.5", "4.0", "60.0"] {
        for phase in [
            "phase = \"isotropic\"",
            "phase = \"henyey-greenstein\"\ng = 0.7",
            "phase = \"henyey-greenstein\"\ng = -0.9",
        ] {
            let tf = format!("color = [[0.0, 1.0, 1.0, 1.0]]\nextinction = [[0.0, {sigma}]]");
            let mut text = box_scene(
                &tf,
                "model = \"multiple-scattering\"\nbackground = [0.3, 0.5, 0.7]",
                5,
                4,
            );
            text = text.replace("background = [0.25, 0.5, 0.75]\n", "");
            text.push_str(&format!(
                "[[light]]\nkind = \"headlight\"\nintensity = 0.0\n[scattering]\n{phase}\nspp = 32\nenvironment = {env:?}\n"
            ));
            let film = render(&plan(&text), 0);
            for p in &film.pixels {
                for (c, want) in env.iter().enumerate() {
                    let err = (p.rgba[c] as f64 - want).abs();
                    assert!(err < 1e-6, "sigma {sigma} {phase}: {:?}", p.rgba);
                }
                assert!(
                    p.error < 1e-4 + p.rgba[3].min(1.0 - p.rgba[3]),
                    "{}",
                    p.error
                );
            }
            // Dense matter is seen: all camera rays collide.
            if sigma == "60.0" {
                assert!(film.pixels.iter().all(|p| p.rgba[3] == 1.0));
            }
        }
    }
    // A heterogeneous medium under the same light is white as well.
    let text = blob(
        "multiple-scattering",
        "spp = 16\nenvironment = [0.4, 0.4, 0.4]",
        8,
    )
    .replace("albedo = 0.8", "albedo = 1.0")
    .replace(
        "[[0.0, 0.9, 0.6, 0.3], [1.0, 0.5, 0.8, 1.0]]",
        "[[0.0, 1.0, 1.0, 1.0]]",
    )
    .replace(
        "background = [0.05, 0.1, 0.2]",
        "background = [0.4, 0.4, 0.4]",
    )
    .replace("intensity = 3.0", "intensity = 0.0")
    .replace("intensity = 2.0", "intensity = 0.0");
    let film = render(&plan(&text), 0);
    assert!(film.pixels.iter().any(|p| p.rgba[3] > 0.5));
    for p in &film.pixels {
        for c in 0..3 {
            assert!((p.rgba[c] - 0.4).abs() < 1e-6, "{:?}", p.rgba);
        }
    }
}

#[test]
fn more_bounces_add_light_and_absorbing_matter_adds_none() {
    let bounces = |keys: &str| render(&plan(&blob("multiple-scattering", keys, 12)), 0);
    let mean = |f: &Film| f.pixels.iter().map(|p| p.rgba[0] as f64).sum::<f64>();
    let one = bounces("max_bounces = 1\nspp = 64");
    let many = bounces("spp = 64");
    assert!(
        mean(&many) > mean(&one) * 1.05,
        "{} vs {}",
        mean(&many),
        mean(&one)
    );
    // Albedo 0: only the background, attenuated.
    let black = render(
        &plan(&blob("multiple-scattering", "spp = 8", 12).replace("albedo = 0.8", "albedo = 0.0")),
        0,
    );
    for p in &black.pixels {
        assert!(
            p.rgba[0] <= 0.05 + 1e-6 && p.rgba[2] <= 0.2 + 1e-6,
            "{:?}",
            p.rgba
        );
    }
}

/// Frame 0 of `plan` rendered on `n` threads.
/// Frame 0 of `plan` rendered on a pool of `n` threads.
pub fn on_threads(n: usize, plan: &volbatch::plan::Plan) -> Film {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .unwrap()
        .install(|| render(plan, 0))
}

#[test]
fn frames_are_bit_identical_for_any_thread_count() {
    let plan = plan(&blob("multiple-scattering", "spp = 8\nseed = 7", 20));
    let one = on_threads(1, &plan);
    assert_eq!(one, on_threads(2, &plan));
    assert_eq!(one, on_threads(3, &plan));
    // So are an environment map's light samples and emission.
    let sky = write_map("ms-sky.exr", 16, 8, |x, y| {
        [x as f32 * 0.1, y as f32 * 0.2, 0.3]
    });
    let keys = format!("spp = 8\nenvironment_map = \"{sky}\"\nemission = 0.5");
    let mapped = crate::common::plan(&blob("multiple-scattering", &keys, 12));
    assert_eq!(on_threads(1, &mapped), on_threads(3, &mapped));
    // The seed changes the noise, not the picture.
    let other = render(
        &crate::common::plan(&blob("multiple-scattering", "spp = 8\nseed = 8", 20)),
        0,
    );
    assert_ne!(one, other);
    // The listed pixels of a preview are the frame's.
    let renderer = plan.renderer();
    let list = [(3, 4), (19, 19), (10, 0)];
    let listed = renderer.render_pixels(&plan.volume, &plan.frame(0), &list);
    for (p, &(x, y)) in listed.iter().zip(&list) {
        assert_eq!(p, one.pixel(x, y));
    }
}

#[test]
fn target_error_stops_pixels_early() {
    let full = plan(&blob("multiple-scattering", "spp = 512", 8));
    let target = plan(&blob(
        "multiple-scattering",
        "spp = 512\ntarget_error = 0.1",
        8,
    ));
    let (a, work_full) = full.renderer().render_counted(&full.volume, &full.frame(0));
    let (b, work_target) = target
        .renderer()
        .render_counted(&target.volume, &target.frame(0));
    eprintln!("extinction lookups: {work_full} at 512 paths, {work_target} to 10%");
    assert!(work_target * 4 < work_full * 3);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        for c in 0..3 {
            let mean = q.rgba[c] as f64;
            // Within 5 of the early pixel's standard errors of the converged value.
            assert!(
                (mean - p.rgba[c] as f64).abs() <= 5.0 * q.error as f64 + 1e-6,
                "{:?} vs {:?} (error {})",
                q.rgba,
                p.rgba,
                q.error
            );
        }
    }
}

#[test]
fn extreme_media_give_finite_non_negative_pixels() {
    let sigmas = ["0.0", "1e-30", "1.0", "1e3", "1e30"];
    let phases = [
        "phase = \"isotropic\"",
        "phase = \"henyey-greenstein\"\ng = 0.9999",
        "phase = \"henyey-greenstein\"\ng = -0.9999",
    ];
    // Outside the box, and inside it (perspective, looking through it).
    let cameras = [
        "",
        "projection = \"perspective\"\nposition = [0.1, 0.2, 0.3]\nfocal_point = [0.0, 0.0, -1.0]",
    ];
    for sigma in sigmas
        .iter()
        .map(|s| format!("extinction = [[0.0, {s}]]"))
        .chain(["opacity = [[0.0, 1.0]]".to_string()])
    {
        for albedo in ["0.0", "1.0", "0.7"] {
            for phase in phases {
                for camera in cameras {
                    let tf = format!("color = [[0.0, 1.0, 0.9, 0.8]]\n{sigma}");
                    let mut text = box_scene(&tf, "model = \"multiple-scattering\"", 4, 3);
                    if !camera.is_empty() {
                        text = text.replace(
                            "projection = \"orthographic\"\nposition = [0.0, 0.0, 5.0]",
                            camera,
                        );
                    }
                    text.push_str(&format!(
                        "[[light]]\nkind = \"point\"\nposition = [0.0, 0.0, 0.0]\nintensity = 2.0\n\
                         [[light]]\nkind = \"headlight\"\n\
                         [scattering]\nalbedo = {albedo}\n{phase}\nspp = 4\nenvironment = [0.5, 0.5, 0.5]\n"
                    ));
                    let film = render(&plan(&text), 0);
                    assert_sane(&film, &format!("{sigma} albedo {albedo} {phase} {camera}"));
                }
            }
        }
    }
}

#[test]
fn keys_that_do_not_apply_are_refused() {
    let ss = blob("single-scattering", "spp = 4", 4);
    assert!(
        plan_error(&ss).contains("`spp` applies to render.model = \"multiple-scattering\" only")
    );
    let ms = blob("multiple-scattering", "shadows = false", 4);
    assert!(plan_error(&ms).contains("`shadows` and `shadow_method` apply to single scattering"));
    let zero = blob("multiple-scattering", "max_bounces = 0", 4);
    assert!(plan_error(&zero).contains("max_bounces must be at least 1"));
    let spp = blob("multiple-scattering", "spp = 0", 4);
    assert!(plan_error(&spp).contains("spp must be in"));
    let env = blob("multiple-scattering", "environment = [1.0, -1.0, 0.0]", 4);
    assert!(plan_error(&env).contains("environment component"));
    let huge = blob("multiple-scattering", "spp = 16777216", 4)
        .replace("width = 4\nheight = 4", "width = 65536\nheight = 65536");
    assert!(plan_error(&huge).contains("paths a frame (width x height x spp) are more than 1e12"));
    let target = blob("multiple-scattering", "target_error = 0.0", 4);
    assert!(plan_error(&target).contains("target_error must be positive"));
    let shaded = format!("{}\n[shading]\n", blob("multiple-scattering", "", 4));
    assert!(plan_error(&shaded).contains("remove [shading]"));
    let mip =
        blob("multiple-scattering", "", 4).replace("step = 0.1", "step = 0.1\nblend = \"maximum\"");
    assert!(plan_error(&mip).contains("needs blend = \"composite\""));
}

/// Writes a `w` x `h` latitude-longitude EXR map, R, G, B of texel (x, y) from `texel`, to
/// `target/test-scratch/<name>`: that path, for a scene in the repository root.
fn write_map(
    name: &str,
    w: usize,
    h: usize,
    texel: impl Fn(usize, usize) -> [f32; 3] + Sync,
) -> String {
    let rel = format!("target/test-scratch/{name}");
    let path = crate::common::repo().join(&rel);
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    exr::prelude::write_rgb_file(&path, w, h, |x, y| {
        let t = texel(x, y);
        (t[0], t[1], t[2])
    })
    .unwrap();
    rel
}

/// The white furnace (as above) with the box seen against `background`, `scattering` the
/// `[scattering]` keys after the phase function.
fn furnace(sigma: &str, phase: &str, background: [f64; 3], scattering: &str) -> String {
    let tf = format!("color = [[0.0, 1.0, 1.0, 1.0]]\nextinction = [[0.0, {sigma}]]");
    let mut text = box_scene(
        &tf,
        &format!("model = \"multiple-scattering\"\nbackground = {background:?}"),
        4,
        4,
    );
    text = text.replace("background = [0.25, 0.5, 0.75]\n", "");
    text.push_str(&format!(
        "[[light]]\nkind = \"headlight\"\nintensity = 0.0\n[scattering]\n{phase}\n{scattering}\n"
    ));
    text
}

#[test]
fn a_constant_map_is_the_constant_environment_within_the_monte_carlo_error() {
    // The map is sampled (light samples and MIS weights) where the constant environment is
    // not, so the white furnace holds within the error, not exactly: pixel = L.
    let env = [0.3f32, 0.5, 0.7];
    let map = write_map("ms-constant.exr", 16, 8, |_, _| env);
    for sigma in ["0.0", "0.5", "4.0", "60.0"] {
        for phase in [
            "phase = \"isotropic\"",
            "phase = \"henyey-greenstein\"\ng = 0.7",
        ] {
            let keys = format!("spp = 1024\nenvironment_map = \"{map}\"");
            let film = render(&plan(&furnace(sigma, phase, [0.3, 0.5, 0.7], &keys)), 0);
            for p in &film.pixels {
                for (c, &want) in env.iter().enumerate() {
                    let err = (p.rgba[c] - want).abs();
                    assert!(
                        err <= 5.0 * p.error + 1e-5,
                        "sigma {sigma} {phase}: {:?} (error {})",
                        p.rgba,
                        p.error
                    );
                }
            }
            let worst = film.pixels.iter().map(|p| p.error).fold(0.0, f32::max);
            eprintln!(
                "white furnace, constant map, sigma {sigma} {phase}: largest error {worst:.2e}"
            );
            // 10% of the dimmest channel: the 5-sigma check above is not vacuous.
            assert!(worst < 0.03, "{worst}");
        }
    }
    // In a coloured, lit, heterogeneous medium, the map scaled by `environment` gives the
    // constant environment's picture: per pixel and channel, the difference of the means of
    // 8 renders each over the standard error from their spread, squared, averages about 1.
    let half = write_map("ms-half.exr", 8, 4, |_, _| [0.5, 1.0, 2.0]);
    let renders = |keys: &str| -> Vec<Film> {
        (0..8)
            .map(|seed| {
                let keys = format!("spp = 64\nseed = {seed}\n{keys}");
                render(&plan(&blob("multiple-scattering", &keys, 8)), 0)
            })
            .collect()
    };
    let constant = mean_and_variance(&renders("environment = [0.2, 0.3, 0.4]"));
    let mapped = mean_and_variance(&renders(&format!(
        "environment = [0.4, 0.3, 0.2]\nenvironment_map = \"{half}\""
    )));
    let (mut chi, mut n) = (0.0, 0);
    for (a, b) in constant.iter().zip(&mapped) {
        for c in 0..3 {
            let ((ma, va), (mb, vb)) = (a[c], b[c]);
            if va + vb > 0.0 {
                chi += (ma - mb).powi(2) / (va + vb);
                n += 1;
            }
        }
    }
    let chi = chi / n as f64;
    eprintln!("constant environment against a constant map: chi-square {chi:.3} over {n} values");
    assert!(n > 100 && (0.5..2.0).contains(&chi), "{chi} over {n}");
}

/// Single scattering toward the camera at the centre of the cube [-1, 1]^3 of extinction
/// `sigma` (albedo 1, white) seen down -z, lit by the latitude-longitude map `texel` turned
/// by `rotation` radians: the integral over depth s of sigma e^(-sigma s) times the integral
/// over directions w of L(w) p(w . -z) e^(-sigma c(s, w)), c the distance to the cube's
/// surface, by quadrature (the depth by the midpoint rule in 1 - e^(-sigma s), each texel by
/// 8 x 8 midpoints in (u, v)).
fn single_scattered(
    sigma: f64,
    phase: impl Fn(f64) -> f64,
    (w, h): (usize, usize),
    texel: impl Fn(usize, usize) -> [f32; 3],
    rotation: f64,
) -> [f64; 3] {
    use std::f64::consts::PI;
    let (depths, sub) = (48, 8);
    let opaque = 1.0 - (-2.0 * sigma).exp();
    let mut out = [0.0; 3];
    for i in 0..depths {
        let s = -(1.0 - opaque * (i as f64 + 0.5) / depths as f64).ln() / sigma;
        let x = [0.0, 0.0, 1.0 - s];
        for ty in 0..h {
            for tx in 0..w {
                let l = texel(tx, ty);
                let mut sum = 0.0;
                for b in 0..sub {
                    let theta = PI * (ty as f64 + (b as f64 + 0.5) / sub as f64) / h as f64;
                    let d_omega =
                        theta.sin() * (PI / (h * sub) as f64) * (2.0 * PI / (w * sub) as f64);
                    for a in 0..sub {
                        let phi = 2.0 * PI * (tx as f64 + (a as f64 + 0.5) / sub as f64) / w as f64
                            + rotation;
                        let o = [
                            theta.sin() * phi.cos(),
                            theta.sin() * phi.sin(),
                            theta.cos(),
                        ];
                        let c = (0..3)
                            .map(|k| match o[k] {
                                v if v > 0.0 => (1.0 - x[k]) / v,
                                v if v < 0.0 => (-1.0 - x[k]) / v,
                                _ => f64::INFINITY,
                            })
                            .fold(f64::INFINITY, f64::min);
                        sum += phase(-o[2]) * (-sigma * c).exp() * d_omega;
                    }
                }
                for k in 0..3 {
                    out[k] += opaque / depths as f64 * l[k] as f64 * sum;
                }
            }
        }
    }
    out
}

#[test]
fn a_bright_patch_of_a_map_is_importance_sampled_without_bias() {
    // A dim sky and one texel 20000 times brighter (over 95% of the light scattered toward
    // the camera comes from its 0.24% of the sphere), one bounce: the path tracer against
    // the quadrature of single scattering, for isotropic and forward scattering and a
    // turned map. Isotropic phase sampling alone would reach the patch in about 1 path of
    // 1000 (collision 0.63, direction 0.0024, escape about 0.6).
    let (w, h) = (32usize, 16usize);
    let texel = |x: usize, y: usize| {
        if (x, y) == (5, 11) {
            [1000.0f32, 800.0, 600.0]
        } else {
            [0.05, 0.05, 0.05]
        }
    };
    let map = write_map("ms-patch.exr", w, h, texel);
    let sigma = 0.5;
    // Henyey-Greenstein's density, isotropic at g = 0.
    let hg = |g: f64| {
        move |cos: f64| {
            (1.0 - g * g) / (4.0 * std::f64::consts::PI * (1.0 + g * g - 2.0 * g * cos).powf(1.5))
        }
    };
    let cases = [
        ("phase = \"isotropic\"", 0.0, 0.0),
        ("phase = \"henyey-greenstein\"\ng = 0.6", 0.6, 0.0),
        ("phase = \"henyey-greenstein\"\ng = 0.6", 0.6, 100.0),
    ];
    for (phase, g, degrees) in cases {
        let rotation = f64::to_radians(degrees);
        let want = single_scattered(sigma, hg(g), (w, h), texel, rotation);
        let keys = format!(
            "max_bounces = 1\nspp = 65536\nenvironment_map = \"{map}\"\nenvironment_rotation = {degrees}"
        );
        let text = furnace(&sigma.to_string(), phase, [0.0; 3], &keys)
            .replace("width = 4\nheight = 4", "width = 1\nheight = 1");
        let film = render(&plan(&text), 0);
        let px = &film.pixels[0];
        eprintln!(
            "bright patch, {phase} turned {degrees}: {:?} want {want:.5?}, standard error {:.2e}",
            &px.rgba[..3],
            px.error
        );
        for (c, &want) in want.iter().enumerate() {
            let got = px.rgba[c] as f64;
            // 4 standard errors and the quadrature's 0.2%.
            assert!(
                (got - want).abs() <= 4.0 * px.error as f64 + 2e-3 * want,
                "{phase} {degrees}: channel {c} {got} want {want}"
            );
        }
        assert!(px.error as f64 <= 0.01 * want[0], "{}", px.error);
    }
}

/// A light that gives none (a scattering model's scene without lights gets a headlight).
const DARK: &str = "[[light]]\nkind = \"headlight\"\nintensity = 0.0\n";

#[test]
fn emission_with_albedo_0_is_the_emission_absorption_model() {
    // A homogeneous box (extinction 1.3, 2 across) that only glows and absorbs: the path
    // tracer gives k c (1 - T) + background T, T = e^(-2.6), as the emission-absorption model
    // does with k = 1.
    let tf = "color = [[0.0, 0.9, 0.6, 0.3]]\nextinction = [[0.0, 1.3]]";
    let t = (-2.6f64).exp();
    let (c, bg) = ([0.9, 0.6, 0.3], [0.25, 0.5, 0.75]);
    let ea = render(&plan(&box_scene(tf, "step = 0.1", 4, 4)), 0);
    for k in [1.0, 2.5] {
        let text = format!(
            "{}{DARK}[scattering]\nalbedo = 0.0\nspp = 1024\nemission = {k}\n",
            box_scene(tf, "model = \"multiple-scattering\"", 4, 4)
        );
        let film = render(&plan(&text), 0);
        for (p, q) in film.pixels.iter().zip(&ea.pixels) {
            for ch in 0..3 {
                let want = k * c[ch] * (1.0 - t) + bg[ch] * t;
                let got = p.rgba[ch] as f64;
                assert!(
                    (got - want).abs() <= 4.0 * p.error as f64,
                    "emission {k}: channel {ch} {got} want {want} (error {})",
                    p.error
                );
                if k == 1.0 {
                    let ea = q.rgba[ch] as f64;
                    assert!((ea - want).abs() < 1e-5 * want, "{ea} vs {want}");
                }
            }
            assert!(p.error > 0.0 && p.error < 0.03, "{}", p.error);
        }
    }
    // Glowing matter that also scatters, in a black environment with no light, is brighter
    // than the same matter absorbing (its scattered glow adds), and still finite.
    let glow = |albedo: f64| {
        let text = format!(
            "{}{DARK}[scattering]\nalbedo = {albedo}\nspp = 256\nemission = 1.0\n",
            box_scene(
                tf,
                "model = \"multiple-scattering\"\nbackground = [0.0, 0.0, 0.0]",
                4,
                4
            )
            .replace("background = [0.25, 0.5, 0.75]\n", "")
        );
        let film = render(&plan(&text), 0);
        film.pixels.iter().map(|p| p.rgba[0] as f64).sum::<f64>() / 16.0
    };
    let (dark, bright) = (glow(0.0), glow(0.9));
    eprintln!("glow of albedo 0: {dark:.4}, of albedo 0.9: {bright:.4}");
    // Red glows 0.9 a collision and keeps 0.81 of the throughput: at most 0.9 / (1 - 0.81).
    assert!(
        bright > dark * 1.2 && bright < 0.9 / 0.19,
        "{dark} {bright}"
    );
}

#[test]
fn environment_keys_refuse_nonsense_naming_the_key() {
    let with = |keys: &str| plan_error(&blob("multiple-scattering", keys, 4));
    let missing = with("environment_map = \"target/test-scratch/no-such-sky.exr\"");
    assert!(
        missing.contains("environment_map") && missing.contains("no-such-sky.exr"),
        "{missing}"
    );
    assert!(missing.contains("test.toml:"), "{missing}");
    let garbage = crate::common::repo().join("target/test-scratch/ms-garbage.exr");
    std::fs::create_dir_all(garbage.parent().unwrap()).unwrap();
    std::fs::write(&garbage, b"not an image").unwrap();
    let bad = with("environment_map = \"target/test-scratch/ms-garbage.exr\"");
    assert!(
        bad.contains("ms-garbage.exr") && bad.contains("not a readable EXR"),
        "{bad}"
    );
    let nan = write_map("ms-nan.exr", 4, 2, |x, y| {
        if (x, y) == (3, 1) {
            [0.0, f32::NAN, 0.0]
        } else {
            [1.0; 3]
        }
    });
    let nan = with(&format!("environment_map = \"{nan}\""));
    assert!(
        nan.contains("texel (3, 1) has G = NaN") && nan.contains("ms-nan.exr"),
        "{nan}"
    );
    let negative = write_map("ms-negative.exr", 4, 2, |_, _| [1.0, 1.0, -0.5]);
    let negative = with(&format!("environment_map = \"{negative}\""));
    assert!(negative.contains("has B = -0.5"), "{negative}");
    let turned = with("environment_rotation = 30.0");
    assert!(
        turned.contains("environment_rotation turns environment_map"),
        "{turned}"
    );
    let emission = with("emission = -1.0");
    assert!(
        emission.contains("emission must be between 0"),
        "{emission}"
    );
    for key in [
        "environment_map = \"sky.exr\"",
        "emission = 1.0",
        "environment_rotation = 1.0",
    ] {
        let ss = plan_error(&blob("single-scattering", key, 4));
        assert!(
            ss.contains("applies to render.model = \"multiple-scattering\" only"),
            "{ss}"
        );
    }
}

/// RMSE over R, G, B, A of two films of one size.
fn rmse(a: &Film, b: &Film) -> f64 {
    volbatch::tools::converge::film_error(a, b).0
}

/// The preview's passes (1, 4, 16, ... paths) continue each pixel's sums, so the last is
/// the full render bit for bit, also where `target_error` stops pixels between passes; a
/// pass that `on_pass` declines ends the render there.
#[test]
fn preview_passes_end_in_the_full_render_bit_for_bit() {
    use volbatch::render::preview::{render_sample_passes, sample_passes};
    assert_eq!(sample_passes(64), [1, 4, 16, 64]);
    assert_eq!(sample_passes(100), [1, 4, 16, 64, 100]);
    assert_eq!(sample_passes(1), [1]);
    for (spp, keys) in [(64, ""), (200, "target_error = 0.05")] {
        let plan = plan(&blob(
            "multiple-scattering",
            &format!("spp = {spp}\nseed = 3\n{keys}"),
            24,
        ));
        let frame = plan.frame(0);
        let full = render(&plan, 0);
        let renderer = plan.renderer();
        let mut counts = Vec::new();
        let (last, reached) = render_sample_passes(&renderer, &plan.volume, &frame, spp, |f, n| {
            assert_eq!((f.width, f.height), (24, 24));
            counts.push(n);
            true
        });
        assert_eq!((reached, counts), (spp, sample_passes(spp)));
        let bits = |f: &Film| -> Vec<[u32; 6]> {
            f.pixels
                .iter()
                .map(|p| {
                    let [r, g, b, a] = p.rgba.map(f32::to_bits);
                    [r, g, b, a, p.depth.to_bits(), p.error.to_bits()]
                })
                .collect()
        };
        assert!(
            bits(&last) == bits(&full),
            "spp {spp} {keys}: pixels differ"
        );
        assert!(last.error_aov);
        // The progress bar's counter has the frame's 2 x 2 tiles.
        let tiles = renderer.tiles_done();
        assert_eq!(tiles.load(std::sync::atomic::Ordering::Relaxed), 4);
    }
    let plan = plan(&blob("multiple-scattering", "spp = 64", 8));
    let mut seen = Vec::new();
    let (last, reached) = render_sample_passes(
        &plan.renderer(),
        &plan.volume,
        &plan.frame(0),
        64,
        |f, n| {
            seen.push(f.clone());
            n < 4
        },
    );
    assert_eq!((reached, seen.len()), (4, 2));
    assert_eq!(last, seen[1]);
}

/// Each pass is nearer an independent 1024-path render than the one before, the first
/// (1 path) by about sqrt(256) = 16 times more than the last (256 paths).
#[test]
fn preview_passes_shrink_the_noise() {
    use volbatch::render::preview::render_sample_passes;
    let plan = plan(&blob("multiple-scattering", "spp = 256", 16));
    let reference = render(
        &crate::common::plan(&blob("multiple-scattering", "spp = 1024\nseed = 99", 16)),
        0,
    );
    let mut errors = Vec::new();
    render_sample_passes(
        &plan.renderer(),
        &plan.volume,
        &plan.frame(0),
        256,
        |f, n| {
            errors.push((n, rmse(f, &reference)));
            true
        },
    );
    eprintln!("RMSE per pass against 1024 paths: {errors:?}");
    for w in errors.windows(2) {
        assert!(w[1].1 < w[0].1, "{errors:?}");
    }
    // 16 without the reference's own noise (1/4 of the last pass's variance): 14.3.
    let ratio = errors[0].1 / errors[errors.len() - 1].1;
    assert!((8.0..24.0).contains(&ratio), "{errors:?}");
}

/// `render --preview` writes its passes over the frame (the JSON events name them), the
/// first also to `--preview-output`, and ends with the plain render's pixels.
#[test]
fn preview_command_writes_passes_and_ends_with_the_plain_frame() {
    let dir = crate::common::scratch("ms-preview");
    let scene = dir.join("s.toml");
    std::fs::write(&scene, blob("multiple-scattering", "spp = 16", 12)).unwrap();
    let s = scene.to_str().unwrap();
    let path = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let (code, _, stderr) = crate::common::volbatch(&[
        s,
        "-o",
        &path("plain.####.exr"),
        "--progress",
        "none",
        "--no-manifest",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let (code, stdout, stderr) = crate::common::volbatch(&[
        s,
        "-o",
        &path("preview.####.exr"),
        "--preview",
        "--preview-output",
        &path("first.####.exr"),
        "--progress",
        "json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stderr.contains("16 paths per pixel"), "{stderr}");
    let events: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let passes: Vec<u64> = events
        .iter()
        .filter(|e| e["event"] == "preview_pass")
        .map(|e| e["paths"].as_u64().unwrap())
        .collect();
    assert_eq!(passes, [1, 4]);
    assert!(
        events.iter().any(|e| e["event"] == "frame_finished"),
        "{stdout}"
    );
    let (code, hashes, _) = crate::common::volbatch(&[
        "pixel-hash",
        &path("plain.0000.exr"),
        &path("preview.0000.exr"),
    ]);
    assert_eq!(code, 0);
    let hashes: Vec<&str> = hashes
        .lines()
        .map(|l| l.split(' ').next().unwrap())
        .collect();
    assert_eq!(
        hashes[0], hashes[1],
        "the preview's last pass is not the plain frame"
    );
    let first = volbatch::output::read_exr(&dir.join("first.0000.exr")).unwrap();
    let last = volbatch::output::read_exr(&dir.join("preview.0000.exr")).unwrap();
    assert_eq!((first.width, first.height), (12, 12));
    assert_ne!(first.channel("R"), last.channel("R"));
}

/// `converge` of the blob over paths per pixel: RMSE against a render at 16 times the most
/// paths (another seed) falls as paths^-0.5, and the channel `E` covers the error as a
/// standard error should.
#[test]
fn converge_shows_the_square_root_law_and_the_coverage_of_e() {
    use volbatch::tools::converge::{self, ConvergeOptions};
    let dir = crate::common::scratch("ms-converge");
    let scene = dir.join("blob.toml");
    std::fs::write(&scene, blob("multiple-scattering", "spp = 16", 32)).unwrap();
    let mut opts = ConvergeOptions::new(scene);
    opts.out_dir = Some(dir.clone());
    opts.spp = vec![4, 16, 64, 256];
    opts.runs = 1;
    let report = converge::run(&opts).unwrap();
    eprintln!("{}", converge::to_table(&report));
    assert_eq!(report.reference_paths.map(|r| r.0), Some(4096));
    // Measured: slope -0.500; within 1 se 47%, 59%, 65%, 66% and within 2 se 61%, 82%,
    // 92%, 94% at 4, 16, 64, 256 paths (a few paths estimate their spread poorly, so only
    // 64 paths and more are held to the bounds). Over the 500 to 1000 pixels the blob
    // covers, the binomial spread of a share is at most 0.02 (1 se) and 0.012 (2 se): the
    // bounds are 5 to 10 of it wide, for changes of the path tracer that move the noise but
    // not the law. The reference's noise moves the slope by less than 0.01.
    let slope = report.orders[0].1;
    assert!((-0.65..=-0.35).contains(&slope), "slope {slope}");
    for p in report.points.iter().filter(|p| p.spp >= Some(64)) {
        let (one, two) = (p.coverage.unwrap(), p.coverage_2se.unwrap());
        assert!((0.55..=0.80).contains(&one), "{p:?}");
        assert!((0.88..=0.99).contains(&two), "{p:?}");
    }
    let csv = std::fs::read_to_string(dir.join("converge.csv")).unwrap();
    assert!(csv.starts_with("scene,integrator,step_voxels,tolerance,seconds,rmse,max,estimate_rms,coverage,spp,coverage_2se\n"));
    assert_eq!(csv.lines().count(), 5);
}
