//! OpenVDB interop (feature `openvdb`): listing grids, reading fog volumes and level sets
//! written by pyopenvdb (tests/fixtures/vdb/, made by scripts/make_vdb_fixtures.py), grid
//! choice errors, truncated and corrupt files, sparse vs dense sampling and rendering, and
//! writing .vdb files that OpenVDB's own Python module reads back.

use crate::common::{plan, render, repo, scratch};
use glam::{DVec3, Vec3};
use std::path::{Path, PathBuf};
use std::process::Command;
use volbatch::volume::grid::{Field, GridView, Trilinear};
use volbatch::volume::sparse::SparseTrilinear;
use volbatch::volume::vdb::{self, GridClass, ValueMapping};
use volbatch::volume::VolumeSource;
use volbatch::volume::VoxelData;

fn fixture(name: &str) -> PathBuf {
    repo().join("tests/fixtures/vdb").join(name)
}

fn facts() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(fixture("facts.json")).unwrap()).unwrap()
}

/// A small deterministic generator.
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

#[test]
fn lists_grids_as_pyopenvdb_wrote_them() {
    let facts = facts();
    for file in ["fog_sphere.vdb", "ls_sphere.vdb", "multi.vdb", "vec3.vdb"] {
        let grids = vdb::list_grids(&fixture(file)).unwrap();
        let want = facts[file].as_array().unwrap();
        assert_eq!(grids.len(), want.len(), "{file}");
        for w in want {
            let g = grids
                .iter()
                .find(|g| g.name == w["name"].as_str().unwrap())
                .unwrap_or_else(|| panic!("{file}: {w}"));
            assert_eq!(g.value_type, w["value_type"].as_str().unwrap(), "{file}");
            assert_eq!(
                g.active_voxels,
                Some(w["active_voxels"].as_u64().unwrap()),
                "{file} {}",
                g.name
            );
            let v3 =
                |k: &str| -> [i32; 3] { std::array::from_fn(|a| w[k][a].as_i64().unwrap() as i32) };
            assert_eq!(
                g.bbox,
                Some((v3("bbox_min"), v3("bbox_max"))),
                "{file} {}",
                g.name
            );
            for a in 0..3 {
                assert!((g.voxel_size[a] - w["voxel_size"][a].as_f64().unwrap()).abs() < 1e-12);
            }
            let class = match w["class"].as_str().unwrap() {
                "fog volume" => GridClass::FogVolume,
                "level set" => GridClass::LevelSet,
                _ => GridClass::Unknown,
            };
            assert_eq!(g.class, class, "{file} {}", g.name);
        }
    }
    let text = vdb::describe(&fixture("multi.vdb")).unwrap();
    assert!(
        text.contains("3 grids")
            && text.contains("grid `vel`: vec3s")
            && text.contains("active voxels: 6496"),
        "{text}"
    );
}

#[test]
fn fog_sphere_loads_with_its_transform() {
    let g = vdb::load(&fixture("fog_sphere.vdb"), None).unwrap();
    assert_eq!(g.info.name, "density");
    assert_eq!(g.mapping, ValueMapping::Identity);
    let v = &g.volume;
    // Leaves cover file indices -8..=7 on each axis.
    assert_eq!(v.index_offset, [-8, -8, -8]);
    assert_eq!(v.geometry.dims, [16, 16, 16]);
    // World = 0.25 * index + (1, 2, 3).
    assert!(
        (v.geometry.origin - DVec3::new(-1.0, 0.0, 1.0)).length() < 1e-12,
        "{}",
        v.geometry.origin
    );
    let centre = v
        .geometry
        .index_from_world()
        .transform_point3(DVec3::new(1.0, 2.0, 3.0));
    assert!((centre - DVec3::splat(8.0)).length() < 1e-12);
    let f = SparseTrilinear(v);
    assert_eq!(f.sample(centre.as_vec3()), 1.0);
    // Radius 6 voxels of 1, then a linear falloff to 0 at 8 voxels: halfway at 7.
    assert!((f.sample(Vec3::new(15.0, 8.0, 8.0)) - 0.5).abs() < 1e-6);
    assert_eq!(f.sample(Vec3::new(0.0, 0.0, 0.0)), 0.0);
    assert_eq!(v.stats.range, Some((0.0, 1.0)));
}

