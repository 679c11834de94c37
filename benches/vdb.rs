//! `cargo bench --bench vdb [--features openvdb]`: memory and speed of the sparse brick
//! volume against the dense box, printed as a table (no timed assertions).
//!
//! - A 512^3 sphere shell (radius 200 voxels, 3 voxels thick) built brick by brick: sparse
//!   bytes vs the dense f32 bytes, and trilinear samples per second on both (the dense copy
//!   is built only when `VOLBATCH_BENCH_DENSE=1`: it needs 512 MiB).
//! - With the feature: the shell written as .vdb, then listed (metadata only) and loaded.

use glam::{DVec3, Vec3};
use std::time::Instant;
use volbatch::volume::grid::{Field, GridView, Trilinear};
use volbatch::volume::sparse::{SparseTrilinear, SparseVolume};
use volbatch::volume::{Geometry, VoxelData};

fn mib(b: usize) -> f64 {
    b as f64 / (1024.0 * 1024.0)
}

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32) / (1u64 << 24) as f32
    }
}

fn samples_per_second(f: &impl Field, max: Vec3) -> f64 {
    let mut rng = Lcg(5);
    let pts: Vec<Vec3> = (0..2_000_000)
        .map(|_| Vec3::new(rng.next(), rng.next(), rng.next()) * max)
        .collect();
    let t = Instant::now();
    let mut sum = 0.0f32;
    for p in &pts {
        sum += f.sample(*p);
    }
    std::hint::black_box(sum);
    pts.len() as f64 / t.elapsed().as_secs_f64()
}

fn main() {
    let n = 512usize;
    let (c, r, half) = (255.5f32, 200.0f32, 1.5f32);
    let shell = |i: usize, j: usize, k: usize| {
        let d = ((i as f32 - c).powi(2) + (j as f32 - c).powi(2) + (k as f32 - c).powi(2)).sqrt();
        (1.0 - ((d - r).abs() / half)).max(0.0)
    };
    let geometry = Geometry::new(
        [n, n, n],
        DVec3::splat(-1.0),
        DVec3::splat(2.0 / (n - 1) as f64),
    );
    let t = Instant::now();
    let sparse = SparseVolume::from_fn(geometry.clone(), 0.0, shell).unwrap();
    let build = t.elapsed().as_secs_f64();
    println!("| 512^3 sphere shell (r = 200, 3 voxels thick) | value |");
    println!("|---|---|");
    println!(
        "| leaves (8^3 bricks with data) | {} of {} |",
        sparse.leaf_count(),
        (n / 8).pow(3)
    );
    println!("| sparse memory | {:.1} MiB |", mib(sparse.memory_bytes()));
    println!(
        "| dense f32 memory | {:.1} MiB |",
        mib(sparse.dense_bytes())
    );
    println!(
        "| sparse / dense | {:.3} |",
        sparse.memory_bytes() as f64 / sparse.dense_bytes() as f64
    );
    println!("| build from a function | {build:.2} s |");
    let max = geometry.index_max().as_vec3();
    println!(
        "| sparse trilinear samples/s (random points) | {:.1} M |",
        samples_per_second(&SparseTrilinear(&sparse), max) / 1e6
    );
    if std::env::var_os("VOLBATCH_BENCH_DENSE").is_some() {
        let dense = sparse.to_volume().unwrap();
        let VoxelData::F32(v) = &dense.data else {
            unreachable!()
        };
        let view = Trilinear(GridView::new(v, dense.geometry.dims));
        println!(
            "| dense trilinear samples/s (random points) | {:.1} M |",
            samples_per_second(&view, max) / 1e6
        );
    }
    #[cfg(feature = "openvdb")]
    {
        let dir = std::env::temp_dir().join(format!("volbatch-bench-vdb-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("shell.vdb");
        // Write through a dense copy (the writer takes a Volume).
        let dense = sparse.to_volume().unwrap();
        let t = Instant::now();
        volbatch::volume::vdb::write(&path, &dense, "density", 0.0).unwrap();
        let write = t.elapsed().as_secs_f64();
        drop(dense);
        let size = std::fs::metadata(&path).unwrap().len() as usize;
        let t = Instant::now();
        let grids = volbatch::volume::vdb::list_grids(&path).unwrap();
        let list = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let g = volbatch::volume::vdb::load(&path, None).unwrap();
        let load = t.elapsed().as_secs_f64();
        println!("| .vdb file size | {:.1} MiB |", mib(size));
        println!("| .vdb write (from dense) | {write:.2} s |");
        println!("| .vdb list grids (metadata only) | {:.1} ms |", list * 1e3);
        println!(
            "| .vdb load into sparse | {load:.2} s ({} active voxels, {:.1} MiB) |",
            grids[0].active_voxels.unwrap_or(0),
            mib(g.volume.memory_bytes())
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
