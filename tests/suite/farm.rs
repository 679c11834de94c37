//! Animation and farm operation end to end: tracks and camera motion against closed forms,
//! `--dry-run` JSON, shards covering a sequence, `--resume` after SIGKILL, SIGTERM, exit
//! codes, time-varying volume files, the manifest.

use crate::common::{plan, plan_error, repo, scratch, volbatch};
use glam::DVec3;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use volbatch::output::read_exr;

/// A small scene (32 x 24, 12 frames) with `extra` appended.
fn scene(extra: &str) -> String {
    format!(
        r#"
[output]
path = "out/f.####.exr"
width = 32
height = 24
frames = "0-11"
[camera]
position = [0.0, -5.0, 0.0]
up = [0.0, 0.0, 1.0]
[volume.sphere]
radius = 0.7
[volume.grid]
dimensions = [16, 16, 16]
[transfer]
color = [[0.0, 1.0, 0.5, 0.2], [1.0, 0.2, 0.5, 1.0]]
opacity = [[0.0, 0.0], [0.5, 0.3], [1.0, 0.6]]
unit_distance = 0.2
{extra}
"#
    )
}

fn write_scene(dir: &Path, text: &str) -> String {
    let p = dir.join("scene.toml");
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

fn json_lines(stdout: &str) -> Vec<Value> {
    stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect()
}

fn events<'a>(lines: &'a [Value], kind: &str) -> Vec<&'a Value> {
    lines.iter().filter(|v| v["event"] == kind).collect()
}

/// The file names in a directory, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut n: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    n.sort();
    n
}

fn exr_names(dir: &Path) -> Vec<String> {
    names(dir)
        .into_iter()
        .filter(|n| n.ends_with(".exr"))
        .collect()
}

/// Pixels of a frame (all channels) for bit comparison.
fn pixels(path: &Path) -> Vec<(String, Vec<u32>)> {
    let img = read_exr(path).unwrap_or_else(|e| panic!("{e}"));
    img.channels
        .into_iter()
        .map(|(n, v)| (n, v.into_iter().map(f32::to_bits).collect()))
        .collect()
}

fn same_frames(a: &Path, b: &Path) {
    let (na, nb) = (exr_names(a), exr_names(b));
    assert_eq!(na, nb);
    for n in na {
        assert!(pixels(&a.join(&n)) == pixels(&b.join(&n)), "{n} differs");
    }
}

#[test]
fn tracks_match_closed_forms() {
    let p = plan(&scene(
        r#"
[[track]]
target = "camera.fov"
keys = [[0, 30.0], [10, 50.0]]
[[track]]
target = "camera.focal_point"
keys = [[0, [0, 0, 0]], [4, [1, 0, 0]], [8, [1, 1, 0]]]
interpolation = "hold"
[[track]]
target = "camera.up"
keys = [[0, [0, 0, 1]], [5, [0, 0.2, 1]], [8, [0.3, 0, 1]], [11, [0, 0, 1]]]
interpolation = "catmull-rom"
[[track]]
target = "render.step"
keys = [[0, 1.0], [10, 2.0]]
[[track]]
target = "transfer.scale"
keys = [[0, 1.0], [10, 2.0]]
ease = "in-out"
"#,
    ));
    let at = |f| p.frame(f);
    assert_eq!(at(5).camera.fov_degrees, 40.0);
    assert_eq!(at(11).camera.fov_degrees, 50.0);
    assert_eq!(at(3).camera.focal_point, DVec3::ZERO);
    assert_eq!(at(4).camera.focal_point, DVec3::X);
    assert_eq!(at(9).camera.focal_point, DVec3::new(1.0, 1.0, 0.0));
    for (f, up) in [
        (0, [0.0, 0.0, 1.0]),
        (5, [0.0, 0.2, 1.0]),
        (8, [0.3, 0.0, 1.0]),
    ] {
        assert!(
            (at(f).camera.up - DVec3::from_array(up)).length() < 1e-12,
            "frame {f}"
        );
    }
    // The grid spans [-1, 1] with 16 points: voxel = 2/15; step 1.5 voxels at frame 5.
    assert!((at(5).step - 1.5 * 2.0 / 15.0).abs() < 1e-12);
    // Smoothstep at u = 0.3: 3u^2 - 2u^3 = 0.216.
    assert!((at(3).transfer_scale - 1.216).abs() < 1e-12);
    let want = p.animation.transfer.remapped(1.216, 0.0);
    assert_eq!(at(3).transfer, want);
    assert_eq!(at(0).transfer, p.animation.transfer);
}

