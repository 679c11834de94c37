//! Split frames (`render --bricks N --brick I`, `volbatch composite`) against the
//! single-process frame: within 1e-6 where the single process does not stop rays early
//! (bit-identical for projections and depth), within the early-termination threshold where
//! it does, and refused where light crosses bricks.

use crate::common::{plan, scratch, volbatch};
use volbatch::output::read_exr;
use volbatch::plan::Plan;
use volbatch::render::brick::{composite, Brick, PartMode, PartPixels};
use volbatch::render::film::Film;

/// A Marschner-Lobb field seen in perspective from a corner (rays cross bricks along every
/// axis), with `extra` appended to the scene (a `[render]` table must come from it).
fn scene(extra: &str) -> String {
    format!(
        r#"[output]
path = "target/test-scratch/bricks/f.####.exr"
width = 41
height = 33
frames = "0"
[camera]
position = [2.6, 1.7, 3.1]
focal_point = [0.0, 0.0, 0.0]
fov = 36.0
[volume.marschner-lobb]
[volume.grid]
dimensions = [30, 27, 33]
[transfer]
color = [[0.0, 0.1, 0.2, 0.9], [0.5, 0.9, 0.9, 0.9], [1.0, 1.0, 0.5, 0.1]]
opacity = [[0.0, 0.0], [0.4, 0.0], [0.55, 0.6], [1.0, 0.9]]
unit_distance = 0.1
{extra}
"#
    )
}

/// The frame composited from every brick's part, rendered in this process.
fn split(plan: &Plan, count: u32) -> Film {
    let frame = plan.frame(0);
    let parts: Vec<(Film, Vec<f32>)> = (0..count)
        .map(|i| {
            let mut p = plan.clone();
            p.render.brick = Some(Brick::new(i, count).unwrap());
            let r = p.renderer();
            r.part_bounds(&p.volume).unwrap().expect("a brick");
            (
                r.render(&p.volume, &frame),
                r.entry_depths(&p.volume, &frame),
            )
        })
        .collect();
    let views: Vec<PartPixels> = parts
        .iter()
        .map(|(f, e)| PartPixels {
            pixels: &f.pixels,
            entry: e,
        })
        .collect();
    let s = &plan.render.settings;
    composite(
        &views,
        PartMode::of(s.blend),
        s.background,
        plan.render.width,
    )
}

/// The largest difference over R, G, B, A (relative to values above 1), and whether the
/// depths are identical.
fn difference(a: &Film, b: &Film) -> (f32, bool) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let mut worst = 0.0f32;
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        for c in 0..4 {
            assert!(p.rgba[c].is_finite() && q.rgba[c].is_finite());
            // Relative above 1: a part's radiance is rounded to f32 before compositing.
            let scale = q.rgba[c].abs().max(1.0);
            worst = worst.max((p.rgba[c] - q.rgba[c]).abs() / scale);
        }
    }
    let depths = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .all(|(p, q)| p.depth.to_bits() == q.depth.to_bits());
    (worst, depths)
}

/// The frame's brightest channel (so the checks below are not of a black frame).
fn brightest(f: &Film) -> f32 {
    f.pixels
        .iter()
        .flat_map(|p| p.rgba[..3].iter().copied())
        .fold(0.0, f32::max)
}

fn check_within(extra: &str, counts: &[u32], bound: f32) {
    let plan = plan(&scene(extra));
    let whole = crate::common::render(&plan, 0);
    assert!(brightest(&whole) > 0.05, "the frame is nearly black");
    for &n in counts {
        let (d, depths) = difference(&split(&plan, n), &whole);
        assert!(
            d <= bound,
            "{n} bricks: differs by {d:e} (bound {bound:e}) for {extra}"
        );
        assert!(depths, "{n} bricks: depths differ for {extra}");
    }
}

