//! `volbatch bench`'s split-frame table: one frame of the 256^3 dense shaded scene cut into
//! 1 to 8 bricks (`render --bricks N --brick I`), each part timed on the job's threads, with
//! the slowest part (the frame's time when every part has a node of its own), the sum of
//! the parts (the work), the depth-ordered composite and the largest difference from the
//! whole frame.

use crate::render::brick::{composite, Brick, PartMode, PartPixels};
use crate::render::film::Film;
use crate::tools::bench::{median, scene_plan, timed_runs, Spec, Variant};
use std::path::Path;
use std::time::Instant;

/// The brick counts of the table.
const COUNTS: [u32; 4] = [1, 2, 4, 8];

/// The table, as markdown (the scene file goes to `dir`).
pub(super) fn table(dir: &Path, runs: usize) -> Result<String, String> {
    let spec = Spec {
        n: 256,
        dense: true,
        shaded: true,
        step: 0.5,
        threads: rayon::current_num_threads(),
        variant: Variant::Base,
    };
    // No early termination: the composite then equals the whole frame to rounding.
    let text = spec.toml().replace(
        &format!("early_termination = {}", 255.0 / 32767.0),
        "early_termination = 0",
    );
    let plan = scene_plan(dir, &format!("{}_split", spec.slug()), text)?;
    let frame = plan.frame(plan.frames[0]);
    let whole_renderer = plan.renderer();
    let whole_film = whole_renderer.render(&plan.volume, &frame);
    let whole = median(&mut timed_runs(runs, || {
        whole_renderer.render(&plan.volume, &frame)
    }));
    let mut t = format!(
        "\nSplit frame: {} ({}^3, 512x512, no early termination), each part timed alone on \
         {} threads (median of {runs}, first excluded); whole frame {whole:.3} s:\n\n\
         | bricks | slowest part s | sum of parts s | composite s | whole / (slowest + composite) | max difference |\n\
         |---:|---:|---:|---:|---:|---:|\n",
        spec.name(),
        spec.n,
        spec.threads
    );
    for count in COUNTS {
        let mut parts: Vec<(Film, Vec<f32>, f64)> = Vec::new();
        for index in 0..count {
            let mut p = plan.clone();
            p.render.brick = Some(Brick::new(index, count)?);
            let r = p.renderer();
            r.part_bounds(&p.volume)?;
            let seconds = median(&mut timed_runs(runs, || r.render(&p.volume, &frame)));
            let film = r.render(&p.volume, &frame);
            parts.push((film, r.entry_depths(&p.volume, &frame), seconds));
        }
        let views: Vec<PartPixels> = parts
            .iter()
            .map(|(f, e, _)| PartPixels {
                pixels: &f.pixels,
                entry: e,
            })
            .collect();
        let s = &plan.render.settings;
        let start = Instant::now();
        let film = composite(
            &views,
            PartMode::of(s.blend),
            s.background,
            plan.render.width,
        );
        let compositing = start.elapsed().as_secs_f64();
        let difference = film
            .pixels
            .iter()
            .zip(&whole_film.pixels)
            .flat_map(|(a, b)| (0..4).map(move |c| (a.rgba[c] - b.rgba[c]).abs()))
            .fold(0.0f32, f32::max);
        let slowest = parts.iter().map(|p| p.2).fold(0.0, f64::max);
        let sum: f64 = parts.iter().map(|p| p.2).sum();
        t += &format!(
            "| {count} | {slowest:.3} | {sum:.3} | {compositing:.4} | {:.2}x | {difference:.1e} |\n",
            whole / (slowest + compositing)
        );
    }
    Ok(t)
}
