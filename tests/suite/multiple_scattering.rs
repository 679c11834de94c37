//! Multiple scattering (the path tracer) against physics and against the single-scattering
//! model: the white furnace, one bounce against single scattering pixel by pixel within the
//! Monte Carlo error, bit-identical frames for any thread count, the error channel and
//! `target_error`, stability on extreme media, and the planner's refusals.

use crate::common::{box_scene, plan, plan_error, render};
use crate::stability::assert_sane;
use volbatch::render::film::Film;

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
fn mean_and_variance(films: &[Film]) -> Vec<[(f64, f64); 4]> {
    let k = films.len() as f64;
    (0..films[0].pixels.len())
        .map(|i| {
            std::array::from_fn(|c| {
                let v: Vec<f64> = films.iter().map(|f| f.pixels[i].rgba[c] as f64).collect();
                let mean = v.iter().sum::<f64>() / k;
                let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (k - 1.0);
                (mean, var / k)
            })
        })
        .collect()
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

#[test]
fn frames_are_bit_identical_for_any_thread_count() {
    let plan = plan(&blob("multiple-scattering", "spp = 8\nseed = 7", 20));
    let with_threads = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
            .install(|| render(&plan, 0))
    };
    let one = with_threads(1);
    assert_eq!(one, with_threads(2));
    assert_eq!(one, with_threads(3));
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
    let sliced = format!(
        "{}\n[[slice]]\naxis = \"z\"\nposition = 0.0\n",
        blob("multiple-scattering", "", 4)
    );
    assert!(plan_error(&sliced).contains("does not draw slices"));
    let mip =
        blob("multiple-scattering", "", 4).replace("step = 0.1", "step = 0.1\nblend = \"maximum\"");
    assert!(plan_error(&mip).contains("needs blend = \"composite\""));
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