#[test]
fn level_sets_become_a_documented_density() {
    let g = vdb::load(&fixture("ls_sphere.vdb"), None).unwrap();
    assert_eq!(g.info.class, GridClass::LevelSet);
    // Half-width 3 voxels of 0.1.
    let ValueMapping::LevelSetDensity { half_width } = g.mapping else {
        panic!("{:?}", g.mapping)
    };
    assert!((half_width - 0.3).abs() < 1e-6, "{half_width}");
    let v = &g.volume;
    let at = |w: DVec3| {
        SparseTrilinear(v).sample(v.geometry.index_from_world().transform_point3(w).as_vec3())
    };
    // Centre (0.5, 0, 0), radius 1.5: inside (interior tiles too) 1, outside 0, surface 0.5.
    assert_eq!(at(DVec3::new(0.5, 0.0, 0.0)), 1.0);
    assert_eq!(at(DVec3::new(0.5, 0.7, 0.2)), 1.0);
    assert_eq!(v.background, 0.0);
    let surface = at(DVec3::new(2.0, 0.0, 0.0));
    assert!((surface - 0.5).abs() < 0.02, "{surface}");
    let band = at(DVec3::new(2.15, 0.0, 0.0));
    assert!((band - 0.25).abs() < 0.03, "{band}");
}

#[test]
fn affine_transforms_map_index_to_world() {
    let g = vdb::load(&fixture("multi.vdb"), None).unwrap();
    assert_eq!(g.info.name, "density", "the default grid");
    let m = g.info.index_to_world.unwrap();
    let wfi = g.volume.geometry.world_from_index();
    let o = g.volume.index_offset;
    for ijk in [[0.0, 0.0, 0.0], [3.0, 1.0, 2.0], [10.5, 7.25, 3.0]] {
        let file = [
            ijk[0] + o[0] as f64,
            ijk[1] + o[1] as f64,
            ijk[2] + o[2] as f64,
        ];
        let want = DVec3::new(
            (0..3).map(|r| file[r] * m[r][0]).sum::<f64>() + m[3][0],
            (0..3).map(|r| file[r] * m[r][1]).sum::<f64>() + m[3][1],
            (0..3).map(|r| file[r] * m[r][2]).sum::<f64>() + m[3][2],
        );
        let got = wfi.transform_point3(DVec3::from_array(ijk));
        assert!((got - want).length() < 1e-9, "{ijk:?}: {got} vs {want}");
    }
    // The copied block: value at file index (-5 + i, 3 + j, 2 + k).
    let (i, j, k) = (4usize, 5usize, 6usize);
    let want = 0.01 * (i + 1) as f32 + 0.1 * (0.7 * j as f32).sin() + 0.02 * (k * k) as f32;
    let local = [
        (-5 - o[0]) as usize + i,
        (3 - o[1]) as usize + j,
        (2 - o[2]) as usize + k,
    ];
    assert!((g.volume.at(local[0], local[1], local[2]) - want).abs() < 1e-6);
    // Named grids.
    let t = vdb::load(&fixture("multi.vdb"), Some("temperature")).unwrap();
    assert_eq!(t.volume.at(0, 0, 0), 300.0);
}

#[test]
fn grid_choice_errors_name_the_grids() {
    let e = vdb::load(&fixture("vec3.vdb"), None).unwrap_err().message;
    assert!(
        e.contains("vec3.vdb")
            && e.contains("no float or double grid")
            && e.contains("`vel` (vec3s"),
        "{e}"
    );
    let e = vdb::load(&fixture("multi.vdb"), Some("vel"))
        .unwrap_err()
        .message;
    assert!(
        e.contains("grid `vel` holds vec3s values")
            && e.contains("`density`")
            && e.contains("`temperature`"),
        "{e}"
    );
    let e = vdb::load(&fixture("multi.vdb"), Some("smoke"))
        .unwrap_err()
        .message;
    assert!(e.contains("no grid named `smoke`"), "{e}");
    for g in [
        "`density` (float, fog volume)",
        "`temperature` (float, fog volume)",
        "`vel` (vec3s, unknown class)",
    ] {
        assert!(e.contains(g), "{e}");
    }
}