#[test]
fn transfer_shift_is_the_same_as_shifted_nodes() {
    let shifted = plan(&scene(
        "[[track]]\ntarget = \"transfer.shift\"\nkeys = [[0, 0.25]]\n",
    ));
    let moved = plan(
        &scene("").replace(
            "color = [[0.0, 1.0, 0.5, 0.2], [1.0, 0.2, 0.5, 1.0]]\nopacity = [[0.0, 0.0], [0.5, 0.3], [1.0, 0.6]]",
            "color = [[0.25, 1.0, 0.5, 0.2], [1.25, 0.2, 0.5, 1.0]]\nopacity = [[0.25, 0.0], [0.75, 0.3], [1.25, 0.6]]",
        ),
    );
    assert_eq!(shifted.frame(0).transfer, moved.animation.transfer);
    let a = crate::common::render(&shifted, 0);
    let b = crate::common::render(&moved, 0);
    assert_eq!(a.pixels, b.pixels);
}

#[test]
fn orbit_with_radius_and_elevation_and_constant_speed_path() {
    let p = plan(&scene(
        "[camera.orbit]\naxis = [0, 0, 1]\nradius = 4.0\nelevation = 30.0\nturns = 1.0\n",
    ));
    for f in [0, 3, 7] {
        let phase = std::f64::consts::TAU * f as f64 / 12.0;
        let (r, e) = (4.0, 30f64.to_radians());
        // Phase 0 is the position's own azimuth: -y.
        let want = DVec3::new(
            r * e.cos() * phase.sin(),
            -r * e.cos() * phase.cos(),
            r * e.sin(),
        );
        let got = p.frame(f).camera.position;
        assert!((got - want).length() < 1e-12, "frame {f}: {got} vs {want}");
    }
    let p = plan(&scene(
        "[camera.path]\npoints = [[0, -5, 0], [3, -5, 0], [3, -5, 4]]\nstart = 1\nend = 8\n",
    ));
    let pos: Vec<DVec3> = (0..12).map(|f| p.frame(f).camera.position).collect();
    assert_eq!(pos[0], DVec3::new(0.0, -5.0, 0.0));
    assert_eq!(pos[1], DVec3::new(0.0, -5.0, 0.0));
    for f in 1..8 {
        assert!(
            ((pos[f + 1] - pos[f]).length() - 1.0).abs() < 1e-12,
            "frame {f}"
        );
    }
    assert_eq!(pos[11], DVec3::new(3.0, -5.0, 4.0));
}

#[test]
fn quickstart_orbit_turns_about_its_axis() {
    let text = std::fs::read_to_string(repo().join("scenes/quickstart.toml")).unwrap();
    let scene =
        volbatch::scene::Scene::parse(&repo().join("scenes/quickstart.toml"), text).unwrap();
    let p = volbatch::plan::Plan::new(&scene).unwrap();
    // 8 frames, one turn: frame 2 is a quarter turn of v = (0, -5.5, 2.5) about the axis
    // n = (0, 1, 1) / sqrt(2): n x v + n (n . v) = (4 sqrt(2), -1.5, -1.5).
    let c = p.frame(2).camera;
    let want = DVec3::new(4.0 * 2f64.sqrt(), -1.5, -1.5);
    assert!((c.position - want).length() < 1e-12, "{}", c.position);
}

