//! VTK interop against VTK's own numbers: the real files in ../shared/data/vtk (facts in
//! tests/data/vtk_facts.json, from scripts/vtk_facts.py), the generated fixtures in
//! tests/fixtures/vtk (expected.json, from scripts/make_vtk_fixtures.py), bad files, and
//! write_vti -> load round trips.

use glam::{DMat3, DVec3};
use serde_json::Value;
use std::path::{Path, PathBuf};
use volbatch::volume::vtk::{describe, load, write_vti, ArraySelect, Component};
use volbatch::volume::{ScalarType, Volume, VoxelData};
use volbatch::ErrorKind;

fn manifest() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn num(v: &Value) -> f64 {
    match v {
        Value::String(s) if s == "NaN" => f64::NAN,
        Value::String(s) if s == "Infinity" => f64::INFINITY,
        Value::String(s) if s == "-Infinity" => f64::NEG_INFINITY,
        v => v.as_f64().unwrap_or_else(|| panic!("not a number: {v}")),
    }
}

fn vec3(v: &Value) -> DVec3 {
    DVec3::new(num(&v[0]), num(&v[1]), num(&v[2]))
}

fn dims(v: &Value) -> [usize; 3] {
    [0, 1, 2].map(|i| v[i].as_u64().unwrap() as usize)
}

/// VTK's row-major direction (rows are world axes) as our column matrix.
fn direction(v: &Value) -> DMat3 {
    let r = |i: usize, j: usize| num(&v[i][j]);
    DMat3::from_cols(
        DVec3::new(r(0, 0), r(1, 0), r(2, 0)),
        DVec3::new(r(0, 1), r(1, 1), r(2, 1)),
        DVec3::new(r(0, 2), r(1, 2), r(2, 2)),
    )
}

fn vtk_type(name: &str) -> ScalarType {
    match name {
        "unsigned char" => ScalarType::U8,
        "signed char" | "char" => ScalarType::I8,
        "short" => ScalarType::I16,
        "unsigned short" => ScalarType::U16,
        "int" => ScalarType::I32,
        "unsigned int" => ScalarType::U32,
        "long" | "long long" | "vtkIdType" => ScalarType::I64,
        "unsigned long" | "unsigned long long" => ScalarType::U64,
        "float" => ScalarType::F32,
        "double" => ScalarType::F64,
        o => panic!("unknown VTK type {o}"),
    }
}

fn select(name: &str, cell: bool, c: usize) -> ArraySelect {
    let array = Some(if cell {
        format!("cell:{name}")
    } else {
        name.to_string()
    });
    ArraySelect {
        array,
        component: Component::Index(c),
    }
}

/// Value `i` exactly as an f64 or, for 64-bit integers, compared exactly against JSON ints.
fn same_value(data: &VoxelData, i: usize, want: &Value) -> bool {
    match data {
        VoxelData::I64(v) => want.as_i64() == Some(v[i]),
        VoxelData::U64(v) => want.as_u64() == Some(v[i]),
        VoxelData::F32(v) => {
            let w = num(want);
            (w.is_nan() && v[i].is_nan()) || (v[i] as f64) == w
        }
        d => {
            let (g, w) = (d.get_f64(i), num(want));
            (w.is_nan() && g.is_nan()) || g == w
        }
    }
}

/// Bit-exact equality of two voxel arrays (NaN == NaN with the same payload).
fn bits_equal(a: &VoxelData, b: &VoxelData) -> bool {
    match (a, b) {
        (VoxelData::F32(x), VoxelData::F32(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits())
        }
        (VoxelData::F64(x), VoxelData::F64(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits())
        }
        (a, b) => a == b,
    }
}

fn close(a: DVec3, b: DVec3) -> bool {
    (a - b).abs().max_element() <= 1e-12 * (1.0 + b.abs().max_element())
}