#[test]
fn truncated_and_corrupt_files_are_errors() {
    let dir = scratch("vdb_truncated");
    let bytes = std::fs::read(fixture("fog_sphere.vdb")).unwrap();
    vdb::check_layout(&bytes).unwrap();
    let n = bytes.len();
    for len in [0, 4, 8, 20, 60, 100, 300, 1000, n / 2, n - 100, n - 1] {
        let p = dir.join(format!("t{len}.vdb"));
        std::fs::write(&p, &bytes[..len]).unwrap();
        let e = vdb::load(&p, None).expect_err(&format!("{len} bytes"));
        assert!(
            e.message.contains(&format!("t{len}.vdb")),
            "{len}: {}",
            e.message
        );
        assert!(vdb::list_grids(&p).is_err(), "{len} bytes listed");
    }
    // Not a VDB file at all; and a descriptor whose end offset points past the file.
    let p = dir.join("magic.vdb");
    let mut bad = bytes.clone();
    bad[0] ^= 0xff;
    std::fs::write(&p, &bad).unwrap();
    assert!(vdb::load(&p, None)
        .unwrap_err()
        .message
        .contains("not a VDB file"));
    let p = dir.join("text.vdb");
    std::fs::write(&p, "hello, I am not a volume\n").unwrap();
    assert!(vdb::list_grids(&p).is_err());
    let e = vdb::load(&dir.join("missing.vdb"), None).unwrap_err();
    assert!(e.message.contains("does not exist"), "{}", e.message);
}

#[test]
fn sparse_sampling_equals_the_dense_copy() {
    for file in ["fog_sphere.vdb", "ls_sphere.vdb", "multi.vdb"] {
        let g = vdb::load(&fixture(file), None).unwrap();
        let dense = g.volume.to_volume().unwrap();
        let VoxelData::F32(values) = &dense.data else {
            panic!()
        };
        let view = Trilinear(GridView::new(values, dense.geometry.dims));
        let sparse = SparseTrilinear(&g.volume);
        let max = dense.geometry.index_max().as_vec3();
        let mut rng = Lcg(11);
        for _ in 0..50_000 {
            let p = Vec3::new(rng.next(), rng.next(), rng.next()) * max;
            let (a, b) = (view.sample(p), sparse.sample(p));
            assert!((a - b).abs() <= 1e-6, "{file} at {p}: dense {a} sparse {b}");
        }
        // The sparse copy is smaller than the dense box except for tiny grids.
        assert!(
            g.volume.memory_bytes() <= g.volume.dense_bytes() * 2,
            "{file}"
        );
    }
}

fn vdb_scene(source: &str, grid: &str) -> String {
    format!(
        r#"
[output]
path = "target/test-scratch/vdb.exr"
width = 24
height = 20
[camera]
position = [1.0, 2.0, 9.0]
focal_point = [1.0, 2.0, 3.0]
fov = 30.0
[volume]
source = "{source}"
{grid}
[transfer]
color = [[0.0, 1.0, 1.0, 1.0], [1.0, 1.0, 0.5, 0.2]]
opacity = [[0.0, 0.0], [1.0, 0.8]]
[render]
step = 0.5
"#
    )
}