#[test]
fn composite_equals_the_single_process_frame_without_early_termination() {
    let render = "[render]\nearly_termination = 0.0\nbackground = [0.2, 0.1, 0.05]\n";
    for extra in [
        render.to_string(),
        format!("{render}[shading]\n"),
        format!("{render}order = \"back-to-front\"\n[shading]\n"),
        format!("{render}integrator = \"riemann\"\n"),
        format!("{render}integrator = \"reference\"\nstep = 2.0\n"),
        format!("{render}model = \"emission\"\n"),
        format!("{render}model = \"absorption\"\n"),
        format!("{render}blend = \"additive\"\n"),
        // Slices, isosurfaces and a clip plane: surfaces belong to the brick of their hit.
        format!(
            "{render}[shading]\n[[clip_plane]]\norigin = [-0.3, 0.0, 0.0]\nnormal = [1.0, 0.2, 0.0]\n\
             [[slice]]\naxis = \"y\"\nfraction = 0.4\nopacity = 0.7\n\
             [[isosurface]]\nvalue = 0.75\nopacity = 0.5\n"
        ),
        format!("{render}[scattering]\nshadows = false\n[[light]]\nkind = \"headlight\"\n")
            .replace("[render]\n", "[render]\nmodel = \"single-scattering\"\n"),
    ] {
        // 2, 3 (a prime: one axis), 8 (every axis cut) and 12 bricks.
        check_within(&extra, &[2, 3, 8, 12], 1e-6);
    }
}

#[test]
fn composite_with_early_termination_is_within_its_threshold() {
    // The single process stops a ray where its transmittance falls below 1e-4; a part
    // cannot know what lies in front of its brick and composites all of its samples, so
    // the frames differ by at most the light left at that point (1e-4 of the brightest
    // radiance behind it), and not at all where no ray stopped early.
    let plan = plan(&scene("[render]\nearly_termination = 1e-4\n[shading]\n"));
    let whole = crate::common::render(&plan, 0);
    let (d, depths) = difference(&split(&plan, 8), &whole);
    assert!(d <= 1e-4 * brightest(&whole).max(1.0) + 1e-6, "{d:e}");
    assert!(depths);
}

#[test]
fn projections_composite_bit_for_bit() {
    for blend in ["maximum", "minimum"] {
        let extra = format!("[render]\nblend = \"{blend}\"\nbackground = [0.1, 0.2, 0.3]\n");
        let plan = plan(&scene(&extra));
        let whole = crate::common::render(&plan, 0);
        for n in [2, 5, 8] {
            let parts = split(&plan, n);
            for (p, q) in parts.pixels.iter().zip(&whole.pixels) {
                assert_eq!(
                    p.rgba.map(f32::to_bits),
                    q.rgba.map(f32::to_bits),
                    "{blend}"
                );
                assert_eq!(p.depth.to_bits(), q.depth.to_bits(), "{blend}");
            }
        }
    }
}

#[test]
fn refuses_what_crosses_bricks() {
    for (extra, says) in [
        (
            "[render]\nmodel = \"multiple-scattering\"\n[scattering]\n",
            "multiple scattering",
        ),
        (
            "[render]\nmodel = \"single-scattering\"\n[scattering]\n",
            "shadows",
        ),
        ("[render]\nintegrator = \"adaptive\"\n", "adaptive"),
        ("[render]\nblend = \"average\"\n", "average"),
        ("", "vtk"),
    ] {
        let mut p = plan(&scene(extra));
        if extra.is_empty() {
            p.render.settings.compat = volbatch::render::settings::Compat::Vtk;
        }
        p.render.brick = Some(Brick::new(0, 4).unwrap());
        let e = p.renderer().part_bounds(&p.volume).unwrap_err();
        assert!(e.contains(says), "{extra}: {e}");
    }
    // More bricks than cells: a prime count cuts one axis, here 37 times 32 cells.
    let mut p = plan(&scene(""));
    p.render.brick = Some(Brick::new(0, 37).unwrap());
    let e = p.renderer().part_bounds(&p.volume).unwrap_err();
    assert!(e.contains("cells"), "{e}");
}

