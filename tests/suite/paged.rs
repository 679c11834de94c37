//! Volumes larger than the memory limit: read by bricks from their file, rendered within the
//! limit, bit-identical to the render of the same data in memory.

use crate::common::{scratch, volbatch};
use glam::DVec3;
use std::path::Path;
use volbatch::volume::vtk::{write_vti, write_vti_as, Compression};
use volbatch::volume::{Geometry, Volume, VoxelData};

/// The memory limit of the paged renders: half the test volume's 125 MiB (the process
/// itself takes 12 MB, 40 MB with the `openvdb` feature's libraries).
const LIMIT: &str = "62.5M";
const LIMIT_BYTES: u64 = 125 << 19;

/// A smooth blob with ripples on a 320^3 float32 grid (125 MiB).
fn volume() -> Volume {
    let dims = [320, 320, 320];
    let mut v = Vec::with_capacity(dims.iter().product());
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let p = [i, j, k].map(|n| n as f32);
                let [x, y, z] = [0, 1, 2].map(|a| 2.0 * p[a] / (dims[a] - 1) as f32 - 1.0);
                v.push(
                    (-4.0 * (x * x + y * y + z * z)).exp()
                        + 0.1 * (7.0 * x).sin() * (5.0 * y).cos(),
                );
            }
        }
    }
    Volume::new(
        Geometry::new(dims, DVec3::ZERO, DVec3::splat(0.4)),
        VoxelData::F32(v),
    )
    .unwrap()
}

fn scene(dir: &Path, source: &str, extra: &str) -> std::path::PathBuf {
    let text = format!(
        r#"[output]
path = "f.#.exr"
width = 72
height = 60
frames = "0"
[camera]
position = [250.0, -190.0, 150.0]
focal_point = [64.0, 64.0, 64.0]
up = [0.0, 0.0, 1.0]
fov = 30.0
[volume]
source = "{source}"
[transfer]
color = [[-0.2, 0.1, 0.2, 0.9], [0.5, 0.9, 0.9, 0.9], [1.1, 1.0, 0.5, 0.1]]
opacity = [[-0.2, 0.0], [0.3, 0.0], [0.6, 0.5], [1.1, 0.1]]
unit_distance = 2.0
[render]
step = 0.5
step_unit = "voxel"
{extra}"#
    );
    let path = dir.join(format!("s{}.toml", text.len()));
    std::fs::write(&path, text).unwrap();
    path
}

/// Renders `scene` to `out` with `args`; the pixels' hash and the process's peak RSS.
fn render(scene: &Path, out: &Path, args: &[&str]) -> (String, u64) {
    let (s, o) = (scene.to_str().unwrap(), out.to_str().unwrap());
    let mut all = vec!["render", s, "-o", o, "--progress", "json", "--no-manifest"];
    all.extend_from_slice(args);
    let (code, stdout, stderr) = volbatch(&all);
    assert_eq!(code, 0, "{stderr}");
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let peak = summary["peak_rss_bytes"]
        .as_u64()
        .expect("the summary has the peak RSS");
    let frame = out.to_str().unwrap().replace('#', "0");
    let (code, hash, e) = volbatch(&["pixel-hash", &frame]);
    assert_eq!(code, 0, "{e}");
    (hash.split_whitespace().next().unwrap().to_string(), peak)
}

/// Renders `source` plain and shaded in memory and under [`LIMIT`]: the same pixels, and
/// the paged peak RSS under the limit.
fn paged_as_in_memory(dir: &Path, source: &str) {
    for extra in ["", "[shading]\n"] {
        let scene = scene(dir, source, extra);
        let (memory, _) = render(&scene, &dir.join("m.#.exr"), &[]);
        let (paged, peak) = render(&scene, &dir.join("p.#.exr"), &["--memory-limit", LIMIT]);
        assert_eq!(paged, memory, "{source} {extra:?}");
        assert!(peak < LIMIT_BYTES, "{source} {extra:?}: peak RSS {peak}");
    }
}

