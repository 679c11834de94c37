//! Every command that writes a file leaves a device or a FIFO it is pointed at in place
//! (written, not replaced by a regular file) and refuses a directory with a clear error.

use crate::common::{box_scene, repo, scratch, volbatch};
use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};

/// A FIFO at `path` and a thread that reads it to the end.
struct Fifo {
    path: PathBuf,
    reader: Option<std::thread::JoinHandle<Vec<u8>>>,
}

impl Fifo {
    fn new(path: PathBuf) -> Fifo {
        let ok = std::process::Command::new("mkfifo")
            .arg(&path)
            .status()
            .unwrap();
        assert!(ok.success(), "mkfifo {}", path.display());
        let p = path.clone();
        let reader = std::thread::spawn(move || std::fs::read(&p).unwrap());
        Fifo {
            path,
            reader: Some(reader),
        }
    }

    /// What was written to it; asserts it is still a FIFO.
    fn finish(mut self) -> Vec<u8> {
        // A writer that never came would leave the reader blocked in open: open it once for
        // writing, without blocking (fails harmlessly once the reader is gone).
        use std::os::unix::fs::OpenOptionsExt;
        const O_NONBLOCK: i32 = 0o4000;
        drop(
            std::fs::OpenOptions::new()
                .write(true)
                .custom_flags(O_NONBLOCK)
                .open(&self.path),
        );
        let bytes = self.reader.take().unwrap().join().unwrap();
        assert!(is_fifo(&self.path), "{} was replaced", self.path.display());
        bytes
    }
}

fn is_fifo(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_fifo())
}

fn dev_null_is_a_device() -> bool {
    std::fs::symlink_metadata("/dev/null").is_ok_and(|m| m.file_type().is_char_device())
}

