//! `volbatch bench --beyond-memory`: volumes twice the memory limit read by bricks, from a raw
//! and a zlib `.vti`, against the same file rendered in memory, with the time to a first
//! frame (and from a `.vdb` of the same grid, with the `openvdb` feature); then a volume
//! larger than the machine's memory. Each render is its own `volbatch
//! render` process (its peak RSS and its wall time, load included), of the bench's dense
//! Marschner-Lobb float32 grid written to a file at 512^3, 1024^3 and the first power of two
//! past the machine's memory (512x512, step 0.5, seen diagonally, the job's threads).

use crate::tools::bench::{scene_plan, Spec, Variant, View};
use crate::volume::procedural::Procedural;
use crate::volume::vtk::{write_raw_vti_streamed, write_vti_as, Compression};
use crate::volume::{Geometry, ScalarType, VolumeSource};
use glam::DVec3;
use rayon::prelude::*;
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

/// The scene text's procedural volume at edge `n`, which the rows replace by a file.
fn procedural(n: usize) -> String {
    format!(
        "[volume.marschner-lobb]\nfm = 6.0\nalpha = 0.25\n\n[volume.grid]\ndimensions = [{n}, {n}, {n}]\n"
    )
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
    let base = |n: usize| Spec {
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
    for (n, shaded_too) in ROWS {
        let spec = base(n);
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
        // Without the `openvdb` feature there is no .vdb writer: its rows are left out.
        let vdb = dir.join(format!("ml{n}.vdb"));
        let vdb = match crate::volume::vdb::write(&vdb, volume, "density", 0.0) {
            Ok(()) => Some(vdb),
            Err(e) => {
                eprintln!("bench: beyond memory: no .vdb row: {}", e.message);
                None
            }
        };
        drop(plan);
        let procedural = procedural(n);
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
            let mut runs = vec![
                ("raw", raw_scene.clone(), None),
                ("raw", raw_scene, Some(limit)),
                ("zlib", zlib_scene.clone(), None),
                ("zlib", zlib_scene, Some(limit)),
            ];
            if let Some(vdb) = &vdb {
                runs.push(("vdb", scene(vdb, "vdb")?, None));
            }
            let mut in_memory = (f64::NAN, String::new());
            for (file, scene, limit) in runs {
                let (s, peak, hash) = render(&scene, &out, limit)?;
                let (ratio, pixels) = match limit {
                    None if file == "raw" => {
                        in_memory = (s, hash);
                        ("1.00x".to_string(), "-")
                    }
                    _ => (
                        format!("{:.2}x", s / in_memory.0),
                        match (hash == in_memory.1, file) {
                            (true, _) => "identical",
                            // Sampled through the sparse tree, not the dense grid.
                            (false, "vdb") => "differs (sparse tree)",
                            (false, _) => "DIFFER",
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
        for f in [Some(&raw), Some(&zlib), vdb.as_ref()]
            .into_iter()
            .flatten()
        {
            let _ = std::fs::remove_file(f);
        }
    }
    // Its failure is a finding of the bench: reported with the rows measured.
    let beyond = beyond_the_machine(dir, &|n| base(n).toml())
        .unwrap_or_else(|e| format!("\nBeyond the machine's memory: failed: {e}\n"));
    Ok(t + &beyond)
}

/// The row of the smallest power-of-two edge whose float32 grid exceeds the memory this
/// process could take (the machine's, the cgroup's): its file is written plane by plane and
/// rendered under the default limit, with nothing in memory to compare its pixels with.
fn beyond_the_machine(dir: &Path, spec_text: &dyn Fn(usize) -> String) -> Result<String, String> {
    let Some((have, bound)) = crate::memory::available() else {
        return Ok("\nNo memory figure on this machine: no volume beyond its memory.\n".into());
    };
    let n = (11..16)
        .map(|b| 1usize << b)
        .find(|&n| (n as u64).pow(3) * 4 > have)
        .ok_or("the machine's memory exceeds a 32768^3 grid")?;
    // As the scene's default grid: [-1, 1] on each axis.
    let geometry = Geometry::new(
        [n; 3],
        DVec3::splat(-1.0),
        DVec3::splat(2.0 / (n - 1) as f64),
    );
    let file = dir.join(format!("ml{n}.vti"));
    let start = Instant::now();
    eprintln!(
        "bench: beyond memory: writing the {n}^3 grid to {}",
        file.display()
    );
    write_marschner_lobb(&file, &geometry).map_err(|e| e.message)?;
    let written = start.elapsed().as_secs_f64();
    let scene = dir.join(format!("raw{n}.toml"));
    let source = format!("[volume]\nsource = \"{}\"\n", file.display());
    std::fs::write(&scene, spec_text(n).replace(&procedural(n), &source))
        .map_err(|e| format!("{}: {e}", scene.display()))?;
    let out = dir.join("paged-frames");
    std::fs::create_dir_all(&out).map_err(|e| e.to_string())?;
    let rendered = render(&scene, &out, None);
    let _ = std::fs::remove_file(&file);
    let (s, peak, _) = rendered?;
    eprintln!("bench: beyond memory {n}^3 raw: {s:.2} s, {peak:.0} MiB");
    let bytes = (n as u64).pow(3) * 4;
    Ok(format!(
        "\nBeyond the machine's memory: the {n}^3 grid ({} MiB) against {} MiB that {bound} \
         leaves, written plane by plane to a raw .vti in {written:.0} s, then rendered \
         unshaded under the default limit:\n\n\
         | grid | shading | file | volume MiB | limit MiB | s to first frame | peak RSS MiB |\n\
         |---|---|---|---:|---:|---:|---:|\n\
         | {n}^3 | unshaded | raw | {} | {} (default) | {s:.2} | {peak:.0} |\n",
        bytes >> 20,
        have >> 20,
        bytes >> 20,
        have >> 20,
    ))
}

/// Writes the bench's Marschner-Lobb field on `geometry` to a raw `.vti` at `path`, planes
/// generated on the job's threads while the previous ones are written.
fn write_marschner_lobb(path: &Path, geometry: &Geometry) -> crate::Result<()> {
    const PLANES: usize = 8;
    let field = Procedural::MarschnerLobb {
        fm: 6.0,
        alpha: 0.25,
    };
    let nz = geometry.dims[2];
    let planes = |k: usize| -> Vec<Vec<f32>> {
        (k..(k + PLANES).min(nz))
            .into_par_iter()
            .map(|k| {
                let mut v = Vec::new();
                field.plane(geometry, k, &mut v);
                v
            })
            .collect()
    };
    write_raw_vti_streamed(path, geometry, ScalarType::F32, "ml", |w| {
        std::thread::scope(|s| {
            let (mut k, mut done) = (0, planes(0));
            while !done.is_empty() {
                k += done.len();
                let next = s.spawn(move || planes(k));
                for plane in &done {
                    let bytes: Vec<u8> = plane.iter().flat_map(|x| x.to_le_bytes()).collect();
                    w.write_all(&bytes)?;
                }
                done = next
                    .join()
                    .map_err(|_| std::io::Error::other("the plane generator failed"))?;
            }
            Ok(())
        })
    })
}