/// Expected geometry of a point or cell array from VTK's facts.
fn expected_geometry(f: &Value, cell: bool) -> ([usize; 3], DVec3, DVec3, DMat3) {
    let pd = dims(&f["dims"]);
    let s = vec3(&f["spacing"]);
    let d = direction(&f["direction"]);
    let e = &f["extent"];
    let mut first = DVec3::new(num(&e[0]), num(&e[2]), num(&e[4])) * s;
    let mut dm = pd;
    if cell {
        for a in 0..3 {
            if pd[a] > 1 {
                first[a] += 0.5 * s[a];
                dm[a] = pd[a] - 1;
            }
        }
    }
    (dm, vec3(&f["origin"]) + d * first, s, d)
}

fn check_geometry(v: &Volume, f: &Value, cell: bool, what: &str) {
    let (d, o, s, m) = expected_geometry(f, cell);
    assert_eq!(v.geometry.dims, d, "{what}: dims");
    assert_eq!(v.geometry.spacing, s, "{what}: spacing");
    assert!(
        close(v.geometry.origin, o),
        "{what}: origin {} vs {o}",
        v.geometry.origin
    );
    assert_eq!(v.geometry.direction, m, "{what}: direction");
}

fn finite_range(values: &[f64]) -> Option<(f64, f64)> {
    let f: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    (!f.is_empty()).then(|| {
        (
            f.iter().copied().fold(f64::INFINITY, f64::min),
            f.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        )
    })
}

/// The real VTK files of the shared data folder, when it is there (see
/// [`crate::common::skip_or_fail`]).
fn real_dir() -> Option<PathBuf> {
    let d = manifest().join("../shared/data/vtk");
    if d.is_dir() {
        Some(d)
    } else {
        crate::common::skip_or_fail(
            "real VTK files",
            &format!("{} is absent (the shared data folder)", d.display()),
        );
        None
    }
}

#[test]
fn real_files_match_what_vtk_reports() {
    let Some(dir) = real_dir() else { return };
    let facts = json(&manifest().join("tests/data/vtk_facts.json"));
    let files = facts["files"].as_object().unwrap();
    assert_eq!(files.len(), 5);
    for (name, f) in files {
        let path = dir.join(name);
        if !path.exists() {
            crate::common::skip_or_fail(name, &format!("not in {}", dir.display()));
            continue;
        }
        let t = std::time::Instant::now();
        let default = load(&path, &ArraySelect::default()).unwrap();
        eprintln!("{name}: default array loaded in {:?}", t.elapsed());
        let mut checked = 0;
        for (key, cell) in [("point_arrays", false), ("cell_arrays", true)] {
            for a in f[key].as_array().unwrap() {
                let aname = a["name"].as_str().unwrap();
                let ncomp = a["components"].as_u64().unwrap() as usize;
                for c in 0..ncomp {
                    let what = format!("{name} {aname}[{c}]");
                    let v = load(&path, &select(aname, cell, c)).unwrap();
                    check_geometry(&v, f, cell, &what);
                    assert_eq!(
                        v.data.scalar_type(),
                        vtk_type(a["type"].as_str().unwrap()),
                        "{what}: type"
                    );
                    let r = &a["range"][c];
                    assert_eq!(
                        v.stats.range,
                        Some((num(&r[0]), num(&r[1]))),
                        "{what}: range"
                    );
                    let d = v.geometry.dims;
                    for s in a["samples"].as_array().unwrap() {
                        let ijk = dims(&s["ijk"]);
                        let lin = ijk[0] + d[0] * (ijk[1] + d[1] * ijk[2]);
                        assert!(
                            same_value(&v.data, lin, &s["value"][c]),
                            "{what} at {ijk:?}: {} vs {}",
                            v.data.get_f64(lin),
                            s["value"][c]
                        );
                    }
                    checked += 1;
                }
                if let Some(mr) = a.get("magnitude_range") {
                    let m = load(
                        &path,
                        &ArraySelect {
                            array: Some(aname.into()),
                            component: Component::Magnitude,
                        },
                    )
                    .unwrap();
                    let want = if vtk_type(a["type"].as_str().unwrap()) == ScalarType::F64 {
                        ScalarType::F64
                    } else {
                        ScalarType::F32
                    };
                    assert_eq!(m.data.scalar_type(), want);
                    let (lo, hi) = m.stats.range.unwrap();
                    let tol = 1e-6 * (1.0 + num(&mr[1]).abs());
                    assert!(
                        (lo - num(&mr[0])).abs() <= tol && (hi - num(&mr[1])).abs() <= tol,
                        "{name} {aname} magnitude range {lo}..{hi} vs {mr}"
                    );
                }
            }
        }
        assert!(checked > 0, "{name}: no arrays checked");
        // The default is the active scalars, else the first point array, else the first cell array.
        let first = f["active_scalars"]
            .as_str()
            .map(|s| (s.to_string(), false))
            .unwrap_or_else(|| match f["point_arrays"].as_array().unwrap().first() {
                Some(a) => (a["name"].as_str().unwrap().to_string(), false),
                None => (
                    f["cell_arrays"][0]["name"].as_str().unwrap().to_string(),
                    true,
                ),
            });
        let expect = load(&path, &select(&first.0, first.1, 0)).unwrap();
        assert!(
            bits_equal(&default.data, &expect.data),
            "{name}: default array"
        );
        let text = describe(&path).unwrap();
        assert!(
            text.contains(&format!(
                "{} x {} x {} points",
                f["dims"][0], f["dims"][1], f["dims"][2]
            )),
            "{text}"
        );
    }
}