fn small_scene(dir: &Path, output: &str) -> PathBuf {
    let text = box_scene("color = [[0, 1, 1, 1]]\nopacity = [[0, 0.5]]", "", 8, 6)
        .replace("target/test-scratch/box.exr", output);
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn render_writes_frames_and_the_manifest_into_fifos() {
    let dir = scratch("special-render");
    let scene = small_scene(&dir, "f.####.exr");
    let frame = Fifo::new(dir.join("f.0000.exr"));
    let manifest = Fifo::new(dir.join("f.manifest.json"));
    let (code, _, stderr) = volbatch(&[s(&scene), "-q"]);
    assert_eq!(code, 0, "{stderr}");
    let exr = frame.finish();
    assert_eq!(&exr[..4], &[0x76, 0x2f, 0x31, 0x01], "EXR magic number");
    let json = String::from_utf8(manifest.finish()).unwrap();
    assert!(json.contains("\"status\": \"rendered\""), "{json}");
    // /dev/null as a single frame's output.
    let (code, _, stderr) = volbatch(&[s(&scene), "-q", "--no-manifest", "-o", "/dev/null"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(dev_null_is_a_device());
}

#[test]
fn render_refuses_a_directory_as_the_frame() {
    let dir = scratch("special-render-dir");
    let scene = small_scene(&dir, "f.exr");
    std::fs::create_dir(dir.join("f.exr")).unwrap();
    let (code, _, stderr) = volbatch(&[s(&scene), "-q"]);
    assert_ne!(code, 0);
    assert!(stderr.contains("is a directory"), "{stderr}");
    assert!(dir.join("f.exr").is_dir());
}

/// A frame rendered once, for the tools that read one.
fn one_frame(dir: &Path) -> PathBuf {
    let scene = small_scene(dir, "frame.exr");
    let (code, _, stderr) = volbatch(&[s(&scene), "-q", "--no-manifest"]);
    assert_eq!(code, 0, "{stderr}");
    dir.join("frame.exr")
}

#[test]
fn png_writes_to_dev_null_and_a_fifo_and_refuses_a_directory() {
    let dir = scratch("special-png");
    let frame = one_frame(&dir);
    let (code, _, stderr) = volbatch(&["png", s(&frame), "-o", "/dev/null"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(dev_null_is_a_device());
    let fifo = Fifo::new(dir.join("sheet.png"));
    let (code, _, stderr) = volbatch(&["png", s(&frame), "-o", s(&fifo.path)]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(&fifo.finish()[1..4], b"PNG");
    std::fs::create_dir(dir.join("d.png")).unwrap();
    let (code, _, stderr) = volbatch(&["png", s(&frame), "-o", s(&dir.join("d.png"))]);
    assert_ne!(code, 0);
    assert!(
        stderr.contains("d.png: cannot write: is a directory"),
        "{stderr}"
    );
}

#[test]
fn diff_out_writes_to_dev_null_and_a_fifo_and_refuses_a_directory() {
    let dir = scratch("special-diff");
    let frame = one_frame(&dir);
    let (code, _, stderr) = volbatch(&["diff", s(&frame), s(&frame), "--out", "/dev/null"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(dev_null_is_a_device());
    let fifo = Fifo::new(dir.join("d.exr"));
    let (code, _, stderr) = volbatch(&["diff", s(&frame), s(&frame), "--out", s(&fifo.path)]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(&fifo.finish()[..4], &[0x76, 0x2f, 0x31, 0x01]);
    std::fs::create_dir(dir.join("d")).unwrap();
    let (code, _, stderr) = volbatch(&["diff", s(&frame), s(&frame), "--out", s(&dir.join("d"))]);
    assert_eq!(code, 4);
    assert!(stderr.contains("cannot write: is a directory"), "{stderr}");
}

#[test]
fn convert_writes_vti_and_vdb_into_fifos_and_refuses_a_directory() {
    let dir = scratch("special-convert");
    let input = repo().join("tests/fixtures/vtk/legacy_float_binary.vtk");
    let mut formats = vec!["vti"];
    if cfg!(feature = "openvdb") {
        formats.push("vdb");
    }
    for ext in formats {
        let fifo = Fifo::new(dir.join(format!("out.{ext}")));
        let (code, _, stderr) = volbatch(&["convert", s(&input), s(&fifo.path)]);
        assert_eq!(code, 0, "{ext}: {stderr}");
        let bytes = fifo.finish();
        assert!(bytes.len() > 100, "{ext}: {} bytes", bytes.len());
        let target = dir.join(format!("d.{ext}"));
        std::fs::create_dir(&target).unwrap();
        let (code, _, stderr) = volbatch(&["convert", s(&input), s(&target)]);
        assert_ne!(code, 0, "{ext}");
        assert!(stderr.contains("is a directory"), "{ext}: {stderr}");
        assert!(target.is_dir());
    }
}

#[test]
fn converge_writes_its_csv_into_a_fifo_and_refuses_a_directory() {
    let dir = scratch("special-converge");
    let scene = small_scene(&dir, "f.exr");
    let args = |out: &Path| {
        let out = out.to_str().unwrap().to_string();
        let scene = scene.to_str().unwrap().to_string();
        let v: Vec<String> = [
            "converge",
            &scene,
            "--out",
            &out,
            "--steps",
            "2",
            "--integrators",
            "riemann",
            "--runs",
            "1",
        ]
        .iter()
        .map(|a| a.to_string())
        .collect();
        v
    };
    let out = dir.join("fifo");
    std::fs::create_dir(&out).unwrap();
    let fifo = Fifo::new(out.join("converge.csv"));
    let a = args(&out);
    let (code, _, stderr) = volbatch(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{stderr}");
    let csv = String::from_utf8(fifo.finish()).unwrap();
    assert!(csv.contains("riemann"), "{csv}");
    let out = dir.join("dir");
    std::fs::create_dir_all(out.join("converge.csv")).unwrap();
    let a = args(&out);
    let (code, _, stderr) = volbatch(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_ne!(code, 0);
    assert!(
        stderr.contains("converge.csv: cannot write: is a directory"),
        "{stderr}"
    );
}