#[test]
fn a_volume_twice_the_limit_renders_within_it_bit_identical_to_memory() {
    let dir = scratch("paged_twice_the_limit");
    write_vti_as(&dir.join("v.vti"), &volume(), "v", Compression::None).unwrap();
    let variants = [
        "",
        "interpolation = \"nearest\"\n",
        "interpolation = \"tricubic\"\n",
        "[shading]\n",
        "[[isosurface]]\nvalue = 0.7\ncolor = [1.0, 0.6, 0.2]\n[[slice]]\naxis = \"z\"\nfraction = 0.5\nopacity = 0.6\n",
        "model = \"single-scattering\"\n[[light]]\nkind = \"directional\"\ndirection = [-1.0, 1.0, -1.0]\n",
    ];
    for (n, extra) in variants.iter().enumerate() {
        let scene = scene(&dir, "v.vti", extra);
        let (memory, memory_peak) = render(&scene, &dir.join(format!("m{n}.#.exr")), &[]);
        let (paged, peak) = render(
            &scene,
            &dir.join(format!("p{n}.#.exr")),
            &["--memory-limit", LIMIT],
        );
        assert_eq!(
            paged, memory,
            "variant {n} ({extra:?}) differs from the render in memory"
        );
        assert!(
            peak < LIMIT_BYTES && memory_peak > 2 * LIMIT_BYTES,
            "variant {n}: peak RSS {peak} paged, {memory_peak} in memory, limit {LIMIT_BYTES}"
        );
        if n == 0 {
            let (one, _) = render(
                &scene,
                &dir.join("t1.#.exr"),
                &["--memory-limit", LIMIT, "--threads", "1"],
            );
            assert_eq!(one, paged, "one thread and two give other pixels");
        }
    }
}

#[test]
fn legacy_binary_files_are_read_by_bricks_too() {
    let dir = scratch("paged_legacy");
    let v = volume();
    let VoxelData::F32(values) = &v.data else {
        unreachable!()
    };
    let [nx, ny, nz] = v.geometry.dims;
    let mut file = format!(
        "# vtk DataFile Version 3.0\nblob\nBINARY\nDATASET STRUCTURED_POINTS\nDIMENSIONS {nx} {ny} {nz}\n\
         ORIGIN 0 0 0\nSPACING 0.4 0.4 0.4\nPOINT_DATA {}\nSCALARS v float 1\nLOOKUP_TABLE default\n",
        values.len()
    )
    .into_bytes();
    file.extend(values.iter().flat_map(|x| x.to_be_bytes()));
    std::fs::write(dir.join("v.vtk"), file).unwrap();
    let scene = scene(&dir, "v.vtk", "[shading]\n");
    let (memory, _) = render(&scene, &dir.join("m.#.exr"), &[]);
    let (paged, peak) = render(&scene, &dir.join("p.#.exr"), &["--memory-limit", LIMIT]);
    assert_eq!(paged, memory);
    assert!(peak < LIMIT_BYTES, "peak RSS {peak}");
}