#[test]
fn real_files_known_shapes() {
    let Some(dir) = real_dir() else { return };
    let iron = load(&dir.join("ironProt.vtk"), &ArraySelect::default()).unwrap();
    assert_eq!(
        (iron.geometry.dims, iron.data.scalar_type()),
        ([68, 68, 68], ScalarType::U8)
    );
    let chombo = load(&dir.join("chombo3d_1.vti"), &ArraySelect::default()).unwrap();
    // 17^3 points -> 16^3 cells, centres half a cell (0.25) in from the corner.
    assert_eq!(
        (chombo.geometry.dims, chombo.data.scalar_type()),
        ([16, 16, 16], ScalarType::F64)
    );
    assert_eq!(
        (chombo.geometry.spacing, chombo.geometry.origin),
        (DVec3::splat(0.5), DVec3::splat(0.25))
    );
    let carotid = describe(&dir.join("carotid.vtk")).unwrap();
    assert!(
        carotid.contains("point \"vectors\": Float32 x 167580, 3 components"),
        "{carotid}"
    );
    assert!(carotid.contains("magnitude: range"), "{carotid}");
    let e = load(
        &dir.join("carotid.vtk"),
        &ArraySelect {
            array: Some("pressure".into()),
            component: Component::Index(0),
        },
    )
    .unwrap_err();
    assert_eq!(
        e.kind,
        ErrorKind::Usage,
        "a wrong array name is the scene's mistake"
    );
    assert!(
        e.message.contains("carotid.vtk")
            && e.message.contains("\"scalars\"")
            && e.message.contains("\"vectors\""),
        "{}",
        e.message
    );
    let e = load(
        &dir.join("vase_4comp.vti"),
        &ArraySelect {
            array: None,
            component: Component::Index(4),
        },
    )
    .unwrap_err();
    assert!(
        e.message.contains("out of range") && e.message.contains("4 components"),
        "{}",
        e.message
    );
}

fn fixtures() -> (PathBuf, Value) {
    let dir = manifest().join("tests/fixtures/vtk");
    let exp = json(&dir.join("expected.json"));
    (dir, exp)
}