#[test]
fn track_errors_point_at_the_track() {
    let e = plan_error(&scene(
        "[[track]]\ntarget = \"camera.zoom\"\nkeys = [[0, 1.0]]\n",
    ));
    assert!(
        e.contains("test.toml:19:10: unknown track target `camera.zoom`"),
        "{e}"
    );
    assert!(
        e.contains("camera.position, camera.focal_point") && e.contains("transfer.shift"),
        "{e}"
    );
    let e = plan_error(&scene(
        "[[track]]\ntarget = \"camera.fov\"\nkeys = [[0, [1, 2, 3]]]\n",
    ));
    assert!(
        e.contains("test.toml:20:8: key 0 of `camera.fov`: the value must be a number"),
        "{e}"
    );
    let e = plan_error(&scene(
        "[[track]]\ntarget = \"camera.position\"\nkeys = [[0, 1.0]]\n",
    ));
    assert!(e.contains("must be a vector of 3 numbers"), "{e}");
    let e = plan_error(&scene(
        "[[track]]\ntarget = \"camera.fov\"\nkeys = [[5, 20.0], [2, 30.0]]\n",
    ));
    assert!(e.contains("key frames must increase"), "{e}");
    let e = plan_error(&scene(
        "[[track]]\ntarget = \"camera.fov\"\nkeys = [[0, 200.0]]\n",
    ));
    assert!(e.contains("200 must be in (0, 180) degrees"), "{e}");
    let e = plan_error(&scene(
        "[camera.orbit]\n[[track]]\ntarget = \"camera.position\"\nkeys = [[0, [0, -4, 0]]]\n",
    ));
    assert!(e.contains("already animated by [camera.orbit]"), "{e}");
    let e = plan_error(&scene(
        "[[track]]\ntarget = \"camera.fov\"\nkeys = [[0, 20.0]]\nease = \"wobble\"\n",
    ));
    assert!(e.contains("unknown variant `wobble`"), "{e}");
}

#[test]
fn dry_run_prints_each_frame_as_json() {
    let dir = scratch("farm-dry-run");
    let s = write_scene(
        &dir,
        &scene("[[track]]\ntarget = \"camera.fov\"\nkeys = [[0, 20.0], [10, 40.0]]\n"),
    );
    let (code, stdout, stderr) = volbatch(&["render", &s, "--dry-run", "--frames", "0-10x5"]);
    assert_eq!(code, 0, "{stderr}");
    let lines = json_lines(&stdout);
    let fovs: Vec<f64> = lines
        .iter()
        .map(|l| l["camera"]["fov"].as_f64().unwrap())
        .collect();
    assert_eq!(fovs, [20.0, 30.0, 40.0]);
    assert_eq!(lines[1]["frame"], 5);
    assert_eq!(
        lines[1]["camera"]["position"],
        serde_json::json!([0.0, -5.0, 0.0])
    );
    assert_eq!(lines[1]["transfer"]["scale"], 1.0);
    assert!(lines[1]["output"]
        .as_str()
        .unwrap()
        .ends_with("out/f.0005.exr"));
    assert!(!dir.join("out").exists(), "a dry run writes nothing");
}

#[test]
fn shards_and_chunks_render_every_frame_once_and_identically() {
    let dir = scratch("farm-shards");
    let s = write_scene(&dir, &scene("[camera.orbit]\nturns = 0.25\n"));
    let whole = dir.join("whole/f.####.exr");
    let (code, _, stderr) = volbatch(&[
        "render",
        &s,
        "--output",
        whole.to_str().unwrap(),
        "--progress",
        "none",
    ]);
    assert_eq!(code, 0, "{stderr}");
    for (flag, n) in [("--shard", 3), ("--chunk", 5)] {
        let out = dir.join(format!("{flag}/f.####.exr").trim_start_matches('-'));
        let mut seen = Vec::new();
        for i in 0..n {
            let (code, stdout, stderr) = volbatch(&[
                "render",
                &s,
                flag,
                &format!("{i}/{n}"),
                "--output",
                out.to_str().unwrap(),
                "--progress",
                "json",
                "--threads",
                "1",
            ]);
            assert_eq!(code, 0, "{stderr}");
            let lines = json_lines(&stdout);
            seen.extend(
                events(&lines, "frame_finished")
                    .iter()
                    .map(|v| v["frame"].as_i64().unwrap()),
            );
        }
        seen.sort();
        assert_eq!(seen, (0..12).collect::<Vec<_>>(), "{flag}");
        same_frames(&dir.join("whole"), out.parent().unwrap());
        let manifests: Vec<String> = names(out.parent().unwrap())
            .into_iter()
            .filter(|n| n.ends_with(".json"))
            .collect();
        assert_eq!(manifests.len(), n, "{manifests:?}");
    }
}

