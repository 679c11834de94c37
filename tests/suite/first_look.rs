//! What a new user meets first: warnings before a wasted render, `info` on volumes and
//! frames, quick looks (size overrides, PNG frames, contact sheets, small previews,
//! framing, transparency), errors that point at the scene, and `diff` for CI.

use crate::common::{plan, repo, scratch, volbatch};
use serde_json::Value;
use std::path::Path;
use volbatch::output::read_exr;

/// A ramp of values -0.5 .. 0.5 along x on [-1, 1]^3 (9^3 grid), seen along -z, with
/// `extra` TOML appended (tables only) and `transfer` as the `[transfer]` body.
fn ramp(transfer: &str, extra: &str) -> String {
    format!(
        r#"
[output]
path = "target/test-scratch/first-look/f.####.exr"
width = 32
height = 24
frames = "0-3"
[camera]
position = [0.0, 0.0, 5.0]
[volume.ramp]
[volume.grid]
dimensions = [9, 9, 9]
[transfer]
{transfer}
{extra}
"#
    )
}

const TF: &str = "color = [[0, 1, 1, 1]]\nopacity = [[-0.5, 0], [0.5, 0.5]]";

fn warnings(text: &str) -> Vec<String> {
    plan(text).warnings
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

/// `text` with its frames written next to the scene file.
fn local(text: &str) -> String {
    text.replace("target/test-scratch/first-look/", "")
}

/// The sound ramp scene, written to `dir/s.toml` with its frames beside it.
fn sound_scene_in(dir: &Path) -> String {
    write(dir, "s.toml", &local(&ramp(TF, "")))
}

#[test]
fn a_sound_scene_has_no_warnings() {
    assert_eq!(warnings(&ramp(TF, "")), Vec::<String>::new());
}

#[test]
fn scenes_that_would_render_nothing_are_warned_about_at_their_keys() {
    let cases = [
        (
            ramp(
                "color = [[0, 1, 1, 1]]\nopacity = [[1000, 0], [2000, 1]]",
                "",
            ),
            "test.toml:14:11: the transfer function shows none of the data's values [-0.5, 0.5]",
        ),
        (
            ramp(TF, "[[isosurface]]\nvalue = 5000.0"),
            "test.toml:16:9: isosurface value 5000 is outside the data's values",
        ),
        (
            ramp(TF, "[[slice]]\naxis = \"z\"\nfraction = 1.5"),
            "test.toml:17:12: slice fraction 1.5 is outside [0, 1]: the slice is never drawn",
        ),
        (
            ramp(TF, "[[slice]]\naxis = \"x\"\nposition = 7.0"),
            "slice position 7 is outside the volume's extent [-1, 1] along x",
        ),
        (
            ramp(TF, "[scalar_clip]\nranges = [[600.0, 900.0]]"),
            "test.toml:16:10: scalar_clip range(s) [600, 900] lie outside the data's values",
        ),
        (
            ramp(TF, "").replace(
                "position = [0.0, 0.0, 5.0]",
                "position = [0.0, 0.0, 5.0]\nfocal_point = [0.0, 0.0, 10.0]",
            ),
            "no primary ray hits the volume's box in any frame of the job",
        ),
        (
            ramp(
                "color = [[0, 255, 128, 0]]\nopacity = [[-0.5, 0], [0.5, 0.5]]",
                "",
            ),
            "[transfer] color has components up to 255",
        ),
    ];
    for (text, want) in cases {
        let w = warnings(&text);
        assert_eq!(w.len(), 1, "{want}: {w:?}");
        assert!(w[0].contains(want), "want `{want}` in `{}`", w[0]);
    }
}

/// Warnings go to stderr and into the JSON `job` event; `--strict` makes them an error.
#[test]
fn warnings_reach_stderr_the_job_event_and_strict_mode() {
    let dir = scratch("first-look-warn");
    let text = local(&ramp(TF, "[[isosurface]]\nvalue = 5000.0"));
    let s = write(&dir, "s.toml", &text);
    let (code, stdout, stderr) = volbatch(&[&s, "--progress", "json", "--frames", "0"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains("volbatch: warning: ") && stderr.contains("isosurface value 5000"),
        "{stderr}"
    );
    let job: Value = serde_json::from_str(stdout.lines().next().unwrap()).unwrap();
    assert_eq!(job["event"], "job");
    let w = job["warnings"].as_array().unwrap();
    assert!(
        w.len() == 1 && w[0].as_str().unwrap().contains("isosurface"),
        "{job}"
    );
    std::fs::remove_file(dir.join("f.0000.exr")).unwrap();
    let (code, stdout, stderr) = volbatch(&[&s, "--strict", "--frames", "0"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("--strict: the scene has 1 warning(s)"),
        "{stderr}"
    );
    assert!(stdout.is_empty() && !dir.join("f.0000.exr").exists());
}

#[test]
fn info_prints_histograms_percentiles_sums_and_the_cell_centre_origin() {
    let (code, stdout, stderr) =
        volbatch(&["info", "tests/fixtures/vtk/legacy_multi_ascii_v42.vtk"]);
    assert_eq!(code, 0, "{stderr}");
    for want in [
        "percentiles: 1% ",
        ", 5% ",
        ", 50% ",
        ", 95% ",
        ", 99% ",
        "histogram (24 bins",
        " over 24 finite values",
        "rendered on the cell-centre grid: 3 x 2 x 4 points from origin 0.75 -1.125 3",
    ] {
        assert!(stdout.contains(want), "want `{want}` in:\n{stdout}");
    }
    let bins = stdout
        .lines()
        .filter(|l| l.trim_start().starts_with('['))
        .count();
    assert!(bins >= 24, "{stdout}");
}

#[test]
fn info_reads_a_frame_header() {
    let dir = scratch("first-look-info-exr");
    let s = sound_scene_in(&dir);
    let (code, _, stderr) = volbatch(&[&s, "-q", "--frames", "2"]);
    assert_eq!(code, 0, "{stderr}");
    let (code, stdout, stderr) = volbatch(&["info", dir.join("f.0002.exr").to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("32 x 24 pixels"), "{stdout}");
    assert!(
        stdout.contains("A (f32), B (f32), G (f32), R (f32), Z (f32)"),
        "{stdout}"
    );
    for want in [
        ["volbatch/frame", "2"],
        ["volbatch/integrator", "exact"],
        ["software", "volbatch"],
    ] {
        assert!(
            stdout
                .lines()
                .any(|l| l.split_whitespace().take(2).eq(want)),
            "want `{want:?}` in:\n{stdout}"
        );
    }
}

/// `--scale` and `--resolution` change the size without editing the scene; the manifest
/// records it.
#[test]
fn image_size_overrides_are_used_and_recorded() {
    let dir = scratch("first-look-size");
    let s = sound_scene_in(&dir);
    for (flag, value, size) in [
        ("--scale", "0.5", (16, 12)),
        ("--resolution", "20x10", (20, 10)),
    ] {
        let (code, _, stderr) = volbatch(&[&s, "-q", "--frames", "1", flag, value]);
        assert_eq!(code, 0, "{stderr}");
        let img = read_exr(&dir.join("f.0001.exr")).unwrap();
        assert_eq!((img.width, img.height), size, "{flag}");
        let m: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("f.manifest.json")).unwrap())
                .unwrap();
        assert_eq!(
            (
                m["settings"]["width"].as_u64(),
                m["settings"]["height"].as_u64()
            ),
            (Some(size.0 as u64), Some(size.1 as u64))
        );
    }
    let (code, _, stderr) = volbatch(&[&s, "--resolution", "20.5x10", "--dry-run"]);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("--resolution 20.5x10: write the size as WxH in whole pixels"),
        "{stderr}"
    );
}

/// The output format follows the extension: PNG frames, and an error for the others.
#[test]
fn frames_are_written_in_the_format_their_extension_names() {
    let dir = scratch("first-look-format");
    let s = sound_scene_in(&dir);
    let png = dir.join("p.####.png");
    let (code, _, stderr) = volbatch(&[&s, "-q", "--frames", "0-1", "-o", png.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    let bytes = std::fs::read(dir.join("p.0001.png")).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    // --resume knows a finished PNG frame by its text chunks.
    let (code, stdout, _) = volbatch(&[
        &s,
        "--frames",
        "0-1",
        "-o",
        png.to_str().unwrap(),
        "--resume",
        "--progress",
        "json",
    ]);
    assert_eq!(code, 0);
    assert_eq!(stdout.matches("\"frame_skipped\"").count(), 2, "{stdout}");
    for bad in ["x.jpg", "f.####.tif"] {
        let out = dir.join(bad);
        let (code, _, stderr) = volbatch(&[&s, "--frames", "0", "-o", out.to_str().unwrap()]);
        assert_eq!(code, 2, "{bad}");
        assert!(
            stderr.contains("name the frames .exr") && stderr.contains(".png"),
            "{stderr}"
        );
        assert!(std::fs::read_dir(&dir).unwrap().all(|e| {
            let n = e.unwrap().file_name().to_string_lossy().into_owned();
            !n.ends_with(".jpg") && !n.ends_with(".tif")
        }));
    }
    let text = ramp(TF, "").replace("f.####.exr", "f.####.jpg");
    let e = crate::common::plan_error(&text);
    assert!(
        e.starts_with("test.toml:3:8: `.jpg` is not a frame format"),
        "{e}"
    );
}

/// `volbatch png` lays frames out in a grid of `--columns`, with frame labels.
#[test]
fn contact_sheets_are_grids_with_labels() {
    let dir = scratch("first-look-sheet");
    let s = sound_scene_in(&dir);
    let (code, _, stderr) = volbatch(&[&s, "-q"]);
    assert_eq!(code, 0, "{stderr}");
    let frames: Vec<String> = (0..4)
        .map(|f| {
            dir.join(format!("f.{f:04}.exr"))
                .to_str()
                .unwrap()
                .to_string()
        })
        .collect();
    let sheet = dir.join("sheet.png");
    let mut args = vec!["png"];
    args.extend(frames.iter().map(String::as_str));
    args.extend(["-o", sheet.to_str().unwrap(), "--columns", "3", "--labels"]);
    let (code, _, stderr) = volbatch(&args);
    assert_eq!(code, 0, "{stderr}");
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(&sheet).unwrap(),
    ));
    let mut reader = decoder.read_info().unwrap();
    let (w, h) = (reader.info().width, reader.info().height);
    // 3 columns of 32 with 2 gaps of 4; 2 rows of 24 with one gap.
    assert_eq!((w, h), (3 * 32 + 8, 2 * 24 + 4));
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    reader.next_frame(&mut buf).unwrap();
    // The label of the 4th frame ("3") in the second row: its top bar is white.
    let at = |x: usize, y: usize| buf[(y * w as usize + x) * 3];
    assert_eq!((at(1, 29), at(2, 29), at(3, 29)), (255, 255, 255));
    assert_eq!(at(0, 28), 0, "the label's black box");
}

/// `--preview --preview-output` writes the first pass's traced pixels as a small image.
#[test]
fn preview_writes_a_small_image() {
    let dir = scratch("first-look-preview");
    let s = sound_scene_in(&dir);
    let small = dir.join("small.####.png");
    let (code, _, stderr) = volbatch(&[
        &s,
        "--frames",
        "0",
        "--preview",
        "--preview-level",
        "2",
        "--preview-output",
        small.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let (w, h, _) = volbatch::output::png::read_info(&dir.join("small.0000.png")).unwrap();
    assert_eq!((w, h), (8, 6));
    assert_eq!(read_exr(&dir.join("f.0000.exr")).unwrap().width, 32);
}

/// `[camera] fit` (or `--fit`) frames a volume the camera misses.
#[test]
fn fit_frames_the_volume() {
    let away = ramp(TF, "").replace(
        "position = [0.0, 0.0, 5.0]",
        "position = [30.0, 0.0, 0.0]\nfocal_point = [40.0, 0.0, 0.0]\nup = [0.0, 0.0, 1.0]",
    );
    let p = plan(&away.replace("up = [0.0, 0.0, 1.0]", "up = [0.0, 0.0, 1.0]\nfit = true"));
    let c = p.frame(0).camera;
    assert_eq!(c.focal_point, glam::DVec3::ZERO);
    let d = 3f64.sqrt() / 15f64.to_radians().sin();
    assert!(
        (c.position - glam::DVec3::new(-d, 0.0, 0.0)).length() < 1e-9,
        "{c:?}"
    );
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    let dir = scratch("first-look-fit");
    let s = write(&dir, "s.toml", &local(&away));
    let (_, _, unfitted) = volbatch(&[&s, "--dry-run", "--frames", "0"]);
    assert!(
        unfitted.contains("no primary ray hits the volume's box"),
        "{unfitted}"
    );
    let (code, stdout, stderr) = volbatch(&[&s, "--fit", "--dry-run", "--frames", "0"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(!stderr.contains("warning"), "{stderr}");
    let v: Value = serde_json::from_str(stdout.lines().next().unwrap()).unwrap();
    assert_eq!(
        v["camera"]["focal_point"],
        serde_json::json!([0.0, 0.0, 0.0])
    );
}

/// `transparent = true`: no background in the colour, alpha in PNG frames.
#[test]
fn transparent_frames_leave_the_background_out() {
    let dir = scratch("first-look-transparent");
    let text = crate::common::box_scene("color = [[0, 1, 1, 1]]\nopacity = [[0, 0.9]]", "", 8, 6)
        .replace("background = [0.25, 0.5, 0.75]\n", "transparent = true\n")
        .replace("parallel_scale = 0.5", "parallel_scale = 2.0")
        .replace("target/test-scratch/box.exr", "t.png");
    let s = write(&dir, "s.toml", &text);
    let (code, _, stderr) = volbatch(&[&s, "-q"]);
    assert_eq!(code, 0, "{stderr}");
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(dir.join("t.png")).unwrap(),
    ));
    let mut reader = decoder.read_info().unwrap();
    assert_eq!(reader.info().color_type, png::ColorType::Rgba);
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    reader.next_frame(&mut buf).unwrap();
    assert_eq!(
        &buf[..4],
        &[0, 0, 0, 0],
        "the corner misses the box: transparent"
    );
    let centre = (3 * 8 + 4) * 4;
    assert!(
        buf[centre + 3] > 200 && buf[centre] == 255,
        "{:?}",
        &buf[centre..centre + 4]
    );
    let both = text.replace(
        "transparent = true\n",
        "transparent = true\nbackground = [0.1, 0, 0]\n",
    );
    assert!(
        crate::common::plan_error(&both).contains("transparent = true leaves the background out")
    );
}

/// Data-side mistakes point at the scene key, in the user's terms.
#[test]
fn data_errors_point_at_the_scene() {
    let dir = scratch("first-look-errors");
    let file = repo().join("tests/fixtures/vtk/legacy_v3_components.vtk");
    let source = |keys: &str| {
        ramp(TF, "").replace(
            "[volume.ramp]\n[volume.grid]\ndimensions = [9, 9, 9]",
            &format!("[volume]\nsource = \"{}\"\n{keys}", file.display()),
        )
    };
    let run = |text: &str| {
        let s = write(&dir, "s.toml", &local(text));
        volbatch(&[&s, "--dry-run"])
    };
    let (code, _, e) = run(&source("").replace("legacy_v3_components.vtk", "missing.vtk"));
    assert_eq!(code, 3, "{e}");
    assert!(
        e.contains("s.toml:10:10: ") && e.contains("missing.vtk: the volume file does not exist"),
        "{e}"
    );
    let (code, _, e) = run(&source("array = \"pressure\""));
    assert_eq!(code, 2, "{e}");
    assert!(
        e.contains("s.toml:11:9: ")
            && e.contains("no array named \"pressure\"")
            && e.contains("\"three\" (point Float32, 3 components)"),
        "{e}"
    );
    let (code, _, e) = run(&source("array = \"three\"\ncomponent = 7"));
    assert_eq!(code, 2, "{e}");
    assert!(
        e.contains("s.toml:12:13: ") && e.contains("component 7 is out of range"),
        "{e}"
    );
    let (code, _, e) = run(&ramp(
        TF,
        "[[slice]]\naxis = \"z\"\nfraction = 0.5\ncolormap = \"jet\"",
    ));
    assert_eq!(code, 2);
    assert!(e.contains("s.toml:18:12: unknown colormap `jet`"), "{e}");
    let (code, _, e) = run(&ramp(TF, "[scalar_clip]\nranges = [[1.0, 0.0]]"));
    assert_eq!(code, 2);
    assert!(e.contains("s.toml:16:10: scalar_clip range [1, 0]"), "{e}");
    let (code, _, e) = run(&ramp(TF, "").replace("width = 32", "width = 32.5"));
    assert_eq!(code, 2);
    assert!(
        e.contains("s.toml:4:9: width must be a whole number of pixels"),
        "{e}"
    );
    assert!(!e.contains("u32"), "{e}");
}

#[test]
fn a_mistyped_subcommand_is_named_with_the_nearest_one() {
    let (code, _, stderr) = volbatch(&["rendr", "x.toml"]);
    assert_eq!(code, 2);
    assert_eq!(
        stderr.trim(),
        "volbatch: error: unknown subcommand 'rendr' (did you mean 'render'?)"
    );
    let (code, _, stderr) = volbatch(&["infoo", "x.vti"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("(did you mean 'info'?)"), "{stderr}");
    // A scene file is still rendered without the subcommand.
    let (code, _, stderr) = volbatch(&["scenes/quickstart.toml", "--dry-run", "--frames", "0"]);
    assert_eq!(code, 0, "{stderr}");
}

/// `diff --tolerances` applies a reference folder's file; the default threshold passes
/// differences no display shows; the summary line states the metric's limit.
#[test]
fn diff_takes_tolerance_files_and_a_sensible_default() {
    use volbatch::tools::diff::{write_planes, Planes};
    let dir = scratch("first-look-diff");
    let flat = |v: f32| Planes::from_rgba(8, 6, std::iter::repeat_n([v, v, v, 1.0], 48));
    let (a, b, c) = (dir.join("a.exr"), dir.join("b.exr"), dir.join("c.exr"));
    write_planes(&a, &flat(0.5)).unwrap();
    write_planes(&b, &flat(0.5 + 4e-6)).unwrap();
    write_planes(&c, &flat(0.51)).unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (code, out, _) = volbatch(&["diff", &s(&a), &s(&b)]);
    assert_eq!(code, 0, "a 4e-6 difference passes by default: {out}");
    let (code, out, _) = volbatch(&["diff", &s(&a), &s(&b), "--metric", "ssim", "--fail", "0.99"]);
    assert_eq!(code, 0);
    assert!(
        out.contains("limit            SSIM >= 0.99") && !out.contains("over 0.000e0"),
        "{out}"
    );
    let (code, out, _) = volbatch(&["diff", &s(&a), &s(&c), "--metric", "rmse", "--fail", "1e-3"]);
    assert_eq!(code, 2, "an RMS of 0.01 fails a limit of 1e-3: {out}");
    // Into a reader that has gone (`| head`): no panic, and the exit code is still the
    // verdict (info's is success).
    for (args, want) in [
        (
            vec!["diff", &s(&a), &s(&c), "--metric", "rmse", "--fail", "1e-3"],
            2,
        ),
        (vec!["info", &s(&a)], 0),
    ] {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_volbatch"))
            .args(&args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let done = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&done.stderr);
        assert_eq!(done.status.code(), Some(want), "{args:?}: {stderr}");
        assert!(stderr.is_empty(), "{args:?}: {stderr}");
    }
    assert!(
        out.contains("limit            RMS <= 1.000e-3") && !out.contains("over 0.000e0"),
        "{out}"
    );
    let tol = repo().join("reference/ref_ml_persp/tolerance.toml");
    let (code, out, _) = volbatch(&["diff", &s(&a), &s(&b), "--tolerances", &s(&tol)]);
    assert_eq!(code, 0, "{out}");
    assert!(
        out.contains("ok   RMSE") && out.contains("ok   SSIM"),
        "{out}"
    );
    let (code, out, _) = volbatch(&["diff", &s(&a), &s(&c), "--tolerances", &s(&tol)]);
    assert_eq!(code, 2, "{out}");
    assert!(
        out.contains("FAIL RMSE") && out.contains("FAILURE"),
        "{out}"
    );
}

#[test]
fn convert_refuses_to_drop_components() {
    let dir = scratch("first-look-convert");
    let input = "tests/fixtures/vtk/legacy_v3_components.vtk";
    let out = dir.join("x.vti");
    let o = out.to_str().unwrap();
    let (code, _, stderr) = volbatch(&["convert", input, o, "--array", "three"]);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("array \"three\" has 3 components") && stderr.contains("--component 0..2"),
        "{stderr}"
    );
    assert!(!out.exists());
    let (code, _, stderr) =
        volbatch(&["convert", input, o, "--array", "three", "--component", "1"]);
    assert_eq!(code, 0, "{stderr}");
    let (code, info, _) = volbatch(&["info", o]);
    assert_eq!(code, 0);
    // Component 1 of (i, i+1, i+2): values 1..60; named after the array and component.
    assert!(
        info.contains("point \"three_1\"") && info.contains("range [1, 60]"),
        "{info}"
    );
}

/// Paths in JSON lines and manifests are normalised; `--dry-run` says the step's units.
#[test]
fn json_paths_are_normalised_and_the_step_has_units() {
    let (code, stdout, stderr) =
        volbatch(&["scenes/quickstart.toml", "--dry-run", "--frames", "1"]);
    assert_eq!(code, 0, "{stderr}");
    let v: Value = serde_json::from_str(stdout.lines().next().unwrap()).unwrap();
    assert_eq!(v["output"], "out/quickstart/frame.0001.exr");
    assert!(
        (v["step_voxels"].as_f64().unwrap() - 0.5).abs() < 1e-12,
        "{v}"
    );
    assert!((v["voxel"].as_f64().unwrap() - 0.05).abs() < 1e-12, "{v}");
    assert!((v["step"].as_f64().unwrap() - 0.025).abs() < 1e-12, "{v}");
    let dir = scratch("first-look-paths");
    let scene = dir.join("scenes/s.toml");
    std::fs::create_dir_all(scene.parent().unwrap()).unwrap();
    std::fs::write(
        &scene,
        ramp(TF, "").replace("target/test-scratch/first-look/", "../out/"),
    )
    .unwrap();
    let (code, stdout, stderr) = volbatch(&[
        scene.to_str().unwrap(),
        "--frames",
        "0",
        "--progress",
        "json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        !stdout.contains("/../") && stdout.contains("first-look-paths/out/f.0000.exr"),
        "{stdout}"
    );
    let manifest = std::fs::read_to_string(dir.join("out/f.manifest.json")).unwrap();
    assert!(!manifest.contains("/../"), "{manifest}");
}

/// The quickstart's frames show the motion: frames a quarter turn apart differ.
#[test]
fn quickstart_frames_differ_visibly() {
    let p = plan(&std::fs::read_to_string(repo().join("scenes/quickstart.toml")).unwrap());
    let film = |f: i64| crate::common::render(&p, f);
    let (a, b) = (film(0), film(2));
    let rms = (a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(x, y)| {
            (0..3)
                .map(|c| ((x.rgba[c] - y.rgba[c]) as f64).powi(2))
                .sum::<f64>()
        })
        .sum::<f64>()
        / (3 * a.pixels.len()) as f64)
        .sqrt();
    assert!(rms > 0.02, "frames 0 and 2 differ by RMS {rms}");
}

/// A job whose every file is missing names them all.
#[test]
fn every_missing_sequence_file_is_listed() {
    let dir = scratch("first-look-missing");
    let text = ramp(TF, "")
        .replace(
            "[volume.ramp]\n[volume.grid]\ndimensions = [9, 9, 9]",
            "[volume]\nsource = \"data/sim.####.vti\"",
        )
        .replace("target/test-scratch/first-look/", "");
    let s = write(&dir, "s.toml", &text);
    let (code, _, stderr) = volbatch(&[&s, "--dry-run"]);
    assert_eq!(code, 3, "{stderr}");
    assert!(
        stderr.contains("4 volume file(s) the frames need are missing"),
        "{stderr}"
    );
    for n in 0..4 {
        assert!(stderr.contains(&format!("sim.{n:04}.vti")), "{stderr}");
    }
}

/// The terminal summary names the folder the frames went to.
#[test]
fn the_terminal_summary_names_the_output_folder() {
    let dir = scratch("first-look-summary");
    let s = write(
        &dir,
        "s.toml",
        &ramp(TF, "").replace("target/test-scratch/first-look/", "shot/"),
    );
    let (code, _, stderr) = volbatch(&[&s, "--progress", "bar", "--frames", "0-1"]);
    assert_eq!(code, 0, "{stderr}");
    let want = "2 rendered, 0 skipped, 0 failed in ";
    let line = stderr
        .lines()
        .find(|l| l.starts_with(want))
        .unwrap_or_else(|| panic!("{stderr}"));
    assert!(
        line.ends_with(&format!("; frames in {}/shot/", dir.display())),
        "{line}"
    );
}

/// The renderer counts each tile it finishes (what the bar reads), without changing a
/// pixel.
#[test]
fn the_renderer_counts_tiles_as_it_goes() {
    let p = plan(&ramp(TF, "").replace("width = 32", "width = 40"));
    let renderer = p.renderer();
    let counter = renderer.tiles_done();
    let film = renderer.render(&p.volume, &p.frame(0));
    assert_eq!(counter.load(std::sync::atomic::Ordering::Relaxed), 3 * 2);
    assert_eq!(volbatch::render::tiles_per_frame(40, 24), 6);
    assert!(film == crate::common::render(&p, 0));
}