#[test]
fn every_fixture_matches_what_vtk_reads() {
    let (dir, exp) = fixtures();
    let values = exp["values"].as_object().unwrap();
    let good = exp["good"].as_object().unwrap();
    assert!(
        good.len() >= 70,
        "expected.json lists {} good fixtures",
        good.len()
    );
    let mut arrays = 0;
    for (name, f) in good {
        let path = dir.join(name);
        describe(&path).unwrap_or_else(|e| panic!("{name}: describe failed: {}", e.message));
        for (key, cell) in [("point_arrays", false), ("cell_arrays", true)] {
            for a in f[key].as_array().unwrap() {
                let aname = a["name"].as_str().unwrap();
                let ncomp = a["components"].as_u64().unwrap() as usize;
                let all = values[a["values"].as_str().unwrap()].as_array().unwrap();
                assert_eq!(all.len(), ncomp * a["tuples"].as_u64().unwrap() as usize);
                for c in 0..ncomp {
                    let what = format!("{name} {aname}[{c}]");
                    let v = load(&path, &select(aname, cell, c))
                        .unwrap_or_else(|e| panic!("{what}: {}", e.message));
                    check_geometry(&v, f, cell, &what);
                    assert_eq!(
                        v.data.scalar_type(),
                        vtk_type(a["type"].as_str().unwrap()),
                        "{what}: type"
                    );
                    let want: Vec<&Value> = all.iter().skip(c).step_by(ncomp).collect();
                    assert_eq!(v.data.len(), want.len(), "{what}: count");
                    for (i, w) in want.iter().enumerate() {
                        // VTK 9.7's XML ASCII reader turns the "-inf" its writer wrote into +inf;
                        // we keep -inf, as every binary encoding of the same array says.
                        let vtk_bug = name.ends_with("ascii.vti")
                            && num(w) == f64::INFINITY
                            && v.data.get_f64(i) == f64::NEG_INFINITY;
                        assert!(
                            vtk_bug || same_value(&v.data, i, w),
                            "{what} value {i}: {} vs {w}",
                            v.data.get_f64(i)
                        );
                    }
                    let fl: Vec<f64> = want.iter().map(|w| num(w)).collect();
                    let fr = finite_range(&fl);
                    if matches!(v.data, VoxelData::F32(_) | VoxelData::F64(_))
                        || fr.is_some_and(|(lo, hi)| lo.abs() < 9e15 && hi.abs() < 9e15)
                    {
                        assert_eq!(v.stats.range, fr, "{what}: range");
                    }
                    let nan = fl.iter().filter(|x| x.is_nan()).count();
                    let inf = fl.iter().filter(|x| x.is_infinite()).count();
                    assert_eq!(
                        (v.stats.nan_count, v.stats.inf_count),
                        (nan, inf),
                        "{what}: NaN/Inf counts"
                    );
                    if nan == 0
                        && inf == 0
                        && matches!(v.data, VoxelData::F32(_) | VoxelData::F64(_))
                    {
                        let r = &a["range"][c];
                        assert_eq!(
                            v.stats.range,
                            Some((num(&r[0]), num(&r[1]))),
                            "{what}: VTK's range"
                        );
                    }
                    arrays += 1;
                }
            }
        }
        if let Some(active) = f["active_scalars"].as_str() {
            let d = load(&path, &ArraySelect::default()).unwrap();
            let n = load(&path, &select(active, false, 0)).unwrap();
            assert!(
                bits_equal(&d.data, &n.data),
                "{name}: default is not the active scalars {active}"
            );
        }
    }
    eprintln!(
        "checked {arrays} array components in {} fixtures",
        good.len()
    );
}

#[test]
fn fixture_coverage_is_what_the_issue_asks() {
    let (dir, exp) = fixtures();
    let good = exp["good"].as_object().unwrap();
    for needle in [
        "big",
        "uint64",
        "lz4",
        "lzma",
        "zlib",
        "appended_raw",
        "appended_b64",
        "binary",
        "ascii",
        "direction",
        "extent",
    ] {
        assert!(
            good.keys()
                .any(|k| k.starts_with("xml_") && k.contains(needle)),
            "no .vti fixture for {needle}"
        );
    }
    for t in [
        "unsigned_char",
        "char",
        "short",
        "unsigned_short",
        "int",
        "unsigned_int",
        "long",
        "float",
        "double",
    ] {
        for enc in ["binary", "ascii"] {
            assert!(
                good.contains_key(&format!("legacy_{t}_{enc}.vtk")),
                "no legacy {t} {enc}"
            );
        }
    }
    let v1 = std::fs::read_to_string(dir.join("legacy_v1_aspect_ratio.vtk")).unwrap();
    assert!(v1.contains("ASPECT_RATIO") && v1.starts_with("# vtk DataFile Version 1.0"));
    let e = &good["xml_direction.vti"];
    assert_ne!(direction(&e["direction"]), DMat3::IDENTITY);
}

