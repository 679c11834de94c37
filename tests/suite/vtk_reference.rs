//! VTK reference images: every `reference/<scene>/frame_NNNN.exr` (rendered by VTK through
//! `scripts/update_refs`) is compared with volbatch's render of `scenes/<scene>.toml`, frame
//! NNNN, with the thresholds in `reference/<scene>/tolerance.toml`. No Python needed.
//!
//! On failure the volbatch image, the reference and |difference| are written next to each
//! other under `target/vtk-diff/<scene>/` and named in the panic message. All scenes are
//! checked before the test fails, so one message lists every failing scene.

use crate::common::repo;
use std::path::{Path, PathBuf};
use volbatch::plan::Plan;
use volbatch::scene::Scene;
use volbatch::tools::diff::{compare, Planes, Stats, Tolerance};

fn reference_frames() -> Vec<(String, i64, PathBuf)> {
    let mut out = Vec::new();
    let dir = repo().join("reference");
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return out;
    };
    let mut scenes: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    scenes.sort();
    for sdir in scenes {
        let scene = sdir.file_name().unwrap().to_string_lossy().to_string();
        let mut frames: Vec<PathBuf> = std::fs::read_dir(&sdir)
            .unwrap()
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                let n = p.file_name().unwrap().to_string_lossy();
                n.starts_with("frame_") && n.ends_with(".exr")
            })
            .collect();
        frames.sort();
        for f in frames {
            let n = f.file_stem().unwrap().to_string_lossy();
            let frame: i64 = n["frame_".len()..]
                .parse()
                .unwrap_or_else(|_| panic!("{}: not frame_NNNN.exr", f.display()));
            out.push((scene.clone(), frame, f));
        }
    }
    out
}

/// Renders, compares; Err(message) when a threshold is exceeded or something fails.
fn check(scene_name: &str, frame: i64, reference: &Path) -> Result<Stats, String> {
    let sdir = reference.parent().unwrap();
    let tol_path = sdir.join("tolerance.toml");
    let tol = Tolerance::load(&tol_path).map_err(|e| e.message)?;
    let scene_path = repo().join("scenes").join(format!("{scene_name}.toml"));
    let scene = Scene::load(&scene_path).map_err(|e| format!("volbatch cannot parse: {e}"))?;
    let plan = Plan::new(&scene).map_err(|e| format!("volbatch cannot plan: {e}"))?;
    let film = plan.renderer().render(&plan.volume, &plan.frame(frame));
    let ours = Planes::from_rgba(
        film.width as usize,
        film.height as usize,
        film.pixels.iter().map(|p| p.rgba),
    );
    let theirs = Planes::from_exr(&volbatch::output::read_exr(reference).map_err(|e| e.message)?);
    let stats =
        compare(&ours, &theirs, tol.mask_border, tol.threshold()).map_err(|e| e.to_string())?;
    let failed: Vec<String> = tol
        .check(&stats)
        .into_iter()
        .filter(|(held, _)| !held)
        .map(|(_, what)| what)
        .collect();
    if failed.is_empty() {
        return Ok(stats);
    }
    let out = repo().join("target/vtk-diff").join(scene_name);
    let _ = std::fs::create_dir_all(&out);
    let name = |what: &str| out.join(format!("{what}_{frame:04}.exr"));
    let mut written = vec![];
    if volbatch::tools::diff::write_planes(&name("volbatch"), &ours).is_ok() {
        written.push(name("volbatch"));
    }
    if std::fs::copy(reference, name("vtk")).is_ok() {
        written.push(name("vtk"));
    }
    if let Ok(d) = volbatch::tools::diff::abs_difference(&ours, &theirs) {
        if volbatch::tools::diff::write_planes(&name("diff"), &d).is_ok() {
            written.push(name("diff"));
        }
    }
    Err(format!(
        "{} (RMSE {:.5}, max {:.4}, SSIM {:.5}); wrote {}",
        failed.join("; "),
        stats.rmse,
        stats.max_abs,
        stats.ssim,
        written
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    ))
}