#[test]
fn resume_after_sigkill_gives_the_uninterrupted_frames() {
    let dir = scratch("farm-resume");
    // Bigger frames so the job is still running when it is killed.
    let text = scene("[camera.orbit]\nturns = 0.5\n")
        .replace("width = 32", "width = 160")
        .replace("height = 24", "height = 120")
        .replace("dimensions = [16, 16, 16]", "dimensions = [48, 48, 48]");
    let s = write_scene(&dir, &text);
    let clean = dir.join("clean/f.####.exr");
    let (code, _, stderr) = volbatch(&[
        "render",
        &s,
        "--output",
        clean.to_str().unwrap(),
        "--progress",
        "none",
    ]);
    assert_eq!(code, 0, "{stderr}");

    let out = dir.join("killed/f.####.exr");
    let mut child = Command::new(env!("CARGO_BIN_EXE_volbatch"))
        .args([
            "render",
            &s,
            "--output",
            out.to_str().unwrap(),
            "--progress",
            "json",
        ])
        .args(["--threads", "1", "--frames-in-flight", "1"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut finished = 0;
    for line in BufReader::new(child.stdout.take().unwrap()).lines() {
        if line.unwrap().contains("\"frame_finished\"") {
            finished += 1;
            if finished == 3 {
                break;
            }
        }
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let killed = out.parent().unwrap();
    let before = exr_names(killed);
    assert!(before.len() >= 3 && before.len() < 12, "{before:?}");
    for n in &before {
        read_exr(&killed.join(n)).unwrap_or_else(|e| panic!("a partial frame {n}: {e}"));
    }

    let (code, stdout, stderr) = volbatch(&[
        "render",
        &s,
        "--output",
        out.to_str().unwrap(),
        "--resume",
        "--progress",
        "json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let lines = json_lines(&stdout);
    assert_eq!(events(&lines, "frame_skipped").len(), before.len());
    assert_eq!(events(&lines, "frame_finished").len(), 12 - before.len());
    assert!(
        names(killed).iter().all(|n| !n.contains(".tmp-")),
        "{:?}",
        names(killed)
    );
    same_frames(clean.parent().unwrap(), killed);

    // A frame from another scene (different hash) is not "complete": it is rendered again.
    let other = write_scene(&dir, &text.replace("turns = 0.5", "turns = 0.75"));
    let (code, stdout, _) = volbatch(&[
        "render",
        &other,
        "--output",
        out.to_str().unwrap(),
        "--resume",
        "--frames",
        "3",
        "--progress",
        "json",
    ]);
    assert_eq!(code, 0);
    assert_eq!(events(&json_lines(&stdout), "frame_finished").len(), 1);
}

#[test]
fn sigterm_finishes_the_frame_in_flight_and_exits_143() {
    let dir = scratch("farm-sigterm");
    let text = scene("")
        .replace("width = 32", "width = 160")
        .replace("height = 24", "height = 120")
        .replace("dimensions = [16, 16, 16]", "dimensions = [48, 48, 48]");
    let s = write_scene(&dir, &text);
    let out = dir.join("out/f.####.exr");
    let mut child = Command::new(env!("CARGO_BIN_EXE_volbatch"))
        .args([
            "render",
            &s,
            "--output",
            out.to_str().unwrap(),
            "--progress",
            "json",
            "--threads",
            "1",
            "--frames-in-flight",
            "1",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    for line in lines.by_ref() {
        if line.unwrap().contains("\"frame_started\"") {
            break;
        }
    }
    let pid = child.id().to_string();
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let rest: Vec<Value> = lines
        .map(|l| serde_json::from_str(&l.unwrap()).unwrap())
        .collect();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(143));
    let done = events(&rest, "frame_finished").len();
    assert!(
        (1..12).contains(&done),
        "the frame in flight finishes, the rest wait: {done}"
    );
    let summary = events(&rest, "summary")[0];
    assert_eq!(summary["interrupted"], "SIGTERM");
    assert_eq!(exr_names(out.parent().unwrap()).len(), done);
    let manifest: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/f.manifest.json")).unwrap())
            .unwrap();
    let statuses: Vec<&str> = manifest["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["status"].as_str().unwrap())
        .collect();
    assert_eq!(
        statuses.iter().filter(|s| **s == "not-rendered").count(),
        12 - done
    );
}

#[test]
fn exit_codes() {
    let dir = scratch("farm-exit-codes");
    let s = write_scene(&dir, &scene(""));
    let out = dir.join("o/f.####.exr");
    let o = out.to_str().unwrap();
    for bad in [
        vec!["--shard", "3/3"],
        vec!["--chunk", "x"],
        vec!["--shard", "slurm"],
        vec!["--frames", "1-5x0"],
    ] {
        let mut args = vec!["render", &s, "--output", o];
        args.extend(bad.iter());
        let (code, _, stderr) = volbatch(&args);
        assert_eq!(code, 2, "{bad:?}: {stderr}");
    }
    // An output folder that cannot be written is found before the first frame: exit 1,
    // saying that nothing was rendered, with no frame started.
    std::fs::write(dir.join("blocker"), "a file, not a directory").unwrap();
    let blocked = dir.join("blocker/f.####.exr");
    let (code, stdout, stderr) = volbatch(&[
        "render",
        &s,
        "--output",
        blocked.to_str().unwrap(),
        "--frames",
        "0-2",
        "--progress",
        "json",
    ]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("blocker: cannot write frames in this folder")
            && stderr.contains("no frame was rendered"),
        "{stderr}"
    );
    assert!(!stderr.contains("the others were rendered"), "{stderr}");
    assert!(
        events(&json_lines(&stdout), "frame_started").is_empty(),
        "{stdout}"
    );
}

/// Writes `n` small .vti files data/sim.000k.vti with value k + 1 everywhere.
fn write_sequence(dir: &Path, n: usize) {
    use volbatch::volume::{Geometry, Volume, VoxelData};
    std::fs::create_dir_all(dir.join("data")).unwrap();
    for k in 0..n {
        let g = Geometry::new([8, 8, 8], DVec3::splat(-1.0), DVec3::splat(2.0 / 7.0));
        let values: Vec<f32> = (0..512)
            .map(|i| (k as f32 + 1.0) * 0.25 * (i % 8) as f32 / 7.0)
            .collect();
        let v = Volume::new(g, VoxelData::F32(values)).unwrap();
        volbatch::volume::vtk::write_vti(&dir.join(format!("data/sim.{k:04}.vti")), &v, "density")
            .unwrap();
    }
}

fn sequence_scene(keys: &str) -> String {
    scene("").replace(
        "[volume.sphere]\nradius = 0.7\n[volume.grid]\ndimensions = [16, 16, 16]\n",
        &format!("[volume]\n{keys}\n"),
    )
}

#[test]
fn time_varying_volumes_load_the_files_their_frames_need() {
    let dir = scratch("farm-sequence");
    write_sequence(&dir, 3);
    let s = write_scene(
        &dir,
        &sequence_scene("source = \"data/sim.####.vti\"\nframe_step = 0.5\nframe_offset = 0"),
    );
    let (code, stdout, stderr) = volbatch(&["render", &s, "--dry-run", "--frames", "0-5"]);
    assert_eq!(code, 0, "{stderr}");
    let files: Vec<String> = json_lines(&stdout)
        .iter()
        .map(|l| {
            PathBuf::from(l["volume"].as_str().unwrap())
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    assert_eq!(
        files,
        [
            "sim.0000.vti",
            "sim.0000.vti",
            "sim.0001.vti",
            "sim.0001.vti",
            "sim.0002.vti",
            "sim.0002.vti"
        ]
    );

    for in_flight in ["1", "4"] {
        let out = dir.join(format!("out{in_flight}/f.####.exr"));
        let (code, _, stderr) = volbatch(&[
            "render",
            &s,
            "--frames",
            "0-5",
            "--output",
            out.to_str().unwrap(),
            "--frames-in-flight",
            in_flight,
            "--progress",
            "none",
        ]);
        assert_eq!(code, 0, "{stderr}");
        let d = out.parent().unwrap();
        assert!(pixels(&d.join("f.0000.exr")) == pixels(&d.join("f.0001.exr")));
        assert!(pixels(&d.join("f.0001.exr")) != pixels(&d.join("f.0002.exr")));
    }
    same_frames(&dir.join("out1"), &dir.join("out4"));
    // A shard whose frames need only the last file does not need the others.
    std::fs::remove_file(dir.join("data/sim.0000.vti")).unwrap();
    let out = dir.join("late/f.####.exr");
    let (code, _, stderr) = volbatch(&[
        "render",
        &s,
        "--frames",
        "4-5",
        "--output",
        out.to_str().unwrap(),
        "--progress",
        "none",
    ]);
    assert_eq!(code, 0, "{stderr}");
    // Missing input data: exit 3, naming the file.
    let (code, _, stderr) = volbatch(&[
        "render",
        &s,
        "--frames",
        "0-5",
        "--output",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("sim.0000.vti"), "{stderr}");
    let (code, _, stderr) = volbatch(&[
        "render",
        &s,
        "--frames",
        "2-9",
        "--output",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 3, "{stderr}");
    assert!(
        stderr.contains("sim.0003.vti") && stderr.contains("sim.0004.vti"),
        "{stderr}"
    );

    let list = write_scene(
        &dir,
        &sequence_scene("sources = [\"data/sim.0001.vti\", \"data/sim.0002.vti\"]"),
    );
    let (code, stdout, stderr) = volbatch(&["render", &list, "--dry-run", "--frames", "0-1"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(json_lines(&stdout)[1]["volume"]
        .as_str()
        .unwrap()
        .ends_with("sim.0002.vti"));
    let (code, _, stderr) = volbatch(&[
        "render",
        &list,
        "--frames",
        "0-2",
        "--progress",
        "none",
        "--output",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("frame 2 needs volume file number 2, but `sources` lists 2 files"),
        "{stderr}"
    );
}

#[test]
fn manifest_records_frames_hashes_and_settings() {
    let dir = scratch("farm-manifest");
    let s = write_scene(&dir, &scene(""));
    let out = dir.join("m/f.####.exr");
    let (code, _, stderr) = volbatch(&[
        "render",
        &s,
        "--frames",
        "0-3",
        "--output",
        out.to_str().unwrap(),
        "--progress",
        "none",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let m: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("m/f.manifest.json")).unwrap())
            .unwrap();
    assert_eq!(m["scene_hash"].as_str().unwrap().len(), 64);
    assert_eq!(m["settings"]["width"], 32);
    let frames = m["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 4);
    for f in frames {
        assert_eq!(f["status"], "rendered");
        let file = PathBuf::from(f["file"].as_str().unwrap());
        let (code, stdout, _) = volbatch(&["pixel-hash", file.to_str().unwrap()]);
        assert_eq!(code, 0);
        assert_eq!(
            stdout.split_whitespace().next().unwrap(),
            f["pixels_sha256"].as_str().unwrap()
        );
        assert!(f["seconds"].as_f64().unwrap() > 0.0);
        assert_eq!(f["file_sha256"].as_str().unwrap().len(), 64);
    }
    assert_eq!(m["summary"]["rendered"], 4);
}

#[test]
fn progress_lines_report_samples_and_the_error_estimate() {
    let dir = scratch("farm-progress-fields");
    // An orthographic camera square on the box: every ray crosses 15 voxels of 2/15.
    let text = scene("[render]\nstep = 1.0\n").replace(
        "position = [0.0, -5.0, 0.0]",
        "position = [0.0, -5.0, 0.0]\nprojection = \"orthographic\"\nparallel_scale = 0.5",
    );
    let s = write_scene(&dir, &text);
    let out = dir.join("a/f.####.exr");
    let (code, stdout, stderr) = volbatch(&[
        "render",
        &s,
        "--frames",
        "0",
        "--output",
        out.to_str().unwrap(),
        "--progress",
        "json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let lines = json_lines(&stdout);
    let done = events(&lines, "frame_finished");
    assert_eq!(
        done[0]["samples"].as_u64(),
        Some(32 * 24 * 15),
        "{:?}",
        done[0]
    );
    assert!(done[0]["error_estimate"].is_null());
    let adaptive = write_scene(
        &dir,
        &text.replace("step = 1.0", "step = 1.0\nintegrator = \"adaptive\""),
    );
    let (code, stdout, stderr) = volbatch(&[
        "render",
        &adaptive,
        "--frames",
        "0",
        "--output",
        out.to_str().unwrap(),
        "--progress",
        "json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let lines = json_lines(&stdout);
    let e = events(&lines, "frame_finished")[0]["error_estimate"]
        .as_f64()
        .expect("adaptive reports an estimate");
    assert!(e > 0.0 && e < 0.1, "{e}");
}

/// Two jobs writing the same frames from separate PID namespaces (two containers on shared
/// storage, both processes PID 1): every frame on disk is one job's whole frame, and neither
/// job sees a write fail. Skipped, with the reason, where `unshare --pid` is not allowed.
#[test]
fn writers_in_separate_pid_namespaces_never_splice_a_frame() {
    let allowed = Command::new("unshare")
        .args(["--pid", "--fork", "true"])
        .status()
        .is_ok_and(|s| s.success());
    if !allowed {
        eprintln!("skipped: `unshare --pid --fork` is not allowed here (needs CAP_SYS_ADMIN)");
        return;
    }
    let dir = scratch("farm-pid-namespaces");
    let big = |colour: &str| {
        scene("")
            .replace("width = 32\nheight = 24", "width = 512\nheight = 384")
            .replace("frames = \"0-11\"", "frames = \"0-3\"")
            .replace("[0.0, 1.0, 0.5, 0.2], [1.0, 0.2, 0.5, 1.0]", colour)
            .replace(
                "path = \"out/f.####.exr\"",
                "path = \"../shared/f.####.exr\"",
            )
    };
    let jobs = ["a", "b"].map(|name| {
        let d = dir.join(name);
        std::fs::create_dir_all(&d).unwrap();
        let colour = match name {
            "a" => "[0.0, 1.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]",
            _ => "[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]",
        };
        write_scene(&d, &big(colour))
    });
    // Each job's own frames, rendered alone: what a frame on disk may be.
    let alone: Vec<Vec<String>> = jobs
        .iter()
        .map(|scene| {
            let out = dir.join("alone.####.exr");
            let out = out.to_str().unwrap();
            let (code, _, err) =
                volbatch(&["render", scene, "--output", out, "-q", "--no-manifest"]);
            assert_eq!(code, 0, "{err}");
            (0..4)
                .map(|f| {
                    volbatch::output::manifest::exr_pixels_hash(
                        &dir.join(format!("alone.{f:04}.exr")),
                    )
                    .unwrap()
                })
                .collect()
        })
        .collect();
    assert_ne!(
        alone[0][0], alone[1][0],
        "the two jobs must render different frames"
    );
    let exe = env!("CARGO_BIN_EXE_volbatch");
    for round in 0..4 {
        let children: Vec<_> = jobs
            .iter()
            .map(|scene| {
                Command::new("unshare")
                    .args([
                        "--pid",
                        "--fork",
                        "--kill-child",
                        exe,
                        "render",
                        scene,
                        "-q",
                    ])
                    .args(["--no-manifest", "--threads", "1"])
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for child in children {
            let out = child.wait_with_output().unwrap();
            assert!(
                out.status.success(),
                "round {round}: a job failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        for (f, (a, b)) in alone[0].iter().zip(&alone[1]).enumerate() {
            let path = dir.join(format!("shared/f.{f:04}.exr"));
            let hash = volbatch::output::manifest::exr_pixels_hash(&path).unwrap();
            assert!(
                &hash == a || &hash == b,
                "round {round}: frame {f} is neither job's whole frame"
            );
        }
        let leftovers: Vec<String> = names(&dir.join("shared"))
            .into_iter()
            .filter(|n| n.ends_with(".tmp"))
            .collect();
        assert!(leftovers.is_empty(), "round {round}: {leftovers:?}");
    }
}