#[test]
fn oriented_volume_maps_index_to_world_like_vtk() {
    let (dir, exp) = fixtures();
    let f = &exp["good"]["xml_extent_direction_ascii.vti"];
    let v = load(
        &dir.join("xml_extent_direction_ascii.vti"),
        &ArraySelect::default(),
    )
    .unwrap();
    // VTK: world = origin + D * (spacing * (extent_start + ijk)).
    let (o, s, d) = (
        vec3(&f["origin"]),
        vec3(&f["spacing"]),
        direction(&f["direction"]),
    );
    let e = &f["extent"];
    let ijk = DVec3::new(1.0, 2.0, 3.0);
    let abs = DVec3::new(num(&e[0]), num(&e[2]), num(&e[4])) + ijk;
    let want = o + d * (s * abs);
    let got = v.geometry.world_from_index().transform_point3(ijk);
    assert!(close(got, want), "{got} vs {want}");
}

#[test]
fn bad_files_give_clear_input_errors() {
    let (dir, exp) = fixtures();
    let bad = exp["bad"].as_object().unwrap();
    assert!(bad.len() >= 10);
    for (name, must) in bad {
        let path = dir.join(name);
        let must = must.as_str().unwrap();
        for r in [
            load(&path, &ArraySelect::default()).map(|_| ()),
            describe(&path).map(|_| ()),
        ] {
            let e = r.expect_err(name);
            assert_eq!(e.kind, ErrorKind::Input, "{name}");
            assert!(
                e.message.contains(name.as_str()),
                "{name}: message does not name the file: {}",
                e.message
            );
            assert!(
                e.message.contains(must),
                "{name}: expected \"{must}\" in: {}",
                e.message
            );
        }
    }
    let e = load(&dir.join("does-not-exist.vti"), &ArraySelect::default()).unwrap_err();
    assert_eq!(e.kind, ErrorKind::Input);
}

/// Headers whose sizes overflow 64-bit arithmetic, or ask for more memory than there is,
/// are refused before anything is allocated, by `info` (which reads the arrays) as by a
/// render.
#[test]
fn sizes_from_a_header_are_checked_before_allocation() {
    let fuzz = crate::common::repo().join("tests/fixtures/fuzz");
    let huge = fuzz.join("legacy_dimensions_overflow.vtk");
    let huge = huge.to_str().unwrap();
    for args in [
        vec!["info", huge],
        vec!["convert", huge, "/tmp/volbatch-never.vti"],
    ] {
        let (code, _, stderr) = crate::common::volbatch(&args);
        assert_eq!(code, 3, "{args:?}: {stderr}");
        assert!(
            stderr.contains("legacy_dimensions_overflow.vtk")
                && stderr.contains("give 55340232246898458627 points, more than the 2^40"),
            "{stderr}"
        );
    }
    // A valid file, with less memory allowed than its values take: the error has both figures.
    let (dir, _) = fixtures();
    let file = dir.join("xml_ascii.vti");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_volbatch"))
        .args(["info", file.to_str().unwrap()])
        .env("VOLBATCH_MEMORY_LIMIT", "100")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("xml_ascii.vti")
            && stderr.contains("of memory, and VOLBATCH_MEMORY_LIMIT leaves 100 bytes"),
        "{stderr}"
    );
}