#[test]
fn every_reference_matches_vtk_within_its_tolerance() {
    let frames = reference_frames();
    assert!(
        !frames.is_empty(),
        "no reference/<scene>/frame_NNNN.exr found (scripts/update_refs makes them)"
    );
    let mut failures = Vec::new();
    for (scene, frame, path) in &frames {
        match check(scene, *frame, path) {
            Ok(s) => eprintln!(
                "vtk reference {scene} frame {frame}: RMSE {:.5} max {:.4} SSIM {:.5}",
                s.rmse, s.max_abs, s.ssim
            ),
            Err(m) => failures.push(format!("{scene} frame {frame}: {m}")),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} VTK reference frames differ:\n  {}",
        failures.len(),
        frames.len(),
        failures.join("\n  ")
    );
}

#[test]
fn every_reference_folder_says_how_it_was_made() {
    for (scene, _, path) in reference_frames() {
        let dir = path.parent().unwrap();
        let readme = std::fs::read_to_string(dir.join("README.md"))
            .unwrap_or_else(|_| panic!("{}: no README.md", dir.display()));
        for word in ["VTK", "threads", "command"] {
            assert!(
                readme.to_lowercase().contains(&word.to_lowercase()),
                "{scene}/README.md does not mention {word}"
            );
        }
        assert!(
            dir.join("tolerance.toml").is_file(),
            "{scene}: no tolerance.toml"
        );
        assert!(
            repo()
                .join("scenes")
                .join(format!("{scene}.toml"))
                .is_file(),
            "{scene}: no scenes/{scene}.toml"
        );
    }
}

#[test]
fn diff_cli_exit_codes_follow_idiff() {
    use volbatch::tools::diff::write_planes;
    let dir = crate::common::scratch("diff_cli_exit_codes");
    let flat = |w: usize, h: usize, v: f32| {
        Planes::from_rgba(w, h, std::iter::repeat_n([v, v, v, 1.0], w * h))
    };
    let (a, b, c) = (dir.join("a.exr"), dir.join("b.exr"), dir.join("c.exr"));
    write_planes(&a, &flat(8, 6, 0.5)).unwrap();
    write_planes(&b, &flat(8, 6, 0.52)).unwrap();
    write_planes(&c, &flat(6, 8, 0.5)).unwrap();
    let run = |args: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_volbatch"))
            .arg("diff")
            .args(args)
            .output()
            .unwrap();
        (
            out.status.code().unwrap(),
            String::from_utf8_lossy(&out.stdout).to_string(),
        )
    };
    let s = |p: &PathBuf| p.to_str().unwrap().to_string();
    let (code, text) = run(&[&s(&a), &s(&a)]);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("SSIM") && text.contains("PASS"), "{text}");
    assert_eq!(run(&[&s(&a), &s(&b)]).0, 2, "default --fail 1e-3");
    assert_eq!(run(&[&s(&a), &s(&b), "--fail", "0.05"]).0, 0);
    assert_eq!(
        run(&[&s(&a), &s(&b), "--fail", "0.05", "--warn", "0.01"]).0,
        1
    );
    assert_eq!(
        run(&[&s(&a), &s(&b), "--metric", "rmse", "--fail", "0.01"]).0,
        2
    );
    assert_eq!(
        run(&[&s(&a), &s(&b), "--metric", "psnr", "--fail", "30"]).0,
        0
    );
    assert_eq!(run(&[&s(&a), &s(&c)]).0, 3, "size mismatch");
    assert_eq!(
        run(&[&s(&a), &s(&dir.join("missing.exr"))]).0,
        4,
        "file error"
    );
    let d = dir.join("d.exr");
    assert_eq!(
        run(&[&s(&a), &s(&b), "--fail", "0.05", "--out", &s(&d)]).0,
        0
    );
    let img = volbatch::output::read_exr(&d).unwrap();
    assert!((img.channel("R").unwrap()[0] - 0.02).abs() < 1e-6);
}