#[test]
fn command_line_parts_composite_into_the_frame() {
    let dir = scratch("bricks-cli");
    let s = &scene_file(
        &dir,
        "scene.toml",
        "[render]\nearly_termination = 0.0\n[shading]\n",
    );
    let whole = dir.join("whole.exr");
    let (code, _, err) = volbatch(&["render", s, "-q", "-o", whole.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let pattern = dir.join("f.####.exr");
    let mut parts = Vec::new();
    for i in 0..4 {
        let (code, _, err) = volbatch(&[
            "render",
            s,
            "-q",
            "--bricks",
            "4",
            "--brick",
            &i.to_string(),
            "-o",
            pattern.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        let part = dir.join(format!("f.0000.brick-{i}-of-4.exr"));
        assert!(part.is_file(), "no {}", part.display());
        parts.push(part.to_str().unwrap().to_string());
    }
    // Each brick has its own manifest.
    assert!(dir.join("f.manifest.brick-2-of-4.json").is_file());
    let out = dir.join("f.0000.exr");
    let mut args = vec!["composite".to_string()];
    args.extend(parts.iter().rev().cloned());
    args.extend(["-o".into(), out.to_str().unwrap().into()]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (code, _, err) = volbatch(&args);
    assert_eq!(code, 0, "{err}");
    let (a, b) = (read_exr(&out).unwrap(), read_exr(&whole).unwrap());
    for c in ["R", "G", "B", "A"] {
        let worst = a
            .channel(c)
            .unwrap()
            .iter()
            .zip(b.channel(c).unwrap())
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        assert!(worst <= 1e-6, "{c}: {worst:e}");
    }
    assert_eq!(a.channel("Z"), b.channel("Z"));
    assert_eq!(
        a.attributes["volbatch/sceneHash"],
        b.attributes["volbatch/sceneHash"]
    );

    // A missing part, a duplicate and a frame that is not a part are named.
    let (code, _, err) = volbatch(&["composite", &parts[0], &parts[1], &parts[3], "-o", "x.exr"]);
    assert_ne!(code, 0);
    assert!(
        err.contains("brick(s) 2 are missing") && err.contains("brick-*-of-4.exr"),
        "{err}"
    );
    let (code, _, err) = volbatch(&["composite", &parts[0], &parts[0], "-o", "x.exr"]);
    assert_ne!(code, 0);
    assert!(err.contains("both brick 0 of 4"), "{err}");
    let (code, _, err) = volbatch(&["composite", whole.to_str().unwrap(), "-o", "x.exr"]);
    assert_ne!(code, 0);
    assert!(err.contains("not a part of a split frame"), "{err}");
    // A brick that does not exist, and a split frame of a model that needs other bricks.
    let (code, _, err) = volbatch(&["render", s, "--bricks", "4", "--brick", "4"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("numbered 0 to 3"), "{err}");
    let ms = &scene_file(
        &dir,
        "ms.toml",
        "[render]\nmodel = \"multiple-scattering\"\n[scattering]\n",
    );
    let (code, _, err) = volbatch(&["render", ms, "--bricks", "2", "--brick", "0"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--bricks: multiple scattering"), "{err}");
    assert!(!dir.join("f.0000.brick-0-of-2.exr").exists());
}

/// [`scene`] with `extra`, written to `dir/name` with its frames going to `dir`; its path.
fn scene_file(dir: &std::path::Path, name: &str, extra: &str) -> String {
    let path = dir.join(name);
    let text = scene(extra).replace("target/test-scratch/bricks/f.####.exr", "f.####.exr");
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn background_round_trips_through_the_part_header() {
    // The composite reads back exactly the f32 background the scene gave.
    let dir = scratch("bricks-background");
    let s = &scene_file(
        &dir,
        "scene.toml",
        "[render]\nbackground = [0.1, 0.3, 0.7]\nearly_termination = 0.0\n",
    );
    let (code, _, err) = volbatch(&["render", s, "-q", "--bricks", "1", "--brick", "0"]);
    assert_eq!(code, 0, "{err}");
    let part = read_exr(&dir.join("f.0000.brick-0-of-1.exr")).unwrap();
    let bg: Vec<f32> = part.attributes["volbatch/background"]
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(bg, vec![0.1f32, 0.3, 0.7]);
}
