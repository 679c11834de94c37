//! The `volbatch` binary end to end: exit codes, error messages, frames on disk.

use crate::common::{repo, scratch, volbatch};
use volbatch::output::{read_exr, ATTR_FRAME, ATTR_INTEGRATOR, ATTR_SCENE_HASH, ATTR_STEP};

#[test]
fn quickstart_renders_frames_with_metadata() {
    let dir = scratch("cli-quickstart");
    let pattern = dir.join("q.##.exr");
    let (code, stdout, stderr) = volbatch(&[
        "scenes/quickstart.toml",
        "--frames",
        "2,5",
        "--threads",
        "2",
        "--output",
        pattern.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains(r#""event":"frame_finished","frame":5"#),
        "{stdout}"
    );
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(names, ["q.02.exr", "q.05.exr", "q.manifest.json"]);
    let img = read_exr(&dir.join("q.05.exr")).unwrap();
    assert_eq!((img.width, img.height), (256, 256));
    for c in ["R", "G", "B", "A", "Z"] {
        assert!(img.channel(c).is_some(), "missing channel {c}");
    }
    assert_eq!(img.attributes[ATTR_FRAME], "5");
    assert_eq!(img.attributes[ATTR_INTEGRATOR], "exact");
    assert_eq!(img.attributes[ATTR_SCENE_HASH].len(), 64);
    let step: f64 = img.attributes[ATTR_STEP].parse().unwrap();
    assert!((step - 0.5 * 2.0 / 40.0).abs() < 1e-12, "step {step}");
}

#[test]
fn a_bad_scene_exits_2_naming_file_line_and_column() {
    let dir = scratch("cli-bad-scene");
    let scene = dir.join("bad.toml");
    let text = std::fs::read_to_string(repo().join("scenes/quickstart.toml")).unwrap();
    std::fs::write(&scene, text.replace("fov = 30.0", "fov = 30.0\nzoom = 2")).unwrap();
    let (code, _, stderr) = volbatch(&[scene.to_str().unwrap()]);
    assert_eq!(code, 2);
    let want = format!(
        "volbatch: error: {}:17:1: unknown field `zoom`",
        scene.display()
    );
    assert!(stderr.starts_with(&want), "{stderr}");

    std::fs::write(&scene, text.replace("step = 0.5", "step = -1.0")).unwrap();
    let (code, _, stderr) = volbatch(&["render", scene.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("bad.toml:35:8: step -1 must be positive"),
        "{stderr}"
    );
}

#[test]
fn bad_arguments_and_missing_files_fail_cleanly() {
    let (code, _, stderr) = volbatch(&["scenes/quickstart.toml", "--frames", "3-x"]);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("--frames: bad frame item `3-x`"),
        "{stderr}"
    );
    let (code, _, stderr) = volbatch(&["no/such/scene.toml"]);
    assert_eq!(code, 2);
    assert!(
        stderr.starts_with("volbatch: error: no/such/scene.toml: cannot read the scene file"),
        "{stderr}"
    );
    let (code, _, _) = volbatch(&["render", "--no-such-flag", "x.toml"]);
    assert_eq!(code, 2);
}

/// `[output] compression`: each choice is what the file's header records, every file holds
/// the same pixels, and the uncompressed file is the largest.
#[test]
fn every_compression_writes_the_same_pixels() {
    let dir = scratch("cli-compression");
    let scene = std::fs::read_to_string(repo().join("scenes/quickstart.toml")).unwrap();
    let mut hashes = Vec::new();
    let mut sizes = Vec::new();
    for (key, want) in [
        ("none", exr::compression::Compression::Uncompressed),
        ("rle", exr::compression::Compression::RLE),
        ("zips", exr::compression::Compression::ZIP1),
        ("zip", exr::compression::Compression::ZIP16),
        ("piz", exr::compression::Compression::PIZ),
    ] {
        let path = dir.join(format!("{key}.toml"));
        let out = dir.join(format!("{key}.#.exr"));
        let text = scene.replacen("[output]", &format!("[output]\ncompression = \"{key}\""), 1);
        std::fs::write(&path, text).unwrap();
        let (code, _, stderr) = volbatch(&[
            path.to_str().unwrap(),
            "--frames",
            "3",
            "--output",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{key}: {stderr}");
        let file = dir.join(format!("{key}.3.exr"));
        let meta = exr::meta::MetaData::read_from_file(&file, false).unwrap();
        assert_eq!(meta.headers[0].compression, want, "{key}");
        let (_, stdout, _) = volbatch(&["pixel-hash", file.to_str().unwrap()]);
        hashes.push(stdout.split_whitespace().next().unwrap().to_string());
        sizes.push(std::fs::metadata(&file).unwrap().len());
    }
    assert!(
        hashes.iter().all(|h| h == &hashes[0] && h.len() == 64),
        "{hashes:?}"
    );
    assert!(sizes[1..].iter().all(|&s| s < sizes[0]), "{sizes:?}");
}

#[test]
fn frames_outside_the_scene_range_are_rendered_with_a_warning() {
    let (code, stdout, stderr) =
        volbatch(&["scenes/quickstart.toml", "--frames", "6-9", "--dry-run"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains(
            "warning: --frames asks for 2 frame(s) outside the scene's range 0-7 (first: 8)"
        ),
        "{stderr}"
    );
    assert_eq!(stdout.lines().count(), 4);
    let (_, _, quiet) = volbatch(&["scenes/quickstart.toml", "--frames", "2-5", "--dry-run"]);
    assert!(!quiet.contains("warning"), "{quiet}");
}

/// Sizes that would not fit are refused before they are allocated, with both figures: a
/// frame's pixels and a procedural grid, under a memory limit.
#[test]
fn frames_and_grids_that_cannot_fit_are_refused_before_allocation() {
    let dir = scratch("cli-memory");
    let scene = |size: &str, grid: &str| {
        format!(
            "[output]\npath = \"f.####.exr\"\n{size}\n[camera]\nposition = [0.0, -5.0, 0.0]\n\
             up = [0.0, 0.0, 1.0]\n[volume.sphere]\n{grid}\n[transfer]\n\
             color = [[0.0, 1.0, 1.0, 1.0]]\nopacity = [[0.0, 0.5]]\n"
        )
    };
    for (name, text, want) in [
        (
            "image",
            scene("width = 65536\nheight = 65536", ""),
            "a 65536x65536 frame needs 256.0 GiB of memory, and VOLBATCH_MEMORY_LIMIT leaves 1.0 GiB",
        ),
        (
            "grid",
            scene("width = 64\nheight = 64", "[volume.grid]\ndimensions = [2000, 2000, 500]"),
            "the [2000, 2000, 500] float32 grid needs 7.5 GiB of memory",
        ),
    ] {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_volbatch"))
            .args(["render", path.to_str().unwrap(), "-q"])
            .env("VOLBATCH_MEMORY_LIMIT", "1G")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {stderr}");
        assert!(stderr.contains(want), "{name}: {stderr}");
    }
}
