//! `volbatch bench`'s per-volume table: the work a job does once per volume before its
//! first frame (value statistics when the volume is loaded, min/max macrocells for the
//! first frame, point gradients for the first shaded one), timed on the bench's 256^3
//! Marschner-Lobb grid as float32 and quantised to uint16 (a CT scan's usual type).

use crate::tools::bench::{median, timed_runs};
use crate::volume::grid::GridView;
use crate::volume::macrocells::Macrocells;
use crate::volume::procedural::Procedural;
use crate::volume::{Geometry, ValueStats, Voxel, VoxelData};
use glam::DVec3;

/// The grid's edge in points.
const EDGE: usize = 256;

/// Median seconds of `work` over `runs` calls, after one excluded.
fn seconds<R>(runs: usize, work: impl Fn() -> R) -> f64 {
    median(&mut timed_runs(runs, work))
}

/// (stats, macrocells, gradients) seconds for one grid.
fn times<T: Voxel>(data: VoxelData, values: &[T], runs: usize) -> [f64; 3] {
    let g = GridView::new(values, [EDGE; 3]);
    [
        seconds(runs, || ValueStats::of(&data)),
        // Freed inside the timed call: the work includes giving back their memory.
        seconds(runs, || drop(Macrocells::build(&g))),
        seconds(runs, || drop(g.point_gradients())),
    ]
}

/// The table, as markdown.
pub fn table(runs: usize) -> Result<String, String> {
    let geometry = Geometry::new(
        [EDGE; 3],
        DVec3::splat(-1.0),
        DVec3::splat(2.0 / (EDGE - 1) as f64),
    );
    let field = Procedural::MarschnerLobb {
        fm: 6.0,
        alpha: 0.25,
    };
    let volume = field.to_volume(geometry).map_err(|e| e.message)?;
    let VoxelData::F32(f) = volume.data else {
        return Err("the procedural grid is not float32".into());
    };
    let u: Vec<u16> = f
        .iter()
        .map(|&x| (x.clamp(0.0, 1.0) * 65535.0).round() as u16)
        .collect();
    let wide = times(VoxelData::F32(f.clone()), &f, runs);
    let short = times(VoxelData::U16(u.clone()), &u, runs);
    let voxels = (EDGE * EDGE * EDGE) as f64;
    let mut t = format!(
        "\nWork once per volume, {EDGE}^3 Marschner-Lobb grid (median of {runs}, first excluded; \
         on {} threads):\n\n\
         | work | when | float32 s | ns/voxel | uint16 s | ns/voxel |\n|---|---|---:|---:|---:|---:|\n",
        rayon::current_num_threads()
    );
    let what = [
        ("value statistics", "loading the volume"),
        ("min/max macrocells", "first frame"),
        ("point gradients", "first shaded frame"),
    ];
    for (i, (work, when)) in what.iter().enumerate() {
        t += &format!(
            "| {work} | {when} | {:.4} | {:.2} | {:.4} | {:.2} |\n",
            wide[i],
            wide[i] * 1e9 / voxels,
            short[i],
            short[i] * 1e9 / voxels
        );
    }
    Ok(t)
}
