//! The AVX2 kernel (src/lanes.rs) against the scalar path: a grid of f32 or 8- or 16-bit
//! integers and the same values stored as f64 (which only the scalar path samples; each
//! voxel converts to the same f32) render bit-identical frames, unshaded and shaded (both
//! models, one and two sides, headlights, point and directional lights, turned grids), with skipping,
//! early termination, clip planes, isosurfaces, out-of-range values and vertical steps of
//! the transfer function.

use crate::common::{plan, render};
use glam::{DMat3, DVec3};
use volbatch::plan::Plan;
use volbatch::volume::VolumeSource;
use volbatch::volume::{Volume, VoxelData};

/// A Marschner-Lobb field on a 40^3 f32 grid, 48x40 pixels in perspective; `extra` adds
/// keys ([render] keys go last).
fn scene(transfer: &str, extra: &str) -> String {
    format!(
        r#"
[output]
path = "target/test-scratch/lanes.exr"
width = 48
height = 40
[camera]
position = [2.4, 1.8, 3.4]
focal_point = [0.0, 0.0, 0.0]
up = [0.0, 1.0, 0.0]
fov = 34.0
[volume.marschner-lobb]
[volume.grid]
dimensions = [40, 40, 40]
[transfer]
{transfer}
{extra}
"#
    )
}

/// `p`'s grid.
fn grid(p: &Plan) -> &Volume {
    match &p.volume {
        VolumeSource::Grid(v) => v,
        _ => panic!("the scene is sampled on a grid"),
    }
}

/// `p` with its grid's values stored as f64.
fn as_f64(p: &Plan) -> Plan {
    let v = grid(p);
    let wide = (0..v.data.len()).map(|i| v.data.get_f64(i)).collect();
    Plan {
        volume: VolumeSource::Grid(Volume::new(v.geometry.clone(), VoxelData::F64(wide)).unwrap()),
        ..p.clone()
    }
}

/// `p` with its grid turned and stretched (a direction matrix and unequal spacings, so the
/// gradient's map to world space mixes the axes), still centred on the origin.
fn turned(p: &Plan) -> Plan {
    let v = grid(p);
    let mut geometry = v.geometry.clone();
    geometry.direction = DMat3::from_euler(glam::EulerRot::XYZ, 0.4, -0.7, 0.25);
    geometry.spacing = DVec3::new(0.05, 0.042, 0.057);
    let half = geometry.spacing * (DVec3::from(geometry.dims.map(|n| n as f64)) - 1.0) / 2.0;
    geometry.origin = -(geometry.direction * half);
    Plan {
        volume: VolumeSource::Grid(Volume::new(geometry, v.data.clone()).unwrap()),
        ..p.clone()
    }
}

/// Stores quantised values in an integer voxel type.
type Wrap = fn(Vec<f64>) -> VoxelData;

/// `p` (values in [0, 1]) with its values quantised to `round(100 v) + shift` in the integer
/// type `wrap` stores, and its transfer function moved along.
fn quantised(p: &Plan, shift: f64, wrap: Wrap) -> Plan {
    let v = grid(p);
    let q = (0..v.data.len())
        .map(|i| (100.0 * v.data.get_f64(i)).round() + shift)
        .collect();
    let mut q = Plan {
        volume: VolumeSource::Grid(Volume::new(v.geometry.clone(), wrap(q)).unwrap()),
        ..p.clone()
    };
    q.animation.transfer = p.animation.transfer.remapped(100.0, shift);
    q
}

/// The frame's channels as bits.
fn bits(f: &volbatch::render::film::Film) -> Vec<u32> {
    f.pixels
        .iter()
        .flat_map(|x| x.rgba.into_iter().chain([x.depth]))
        .map(f32::to_bits)
        .collect()
}

/// `p`'s frame and its f64 copy's are the same bits, and show matter.
fn same_as_scalar(name: &str, p: &Plan) {
    let (vector, scalar) = (render(p, 0), render(&as_f64(p), 0));
    assert_eq!(bits(&vector), bits(&scalar), "{name}: the frames differ");
    // Not a blank frame: the case composites matter.
    let lit = vector.pixels.iter().filter(|x| x.rgba[3] > 0.01).count();
    assert!(lit > 100, "{name}: only {lit} pixels show matter");
}

/// Phong shading on one side with a fractional power (`powf`), a point light (its direction
/// and half vector change along the ray) and a directional light.
const PHONG: &str = "[shading]\nmodel = \"phong\"\ntwo_sided = false\nspecular_power = 12.5\n\
                     [[light]]\nkind = \"point\"\nposition = [1.5, 2.0, 2.5]\n\
                     [[light]]\nkind = \"directional\"\ndirection = [-1.0, 1.0, -1.0]";