#[test]
fn every_truncation_of_a_file_errors_without_panicking() {
    let (dir, _) = fixtures();
    let tmp = std::env::temp_dir().join(format!("volbatch-vtk-trunc-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    for name in [
        "legacy_multi_binary_v51.vtk",
        "legacy_double_ascii.vtk",
        "xml_appended_raw_lz4_uint64_big.vti",
        "xml_binary_zlib_uint32_little.vti",
        "xml_appended_b64_lzma_uint32_big.vti",
    ] {
        let bytes = std::fs::read(dir.join(name)).unwrap();
        let p = tmp.join(name);
        let step = (bytes.len() / 97).max(1);
        let mut cut = 0;
        while cut < bytes.len() {
            std::fs::write(&p, &bytes[..cut]).unwrap();
            // Either a clean error or (when only trailing whitespace/markup is cut) a volume.
            let r = std::panic::catch_unwind(|| load(&p, &ArraySelect::default()));
            let r = r.unwrap_or_else(|_| panic!("{name} cut at {cut} panicked"));
            if let Err(e) = r {
                assert_eq!(e.kind, ErrorKind::Input);
            }
            cut += step;
        }
    }
    std::fs::remove_dir_all(&tmp).unwrap();
}

#[test]
fn write_vti_round_trips_bit_exact() {
    let (dir, exp) = fixtures();
    let tmp = std::env::temp_dir().join(format!("volbatch-vtk-rt-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let mut sources: Vec<(PathBuf, String, bool)> = Vec::new();
    let f = &exp["good"]["xml_extent_direction_ascii.vti"];
    for a in f["point_arrays"].as_array().unwrap() {
        sources.push((
            dir.join("xml_extent_direction_ascii.vti"),
            a["name"].as_str().unwrap().into(),
            false,
        ));
    }
    sources.push((dir.join("xml_direction.vti"), "cell_Float64".into(), true));
    if let Some(real) = real_dir() {
        for n in ["ironProt.vtk", "carotid.vtk", "vase.vti", "chombo3d_1.vti"] {
            sources.push((real.join(n), String::new(), false));
        }
    }
    for (k, (src, name, cell)) in sources.iter().enumerate() {
        let sel = if name.is_empty() {
            ArraySelect::default()
        } else {
            select(name, *cell, 0)
        };
        let v = load(src, &sel).unwrap();
        let out = tmp.join(format!("rt{k}.vti"));
        write_vti(&out, &v, if name.is_empty() { "values" } else { name }).unwrap();
        let back = load(&out, &ArraySelect::default()).unwrap();
        let what = format!("{} {name}", src.display());
        assert_eq!(back.geometry, v.geometry, "{what}: geometry");
        assert_eq!(
            back.data.scalar_type(),
            v.data.scalar_type(),
            "{what}: type"
        );
        assert!(bits_equal(&back.data, &v.data), "{what}: values");
        assert_eq!(
            (back.stats.nan_count, back.stats.inf_count),
            (v.stats.nan_count, v.stats.inf_count)
        );
        let leftovers: Vec<_> = std::fs::read_dir(&tmp)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
            .collect();
        assert!(leftovers.is_empty(), "temporary file left behind");
    }
    // The written file is one VTK reads too: appended raw, zlib, UInt64 header.
    let text = std::fs::read(tmp.join("rt0.vti")).unwrap();
    let head = String::from_utf8_lossy(&text[..text.len().min(2000)]);
    assert!(
        head.contains("compressor=\"vtkZLibDataCompressor\"")
            && head.contains("header_type=\"UInt64\"")
            && head.contains("encoding=\"raw\"")
    );
    std::fs::remove_dir_all(&tmp).unwrap();
}

#[test]
fn describe_reports_nan_inf_and_memory() {
    let (dir, _) = fixtures();
    let text = describe(&dir.join("xml_appended_raw_zlib_uint64_big.vti")).unwrap();
    for needle in [
        "VTK XML ImageData 1.0, BigEndian, header UInt64, zlib",
        "dimensions: 4 x 3 x 5 points (60), 3 x 2 x 4 cells (24)",
        "spacing:    0.5 0.25 2",
        "origin:     0.5 -1.25 2",
        "point \"Float32_nonfinite\": Float32 x 60, 1 component",
        "NaN 1, Inf 2",
        "cell \"cell_Int16\": Int16 x 24",
        "[active scalars]",
        "memory:",
        "appended raw, zlib",
    ] {
        assert!(text.contains(needle), "missing \"{needle}\" in:\n{text}");
    }
    let legacy = describe(&dir.join("legacy_multi_binary_v51.vtk")).unwrap();
    assert!(
        legacy.contains("legacy VTK 5.1 BINARY (big-endian) STRUCTURED_POINTS"),
        "{legacy}"
    );
    assert!(
        legacy.contains("point \"rgba\": UInt8 x 60, 4 components"),
        "{legacy}"
    );
}

/// Loading a `.vti` reads the chosen array's bytes only: a file whose other array is
/// damaged still loads, while `describe` (which reads every array) and loading the damaged
/// one report it.
#[test]
fn loading_a_vti_reads_only_the_chosen_array() {
    let tmp = std::env::temp_dir().join(format!("volbatch-vtk-pick-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let mut f = br#"<?xml version="1.0"?>
<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" header_type="UInt32">
 <ImageData WholeExtent="0 1 0 1 0 0" Origin="0 0 0" Spacing="1 1 1">
  <Piece Extent="0 1 0 1 0 0"><PointData Scalars="good">
   <DataArray type="Float32" Name="good" format="appended" offset="0"/>
   <DataArray type="Float32" Name="bad" format="appended" offset="20"/>
  </PointData></Piece>
 </ImageData>
 <AppendedData encoding="raw">
  _"#
    .to_vec();
    f.extend_from_slice(&16u32.to_le_bytes());
    for v in [1.5f32, -2.0, 3.25, 4.0] {
        f.extend_from_slice(&v.to_le_bytes());
    }
    // The second block's header claims 99 bytes, not the 16 the extent needs.
    f.extend_from_slice(&99u32.to_le_bytes());
    f.extend_from_slice(&[0u8; 16]);
    f.extend_from_slice(b"\n </AppendedData>\n</VTKFile>\n");
    let p = tmp.join("two_arrays.vti");
    std::fs::write(&p, &f).unwrap();
    let v = load(&p, &ArraySelect::default()).unwrap();
    assert_eq!(v.data, VoxelData::F32(vec![1.5, -2.0, 3.25, 4.0]));
    let e = load(&p, &select("bad", false, 0)).unwrap_err();
    assert!(
        e.message.contains("\"bad\"") && e.message.contains("declares 99 bytes"),
        "{}",
        e.message
    );
    let e = describe(&p).unwrap_err();
    assert!(e.message.contains("declares 99 bytes"), "{}", e.message);
    std::fs::remove_dir_all(&tmp).unwrap();
}

/// A `.pvti` is read as one image from its pieces (every point of it compared with VTK's
/// reader by `every_fixture_matches_what_vtk_reads`); here: what `info` says of it, and the
/// errors for pieces that are missing or are themselves `.pvti` files.
#[test]
fn parallel_image_data_is_one_image_and_names_a_missing_piece() {
    let (dir, _) = fixtures();
    let ghost = dir.join("pvti_ghost_appended_zlib.pvti");
    let d = describe(&ghost).unwrap();
    assert!(d.contains("PImageData 0.1, 4 pieces, ghost level 1"), "{d}");
    assert!(
        d.contains("\"twice\"") && !d.contains("vtkGhostType"),
        "{d}"
    );
    let v = load(&ghost, &select("twice", true, 0)).unwrap();
    assert_eq!(
        v.geometry.dims,
        [9, 6, 4],
        "cells of WholeExtent -3 6 2 8 0 4"
    );

    let tmp = crate::common::scratch("pvti-missing");
    let lone = tmp.join("pvti_pieces_ascii.pvti");
    std::fs::copy(dir.join("pvti_pieces_ascii.pvti"), &lone).unwrap();
    let e = load(&lone, &ArraySelect::default()).unwrap_err();
    assert_eq!(e.kind, ErrorKind::Input);
    assert!(
        e.message
            .contains(&tmp.join("pvti_pieces_ascii_0.vti").display().to_string()),
        "the error names the piece file: {}",
        e.message
    );

    let nested = tmp.join("nested.pvti");
    let text = std::fs::read_to_string(dir.join("pvti_pieces_ascii.pvti")).unwrap();
    std::fs::write(
        &nested,
        text.replace("pvti_pieces_ascii_0.vti", "nested.pvti"),
    )
    .unwrap();
    let e = load(&nested, &ArraySelect::default()).unwrap_err();
    assert!(
        e.message.contains("a piece of a .pvti must be a .vti file"),
        "{}",
        e.message
    );
}