#[test]
fn scenes_render_vdb_sparse_exactly_as_dense() {
    let p = plan(&vdb_scene("tests/fixtures/vdb/fog_sphere.vdb", ""));
    let VolumeSource::Sparse(sparse) = &p.volume else {
        panic!("a .vdb source stays sparse")
    };
    let film = render(&p, p.frames[0]);
    let mut dense_plan = p.clone();
    dense_plan.volume = VolumeSource::Grid(sparse.to_volume().unwrap());
    let dense = render(&dense_plan, p.frames[0]);
    assert_eq!(film.pixels.len(), dense.pixels.len());
    let mut lit = 0;
    for (a, b) in film.pixels.iter().zip(&dense.pixels) {
        assert_eq!(a.rgba, b.rgba);
        lit += usize::from(a.rgba[3] > 0.01);
    }
    assert!(lit > 20, "the sphere is in view: {lit} pixels");
    // The `grid` key picks a grid; a wrong one is an error that lists them.
    let p = plan(&vdb_scene(
        "tests/fixtures/vdb/multi.vdb",
        "grid = \"temperature\"",
    ));
    assert_eq!(p.volume.geometry().dims, [8, 8, 8]);
    let e = crate::common::plan_error(&vdb_scene(
        &fixture("multi.vdb").display().to_string(),
        "grid = \"smoke\"",
    ));
    assert!(
        e.contains("no grid named `smoke`") && e.contains("`temperature`"),
        "{e}"
    );
    let e = crate::common::plan_error(&vdb_scene("x.vti", "grid = \"density\""));
    assert!(e.contains("picks a grid of a .vdb file"), "{e}");
}

fn pyopenvdb_available() -> bool {
    Command::new("/usr/bin/python3")
        .args(["-c", "import pyopenvdb"])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_volbatch"))
        .args(args)
        .current_dir(repo())
        .output()
        .unwrap()
}