#[test]
fn lane_grids_render_the_scalar_paths_bits() {
    if !volbatch::simd::vector_tests_run("lane_grids_render_the_scalar_paths_bits") {
        return;
    }
    let dense = "color = [[0.0, 0.1, 0.2, 0.8], [0.5, 0.9, 0.6, 0.2], [1.0, 1.0, 1.0, 0.9]]\n\
                 opacity = [[0.0, 0.01], [0.5, 0.03], [1.0, 0.08]]\nunit_distance = 0.02";
    // Visible only in [0.55, 0.8], with a vertical step at 0.7 (exact bins) and node values
    // inside the data range (values below the first node classify outside the table).
    let sparse = "color = [[0.55, 1.0, 0.5, 0.1], [0.8, 0.2, 0.4, 1.0]]\n\
                  opacity = [[0.55, 0.0], [0.6, 0.4], [0.7, 0.4], [0.7, 0.9], [0.8, 0.0]]\n\
                  unit_distance = 0.05";
    // Transparent up to 0.45, with colour nodes there (exact bins the kernel takes as empty).
    let zeros = "color = [[0.0, 0.1, 0.2, 0.8], [0.2, 0.9, 0.6, 0.2], [0.3, 0.2, 0.9, 0.2], \
                 [1.0, 1.0, 1.0, 0.9]]\n\
                 opacity = [[0.0, 0.0], [0.45, 0.0], [0.7, 0.6], [1.0, 0.1]]\nunit_distance = 0.05";
    let cases = [
        ("transparent nodes", scene(zeros, "[render]\nstep = 0.5")),
        (
            "shaded, headlight",
            scene(dense, "[shading]\n[render]\nstep = 0.5"),
        ),
        (
            "shaded, transparent nodes, no early termination",
            scene(
                zeros,
                "[shading]\nspecular = 0.5\n[render]\nstep = 0.6\nearly_termination = 0.0",
            ),
        ),
        (
            "sparse, shaded by phong, one side, point and directional lights",
            scene(sparse, &format!("{PHONG}\n[render]\nstep = 0.5")),
        ),
        ("dense", scene(dense, "[render]\nstep = 0.5")),
        (
            "dense, no early termination",
            scene(dense, "[render]\nstep = 0.7\nearly_termination = 0.0"),
        ),
        ("sparse, skipping", scene(sparse, "[render]\nstep = 0.5")),
        (
            "sparse, riemann",
            scene(sparse, "[render]\nstep = 0.9\nintegrator = \"riemann\""),
        ),
        (
            "clip plane and isosurface",
            scene(
                dense,
                "[[clip_plane]]\norigin = [0.0, 0.0, 0.1]\nnormal = [0.3, 0.0, 1.0]\n\
                 [[isosurface]]\nvalue = 0.6\ncolor = [0.9, 0.7, 0.4]\nopacity = 0.5\n\
                 [render]\nstep = 0.5",
            ),
        ),
        (
            "shaded, turned and stretched grid",
            scene(dense, &format!("{PHONG}\n[render]\nstep = 0.5")),
        ),
        (
            "shaded, clip plane and isosurface",
            scene(
                dense,
                &format!(
                    "{PHONG}\n[[clip_plane]]\norigin = [0.0, 0.0, 0.1]\nnormal = [0.3, 0.0, 1.0]\n\
                     [[isosurface]]\nvalue = 0.6\ncolor = [0.9, 0.7, 0.4]\nopacity = 0.5\n\
                     [render]\nstep = 0.5"
                ),
            ),
        ),
    ];
    for (name, text) in cases {
        let p = match name.contains("turned") {
            true => turned(&plan(&text)),
            false => plan(&text),
        };
        same_as_scalar(name, &p);
        if name.starts_with("sparse, s") {
            let ints: [(&str, f64, Wrap); 4] = [
                ("u8", 0.0, |q| {
                    VoxelData::U8(q.into_iter().map(|x| x as u8).collect())
                }),
                ("i8", -50.0, |q| {
                    VoxelData::I8(q.into_iter().map(|x| x as i8).collect())
                }),
                ("u16", 1000.0, |q| {
                    VoxelData::U16(q.into_iter().map(|x| x as u16).collect())
                }),
                ("i16", -20000.0, |q| {
                    VoxelData::I16(q.into_iter().map(|x| x as i16).collect())
                }),
            ];
            for (ty, shift, wrap) in ints {
                same_as_scalar(&format!("{name}, {ty}"), &quantised(&p, shift, wrap));
            }
        }
    }
}
