//! `volbatch bench --beyond-memory`: volumes twice the memory limit read by bricks against the
//! same file rendered in memory, and the time to a first frame from a raw and a zlib `.vti`.
//! Each render is its own `volbatch render` process (its peak RSS and its wall time, load
//! included), of the bench's dense Marschner-Lobb float32 grid written to a file at 512^3 and
//! 1024^3 (512x512, step 0.5, seen diagonally, the job's threads).

use crate::tools::bench::{scene_plan, Spec, Variant, View};
use crate::volume::vtk::{write_vti_as, Compression};
use crate::volume::VolumeSource;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

/// The grid edges, and whether the edge also has a shaded row.
const ROWS: [(usize, bool); 2] = [(512, true), (1024, false)];

/// One `volbatch render` of `scene`: wall seconds, peak RSS in MiB and the pixels' hash.
fn render(scene: &Path, out: &Path, limit: Option<u64>) -> Result<(f64, f64, String), String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot find volbatch: {e}"))?;
    let frame = out.join("f.#.exr");
    let mut cmd = Command::new(exe);
    cmd.arg("render")
        .arg(scene)
        .arg("-o")
        .arg(&frame)
        .args(["--progress", "json", "--no-manifest", "--threads"])
        .arg(rayon::current_num_threads().to_string());
    if let Some(l) = limit {
        cmd.args(["--memory-limit", &l.to_string()]);
    }
    let start = Instant::now();
    let output = cmd
        .output()
        .map_err(|e| format!("cannot run volbatch: {e}"))?;
    let seconds = start.elapsed().as_secs_f64();
    let stdout = String::from_utf8_lossy(&output.stdout);
    if !output.status.success() {
        return Err(format!(
            "{}: {}",
            scene.display(),
            String::from_utf8_lossy(&output.stderr).trim()
        ));
    }
    let summary: serde_json::Value = stdout
        .lines()
        .last()
        .and_then(|l| serde_json::from_str(l).ok())
        .ok_or("no summary from volbatch render")?;
    let peak = summary["peak_rss_bytes"].as_f64().unwrap_or(f64::NAN) / (1024.0 * 1024.0);
    let file = out.join("f.0.exr");
    let hash = crate::output::manifest::exr_pixels_hash(&file).map_err(|e| e.message)?;
    Ok((seconds, peak, hash))
}

/// The table, as markdown (volume files, scenes and frames go to `dir`, removed after each
/// edge).
pub(super) fn table(dir: &Path) -> Result<String, String> {
    let threads = rayon::current_num_threads();
    let mut t = format!(
        "\nBeyond the memory limit: dense float32 Marschner-Lobb grid written to a .vti, 512x512, \
         step 0.5, diagonal view, {threads} threads, one `volbatch render` process per row \
         (wall time from start to the frame written):\n\n\
         | grid | shading | file | volume MiB | --memory-limit MiB | s to first frame | vs in memory | peak RSS MiB | pixels |\n\
         |---|---|---|---:|---:|---:|---:|---:|---|\n"
    );
    for (n, shaded_too) in ROWS {
        let spec = Spec {
            n,
            dense: true,
            shaded: false,
            step: 0.5,
            threads,
            variant: Variant::Layout {
                bricked: false,
                view: View::Diagonal,
            },
        };
        let plan = scene_plan(dir, &format!("ml{n}"), spec.toml())?;
        let VolumeSource::Grid(volume) = &plan.volume else {
            return Err("the bench's grid is not a dense volume".into());
        };
        let bytes = volume.data.size_bytes() as u64;
        let (raw, zlib) = (
            dir.join(format!("ml{n}.vti")),
            dir.join(format!("ml{n}z.vti")),
        );
        write_vti_as(&raw, volume, "ml", Compression::None).map_err(|e| e.message)?;
        write_vti_as(&zlib, volume, "ml", Compression::Zlib).map_err(|e| e.message)?;
        drop(plan);
        let procedural = format!(
            "[volume.marschner-lobb]\nfm = 6.0\nalpha = 0.25\n\n[volume.grid]\ndimensions = [{n}, {n}, {n}]\n"
        );
        for shaded in [false, true] {
            if shaded && !shaded_too {
                continue;
            }
            let text = Spec {
                shaded,
                ..spec.clone()
            }
            .toml();
            if !text.contains(&procedural) {
                return Err("the bench scene's volume section changed".into());
            }
            let scene = |file: &Path, name: &str| -> Result<std::path::PathBuf, String> {
                let path = dir.join(format!("{name}.toml"));
                let source = format!("[volume]\nsource = \"{}\"\n", file.display());
                std::fs::write(&path, text.replace(&procedural, &source))
                    .map_err(|e| format!("{}: {e}", path.display()))?;
                Ok(path)
            };
            let out = dir.join("paged-frames");
            std::fs::create_dir_all(&out).map_err(|e| e.to_string())?;
            let limit = bytes / 2;
            let (raw_scene, zlib_scene) = (scene(&raw, "raw")?, scene(&zlib, "zlib")?);
            let runs = [
                ("raw", &raw_scene, None),
                ("raw", &raw_scene, Some(limit)),
                ("zlib", &zlib_scene, None),
            ];
            let mut in_memory = (f64::NAN, String::new());
            for (file, scene, limit) in runs {
                let (s, peak, hash) = render(scene, &out, limit)?;
                let (ratio, pixels) = match limit {
                    None if file == "raw" => {
                        in_memory = (s, hash);
                        ("1.00x".to_string(), "-")
                    }
                    _ => (
                        format!("{:.2}x", s / in_memory.0),
                        if hash == in_memory.1 {
                            "identical"
                        } else {
                            "DIFFER"
                        },
                    ),
                };
                let limit = limit.map_or("-".into(), |l| format!("{}", l >> 20));
                t += &format!(
                    "| {n}^3 | {} | {file} | {} | {limit} | {s:.2} | {ratio} | {peak:.0} | {pixels} |\n",
                    if shaded { "shaded" } else { "unshaded" },
                    bytes >> 20,
                );
                eprintln!("bench: beyond memory {n}^3 {file} {limit}: {s:.2} s, {peak:.0} MiB");
            }
        }
        for f in [&raw, &zlib] {
            let _ = std::fs::remove_file(f);
        }
    }
    Ok(t)
}