#[test]
fn convert_writes_vdb_that_openvdb_reads() {
    let dir = scratch("vdb_convert");
    // VDB -> VTI -> VDB: the values survive (tolerance 0).
    let vti = dir.join("fog.vti");
    let out = dir.join("fog.vdb");
    let s = |p: &Path| p.display().to_string();
    let o = run(&["convert", &s(&fixture("fog_sphere.vdb")), &s(&vti)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run(&["convert", &s(&vti), &s(&out), "--name", "smoke"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a = vdb::load(&fixture("fog_sphere.vdb"), None).unwrap();
    let b = vdb::load(&out, Some("smoke")).unwrap();
    assert_eq!(b.info.class, GridClass::FogVolume);
    assert_eq!(b.info.active_voxels, Some(2103));
    let wa = a.volume.geometry.world_from_index();
    let wb = b.volume.geometry.world_from_index();
    assert!((wa.transform_point3(DVec3::ZERO) - wb.transform_point3(DVec3::ZERO)).length() < 1e-12);
    let (da, db) = (a.volume.to_volume().unwrap(), b.volume.to_volume().unwrap());
    assert_eq!(da.data, db.data);
    // A tolerance drops the faint voxels.
    let lossy = dir.join("lossy.vdb");
    let o = run(&["convert", &s(&vti), &s(&lossy), "--tolerance", "0.3"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c = &vdb::list_grids(&lossy).unwrap()[0];
    assert!(c.active_voxels.unwrap() < 2103, "{:?}", c.active_voxels);
    // OpenVDB's own Python module reads it. The .vti lost the file's index offset (-8): the
    // sphere's centre, world (1, 2, 3), is index (8, 8, 8) of the written grid.
    if !pyopenvdb_available() {
        assert!(
            std::env::var_os("VOLBATCH_REQUIRE_PYOPENVDB").is_none(),
            "pyopenvdb is required (apt-get install python3-openvdb)"
        );
        eprintln!("skipping the pyopenvdb check: /usr/bin/python3 has no pyopenvdb");
        return;
    }
    let script = format!(
        "import pyopenvdb as v\ng = v.read({:?}, 'smoke')\nprint(g.valueTypeName, g.activeVoxelCount(), g.gridClass, g.getConstAccessor().getValue((8, 8, 8)), g.transform.indexToWorld((8, 8, 8)))",
        s(&out)
    );
    let o = Command::new("/usr/bin/python3")
        .args(["-c", &script])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        text.trim(),
        "float 2103 fog volume 1.0 (1.0, 2.0, 3.0)",
        "{text}"
    );
}

#[test]
fn cli_info_and_isolated_reads() {
    let s = |p: &Path| p.display().to_string();
    let o = run(&["info", &s(&fixture("multi.vdb"))]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("grid `density`: float, fog volume")
            && text.contains("index bbox: [-5 3 2] .. [31 31 31]"),
        "{text}"
    );
    let o = run(&["info", "--isolate", &s(&fixture("ls_sphere.vdb"))]);
    assert!(o.status.success() && String::from_utf8_lossy(&o.stdout).contains("level set"));
    let dir = scratch("vdb_cli");
    let p = dir.join("short.vdb");
    std::fs::write(&p, &std::fs::read(fixture("multi.vdb")).unwrap()[..5000]).unwrap();
    let o = run(&["convert", "--isolate", &s(&p), &s(&dir.join("x.vti"))]);
    assert_eq!(o.status.code(), Some(3), "an input error");
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("truncated"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

// ----------------------------------------------------------------------------------------
// Untrusted files (issue 29): every committed crasher is a clean input error, OpenVDB runs
// in a child process whose crash is an error, and a replayable fuzz corpus.

fn bad_fixtures() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(fixture("bad"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| vdb::is_vdb_path(p))
        .collect();
    v.sort();
    v
}

/// `volbatch ARGS` under an address-space limit when `prlimit` exists (the info run).
fn run_limited(limit: Option<u64>, args: &[&str]) -> std::process::Output {
    let bin = env!("CARGO_BIN_EXE_volbatch");
    let mut cmd = match limit {
        Some(bytes) if Path::new("/usr/bin/prlimit").exists() => {
            let mut c = Command::new("/usr/bin/prlimit");
            c.arg(format!("--as={bytes}")).arg("--").arg(bin);
            c
        }
        _ => Command::new(bin),
    };
    cmd.args(args)
        .current_dir(repo())
        .env_remove(vdb::IN_PROCESS_ENV)
        .output()
        .unwrap()
}

/// A clean input error: exit code 3, not a signal, stderr `volbatch: error: <file>: ...`.
fn assert_clean_input_error(o: &std::process::Output, file: &Path, what: &str) -> String {
    use std::os::unix::process::ExitStatusExt;
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(
        o.status.signal(),
        None,
        "{what}: killed by a signal (core dumped: {}): {err}",
        o.status.core_dumped()
    );
    assert_eq!(o.status.code(), Some(3), "{what}: {err}");
    let name = file.file_name().unwrap().to_string_lossy();
    assert!(
        err.starts_with("volbatch: error: ") && err.lines().next().unwrap().contains(&*name),
        "{what}: {err}"
    );
    err
}

#[test]
fn committed_crashers_are_clean_errors_for_info_render_and_convert() {
    let dir = scratch("vdb_bad");
    let files = bad_fixtures();
    assert!(
        files.len() >= 20,
        "tests/fixtures/vdb/bad/ holds the crashers"
    );
    if !Path::new("/usr/bin/prlimit").exists() {
        eprintln!("info runs without a memory limit: /usr/bin/prlimit is missing");
    }
    for f in &files {
        let s = f.display().to_string();
        let stem = f.file_stem().unwrap().to_string_lossy().into_owned();
        // `info` reads metadata only: 512 MiB of address space is plenty for a valid file,
        // and far less than a lying length asks for.
        let o = run_limited(Some(512 << 20), &["info", &s]);
        let err = assert_clean_input_error(&o, f, &format!("info {stem}"));
        // The validator, not OpenVDB, found it: the message names the byte.
        assert!(err.contains(": byte "), "info {stem}: {err}");
        let vti = dir.join(format!("{stem}.vti"));
        let o = run_limited(None, &["convert", &s, &vti.display().to_string()]);
        assert_clean_input_error(&o, f, &format!("convert {stem}"));
        assert!(!vti.exists(), "convert {stem} wrote {}", vti.display());
        let frames = dir.join(&stem);
        let scene = dir.join(format!("{stem}.toml"));
        let text = vdb_scene(&s, "").replace(
            "target/test-scratch/vdb.exr",
            &frames.join("f.#.exr").display().to_string(),
        );
        std::fs::write(&scene, text).unwrap();
        let o = run_limited(
            None,
            &["render", &scene.display().to_string(), "--progress", "none"],
        );
        assert_clean_input_error(&o, f, &format!("render {stem}"));
        let written = std::fs::read_dir(&frames).map(|d| d.count()).unwrap_or(0);
        assert_eq!(
            written,
            0,
            "render {stem} wrote files in {}",
            frames.display()
        );
    }
}

/// A stand-in for the reader process (a shell script) that misbehaves.
fn fake_reader(dir: &Path, name: &str, body: &str) -> vdb::Reader {
    use std::os::unix::fs::PermissionsExt;
    let p = dir.join(name);
    std::fs::write(&p, format!("#!/bin/sh\n{body}\n")).unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    vdb::Reader::Child(p)
}

#[test]
fn the_reader_process_crashing_or_lying_is_an_input_error() {
    use volbatch::error::ErrorKind;
    let dir = scratch("vdb_child");
    let f = fixture("fog_sphere.vdb");
    let bin = env!("CARGO_BIN_EXE_volbatch");
    let cases = [
        ("segv.sh", "kill -SEGV $$".to_string(), "crashed (SIGSEGV"),
        ("abort.sh", "kill -ABRT $$".to_string(), "crashed (SIGABRT"),
        (
            "garbage.sh",
            "echo this is not the pipe format".to_string(),
            "malformed answer",
        ),
        (
            "nothing.sh",
            "echo hi".to_string(),
            "exited with code 0 without an answer",
        ),
        (
            "short.sh",
            format!("\"{bin}\" \"$@\" | head -c 100"),
            "without an answer",
        ),
        (
            "exit.sh",
            "echo oops >&2; exit 7".to_string(),
            "exited with code 7",
        ),
    ];
    for (name, body, want) in cases {
        let reader = fake_reader(&dir, name, &body);
        let e = vdb::load_with(&f, None, &reader).unwrap_err();
        assert_eq!(e.kind, ErrorKind::Input, "{name}: {}", e.message);
        assert!(
            e.message.starts_with(&f.display().to_string()) && e.message.contains(want),
            "{name}: {}",
            e.message
        );
        assert!(vdb::list_grids_with(&f, &reader).is_err(), "{name}");
    }
    // The real reader process gives what the in-process read gives.
    let child = vdb::Reader::Child(bin.into());
    for file in [
        "fog_sphere.vdb",
        "ls_sphere.vdb",
        "multi.vdb",
        "tiny_half.vdb",
    ] {
        let p = fixture(file);
        let a = vdb::load_with(&p, None, &vdb::Reader::InProcess).unwrap();
        let b = vdb::load_with(&p, None, &child).unwrap();
        assert_eq!(a.info, b.info, "{file}");
        assert_eq!(a.mapping, b.mapping, "{file}");
        assert_eq!(
            a.volume.to_volume().unwrap().data,
            b.volume.to_volume().unwrap().data,
            "{file}"
        );
        assert_eq!(
            vdb::list_grids_with(&p, &vdb::Reader::InProcess).unwrap(),
            vdb::list_grids_with(&p, &child).unwrap(),
            "{file}"
        );
    }
    // The grid-choice errors come back from the child unchanged.
    let e = vdb::load_with(&fixture("multi.vdb"), Some("smoke"), &child).unwrap_err();
    assert!(e.message.contains("no grid named `smoke`"), "{}", e.message);
    // VOLBATCH_VDB_IN_PROCESS=1: the CLI reads in this process, with the same result.
    let out = dir.join("in_process.vti");
    let o = Command::new(bin)
        .args([
            "convert",
            &f.display().to_string(),
            &out.display().to_string(),
        ])
        .env(vdb::IN_PROCESS_ENV, "1")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