#[test]
fn a_compressed_volume_is_read_by_bricks_too_and_others_say_how_to_store_them() {
    let dir = scratch("paged_compressed");
    // zlib blocks decoded once into a scratch file, then read by bricks.
    write_vti(&dir.join("v.vti"), &volume(), "v").unwrap();
    paged_as_in_memory(&dir, "v.vti");
    // With no room for the scratch file: decoded as the bricks need them, with a warning,
    // the same pixels.
    let plain = scene(&dir, "v.vti", "");
    let (s, o) = (plain.to_str().unwrap(), dir.join("d.#.exr"));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_volbatch"))
        .args(["render", s, "-o", o.to_str().unwrap(), "--progress", "none"])
        .args(["--no-manifest", "--memory-limit", LIMIT])
        .env("VOLBATCH_SCRATCH", dir.join("no such dir"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("no scratch file") && stderr.contains("VOLBATCH_SCRATCH"),
        "{stderr}"
    );
    let (code, hash, e) = volbatch(&["pixel-hash", &o.to_str().unwrap().replace('#', "0")]);
    assert_eq!(code, 0, "{e}");
    let (memory, _) = render(&plain, &dir.join("m.#.exr"), &[]);
    assert_eq!(hash.split_whitespace().next().unwrap(), memory);
    // Two components (one picked in memory) over the limit: the error says why and how.
    let n = 240usize.pow(3);
    let mut file =
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n\
         <ImageData WholeExtent=\"0 239 0 239 0 239\" Origin=\"0 0 0\" Spacing=\"1 1 1\">\n<Piece Extent=\"0 239 0 239 0 239\">\n\
         <PointData><DataArray type=\"Float32\" Name=\"uv\" NumberOfComponents=\"2\" format=\"appended\" offset=\"0\"/></PointData>\n\
         </Piece>\n</ImageData>\n<AppendedData encoding=\"raw\">\n_"
        .as_bytes()
        .to_vec();
    file.extend(((2 * n * 4) as u64).to_le_bytes());
    file.extend((0..2 * n).flat_map(|i| (i as f32).to_le_bytes()));
    file.extend(b"\n</AppendedData>\n</VTKFile>\n");
    std::fs::write(dir.join("uv.vti"), file).unwrap();
    let two = scene(&dir, "uv.vti", "");
    let s = two.to_str().unwrap();
    let (code, _, e) = volbatch(&["render", s, "--memory-limit", LIMIT, "--progress", "none"]);
    assert_ne!(code, 0);
    assert!(
        e.contains("uv.vti") && e.contains("2 components") && e.contains("volbatch convert"),
        "{e}"
    );
    // compat = "vtk" needs the volume in memory: refused, naming the limit.
    write_vti_as(&dir.join("v.vti"), &volume(), "v", Compression::None).unwrap();
    let compat = scene(&dir, "v.vti", "compat = \"vtk\"\n");
    let s = compat.to_str().unwrap();
    let (code, _, e) = volbatch(&["render", s, "--memory-limit", LIMIT, "--progress", "none"]);
    assert_ne!(code, 0);
    assert!(
        e.contains("compat = \"vtk\"") && e.contains("--memory-limit"),
        "{e}"
    );
}

/// Writes the points `e` (inclusive index extent) of `v`'s values as a raw `.vti` piece,
/// each value `ghost` more where it lies outside `own` (the piece's points no other piece
/// holds first), so that which piece's value wins an overlap shows in the frame.
fn piece(path: &Path, v: &Volume, e: [usize; 6], own: [usize; 6], ghost: f32) {
    let VoxelData::F32(values) = &v.data else {
        unreachable!()
    };
    let [nx, ny, _] = v.geometry.dims;
    let extent = e.map(|x| x.to_string()).join(" ");
    let mut file = format!(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n\
         <ImageData WholeExtent=\"{extent}\" Origin=\"0 0 0\" Spacing=\"0.4 0.4 0.4\">\n<Piece Extent=\"{extent}\">\n\
         <PointData Scalars=\"v\"><DataArray type=\"Float32\" Name=\"v\" format=\"appended\" offset=\"0\"/></PointData>\n\
         </Piece>\n</ImageData>\n<AppendedData encoding=\"raw\">\n_"
    )
    .into_bytes();
    let inside = |i: usize, a: usize| own[2 * a] <= i && i <= own[2 * a + 1];
    let mut bytes = Vec::new();
    for k in e[4]..=e[5] {
        for j in e[2]..=e[3] {
            for i in e[0]..=e[1] {
                let x = values[i + nx * (j + ny * k)];
                let g = if inside(i, 0) && inside(j, 1) && inside(k, 2) {
                    0.0
                } else {
                    ghost
                };
                bytes.extend((x + g).to_le_bytes());
            }
        }
    }
    file.extend((bytes.len() as u64).to_le_bytes());
    file.extend(bytes);
    file.extend(b"\n</AppendedData>\n</VTKFile>\n");
    std::fs::write(path, file).unwrap();
}

#[test]
fn pvti_pieces_are_read_by_bricks_as_one_volume_with_their_ghost_layers() {
    let dir = scratch("paged_pvti");
    let v = volume();
    // 2 x 2 pieces of the 320^3 grid, each with a ghost layer of one point where it meets
    // another (GhostLevel 1), whose values differ from the neighbour's own.
    let mut pieces = String::new();
    for (n, (x, y)) in [(0, 0), (1, 0), (0, 1), (1, 1)].into_iter().enumerate() {
        let span = |h: usize| if h == 0 { (0, 160) } else { (159, 319) };
        let own = |h: usize| if h == 0 { (0, 159) } else { (160, 319) };
        let ((x0, x1), (y0, y1)) = (span(x), span(y));
        let ((ox0, ox1), (oy0, oy1)) = (own(x), own(y));
        let name = format!("p{n}.vti");
        piece(
            &dir.join(&name),
            &v,
            [x0, x1, y0, y1, 0, 319],
            [ox0, ox1, oy0, oy1, 0, 319],
            0.25,
        );
        pieces += &format!("<Piece Extent=\"{x0} {x1} {y0} {y1} 0 319\" Source=\"{name}\"/>\n");
    }
    std::fs::write(
        dir.join("v.pvti"),
        format!(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"PImageData\" version=\"0.1\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n\
             <PImageData WholeExtent=\"0 319 0 319 0 319\" GhostLevel=\"1\" Origin=\"0 0 0\" Spacing=\"0.4 0.4 0.4\">\n\
             <PPointData Scalars=\"v\"><PDataArray type=\"Float32\" Name=\"v\"/></PPointData>\n{pieces}</PImageData>\n</VTKFile>\n"
        ),
    )
    .unwrap();
    paged_as_in_memory(&dir, "v.pvti");
}
