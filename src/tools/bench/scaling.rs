//! `volbatch bench --scaling`: time and memory against volume size, the bench's dense
//! Marschner-Lobb float32 grid at 128^3 to 1024^3 (512x512, step 0.5, the job's threads),
//! seen along x, along z and diagonally, unshaded, and diagonally shaded: the time to build
//! the volume (generation, statistics, macrocells), each frame's median time, the cost per
//! nominal sample against the 256^3 row of the same view, and the peak resident memory.

use crate::plan::Plan;
use crate::render::Renderer;
use crate::tools::bench::{
    median, reset_peak_rss, scene_plan, status_mib, timed_runs, Spec, Variant, View,
};
use std::path::Path;
use std::time::Instant;

/// The grid edges of the table.
const EDGES: [usize; 4] = [128, 256, 512, 1024];

/// The views and shading of each edge's rows.
const ROWS: [(View, bool); 4] = [
    (View::AlongX, false),
    (View::AlongZ, false),
    (View::Diagonal, false),
    (View::Diagonal, true),
];

fn spec(n: usize, view: View, shaded: bool) -> Spec {
    Spec {
        n,
        dense: true,
        shaded,
        step: 0.5,
        threads: rayon::current_num_threads(),
        variant: Variant::Layout {
            bricked: false,
            view,
        },
    }
}

fn plan_of(spec: &Spec, dir: &Path) -> Result<Plan, String> {
    scene_plan(dir, &spec.slug(), spec.toml())
}

/// The table, as markdown (scene files go to `dir`).
pub(super) fn table(dir: &Path, runs: usize) -> Result<String, String> {
    let threads = rayon::current_num_threads();
    let mut t = format!(
        "\nScaling with volume size: dense float32 Marschner-Lobb grid, 512x512, step 0.5, \
         {threads} threads, median of {runs} frames (first excluded):\n\n\
         | grid | volume MiB | build s | view | shading | s/frame | ns/sample/core | vs 256^3 | peak RSS MiB |\n\
         |---|---:|---:|---|---|---:|---:|---:|---:|\n"
    );
    let mut at_256: Vec<f64> = Vec::new();
    for n in EDGES {
        reset_peak_rss();
        let start = Instant::now();
        // One volume per edge; each row takes its camera, lights and shading from a plan of
        // the same scene on a small grid (the camera does not depend on the volume).
        let big = plan_of(&spec(n, View::Diagonal, false), dir)?;
        let build = start.elapsed().as_secs_f64();
        let step = big.frame(big.frames[0]).step;
        let volume_mib = match &big.volume {
            crate::volume::VolumeSource::Grid(v) => v.data.size_bytes() as f64 / (1024.0 * 1024.0),
            _ => f64::NAN,
        };
        for (row, &(view, shaded)) in ROWS.iter().enumerate() {
            let small = plan_of(&spec(16, view, shaded), dir)?;
            let mut frame = small.frame(small.frames[0]);
            frame.step = step;
            let mut render = big.render.clone();
            render.shading = small.render.shading;
            let renderer = Renderer::new(render);
            let seconds = median(&mut timed_runs(runs, || {
                renderer.render(&big.volume, &frame)
            }));
            let samples = crate::render::nominal_samples(
                big.volume.geometry(),
                &frame,
                big.render.width,
                big.render.height,
            ) as f64;
            let ns = seconds * threads as f64 / samples * 1e9;
            if n == 256 {
                at_256.push(ns);
            }
            let ratio = at_256
                .get(row)
                .map_or("-".to_string(), |base| format!("{:.2}x", ns / base));
            t += &format!(
                "| {n}^3 | {volume_mib:.0} | {build:.1} | {} | {} | {seconds:.3} | {ns:.1} | {ratio} | {:.0} |\n",
                view.name(),
                if shaded { "shaded" } else { "unshaded" },
                status_mib("VmHWM:")
            );
            eprintln!(
                "bench: scaling {n}^3 {} {}: {seconds:.3} s",
                view.name(),
                shaded
            );
        }
    }
    Ok(t)
}
