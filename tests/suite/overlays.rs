//! Scalar clipping, clip planes, slices and isosurfaces against closed forms, and their
//! compositing in depth order.

use crate::common::{plan, render};

/// An orthographic camera looking down -z at [-1, 1]^3, `w` x 1 pixels across x in
/// [-0.5, 0.5]; `body` supplies volume, transfer and overlays.
fn scene(w: u32, step: f64, body: &str) -> String {
    format!(
        r#"
[output]
path = "target/test-scratch/overlay.exr"
width = {w}
height = 1
[camera]
projection = "orthographic"
position = [0.0, 0.0, 5.0]
parallel_scale = {ps}
[render]
step = {step}
early_termination = 0.0
{body}
"#,
        ps = 0.5 / w as f64
    )
}

/// The x coordinate of pixel `i` of `w`.
fn px(i: usize, w: usize) -> f64 {
    (2.0 * (i as f64 + 0.5) / w as f64 - 1.0) * 0.5
}

#[test]
fn isosurface_of_a_sphere_hits_the_analytic_radius_at_any_step() {
    let body = r#"
[volume]
evaluate = "analytic"
[volume.sphere]
radius = 0.8
[volume.grid]
dimensions = [65, 65, 65]
[transfer]
color = [[0.0, 1.0, 1.0, 1.0]]
extinction = [[0.0, 0.0]]
[[isosurface]]
value = 0.0
"#;
    let voxel = 2.0 / 64.0;
    for step in [0.25, 0.5, 1.0, 2.0, 4.0] {
        let film = render(&plan(&scene(7, step, body)), 0);
        for (i, p) in film.pixels.iter().enumerate() {
            let x = px(i, 7);
            let z = (0.64 - x * x).sqrt();
            let err = (p.depth as f64 - (5.0 - z)).abs() / voxel;
            assert!(
                err < 1e-4,
                "step {step}, pixel {i}: depth {} want {} ({err} voxel)",
                p.depth,
                5.0 - z
            );
            assert_eq!(p.rgba[3], 1.0);
        }
    }
}

/// A grid whose only non-zero voxel is `spike`: its isosurfaces are tiny closed shells.
fn spike_vti(dir: &std::path::Path) -> std::path::PathBuf {
    use glam::DVec3;
    use volbatch::volume::{Geometry, Volume, VoxelData};
    let dims = [9, 9, 9];
    let mut v = vec![0.0f32; 729];
    v[4 + 9 * (4 + 9 * 4)] = 1.0;
    let vol = Volume::new(
        Geometry::new(dims, DVec3::splat(-1.0), DVec3::splat(0.25)),
        VoxelData::F32(v),
    )
    .unwrap();
    let path = dir.join("spike.vti");
    volbatch::volume::vtk::write_vti(&path, &vol, "s").unwrap();
    path
}

#[test]
fn thin_features_are_never_missed_at_large_steps() {
    let dir = crate::common::scratch("overlay-spike");
    let path = spike_vti(&dir);
    let body = format!(
        "[volume]\nsource = \"{}\"\n[transfer]\ncolor = [[0.0, 1.0, 1.0, 1.0]]\nextinction = [[0.0, 0.0]]\n[[isosurface]]\nvalue = 0.9\n",
        path.display()
    );
    // The 0.9 shell around the spike at the centre spans 0.1 voxel = 0.025 world units.
    let text = scene(1, 100.0, &body).replace("parallel_scale = 0.5", "parallel_scale = 0.005");
    let film = render(&plan(&text), 0);
    let p = film.pixels[0];
    assert_eq!(p.rgba[3], 1.0, "the ray through the spike missed it");
    // Along the centre ray the field is 1 - 4|z| near the spike: the hit is at z = 0.025.
    assert!(
        (p.depth as f64 - (5.0 - 0.025)).abs() < 1e-6,
        "depth {}",
        p.depth
    );
}

#[test]
fn a_slice_of_a_linear_ramp_reproduces_the_colormap_exactly() {
    let body = r#"
[volume.ramp]
gradient = [0.5, 0.0, 0.0]
offset = 0.5
[volume.grid]
dimensions = [17, 17, 17]
[transfer]
color = [[0.0, 1.0, 1.0, 1.0]]
extinction = [[0.0, 0.0]]
[[slice]]
axis = "z"
position = 0.1
colormap = "viridis"
range = [0.0, 1.0]
"#;
    let film = render(&plan(&scene(9, 0.5, body)), 0);
    let cmap = volbatch::render::overlay::Colormap::named("viridis").unwrap();
    for (i, p) in film.pixels.iter().enumerate() {
        let v = 0.5 + 0.5 * px(i, 9);
        let want = cmap.eval(v as f32);
        for k in 0..3 {
            assert!(
                (p.rgba[k] - want[k]).abs() < 1e-6,
                "pixel {i}: {:?} want {want}",
                p.rgba
            );
        }
        assert_eq!(p.depth, 4.9);
    }
}

fn homogeneous_box(extra: &str) -> String {
    format!("[volume.box]\n[volume.grid]\ndimensions = [5, 5, 5]\n[transfer]\ncolor = [[0.0, 1.0, 1.0, 1.0]]\nextinction = [[0.0, 1.5]]\n{extra}")
}

#[test]
fn a_clip_plane_through_a_homogeneous_box_halves_its_optical_depth() {
    for step in [0.3, 1.0, 3.7] {
        for normal in ["[0.0, 0.0, 1.0]", "[0.0, 0.0, -1.0]"] {
            let body = homogeneous_box(&format!(
                "[[clip_plane]]\norigin = [0.0, 0.0, 0.0]\nnormal = {normal}"
            ));
            let film = render(&plan(&scene(3, step, &body)), 0);
            let want = 1.0 - (-1.5f64 * 1.0).exp();
            for p in &film.pixels {
                assert!(
                    (p.rgba[3] as f64 - want).abs() < 1e-6,
                    "step {step} normal {normal}: {}",
                    p.rgba[3]
                );
            }
        }
    }
    // An oblique plane through the centre: the ray x = const keeps z >= -x.
    let body =
        homogeneous_box("[[clip_plane]]\norigin = [0.0, 0.0, 0.0]\nnormal = [1.0, 0.0, 1.0]");
    let film = render(&plan(&scene(5, 0.7, &body)), 0);
    for (i, p) in film.pixels.iter().enumerate() {
        let length = 1.0 - (-px(i, 5));
        let want = 1.0 - (-1.5 * length).exp();
        assert!(
            (p.rgba[3] as f64 - want).abs() < 1e-6,
            "pixel {i}: {} want {want}",
            p.rgba[3]
        );
    }
}

#[test]
fn scalar_clipping_of_a_ramp_removes_exactly_the_clipped_interval() {
    // v = z on [-1, 1]; emission only, so the pixel is c * sigma * (kept length).
    for step in [0.37, 1.0, 5.0] {
        let body = r#"
[volume.ramp]
gradient = [0.0, 0.0, 1.0]
[volume.grid]
dimensions = [9, 9, 9]
[transfer]
color = [[0.0, 1.0, 1.0, 1.0]]
extinction = [[0.0, 0.5]]
[scalar_clip]
ranges = [[-0.5, 0.25], [0.6, 0.7]]
"#;
        let text = scene(1, step, body).replace(
            "early_termination = 0.0",
            "early_termination = 0.0\nmodel = \"emission\"",
        );
        let film = render(&plan(&text), 0);
        let want = 0.5 * (0.75 + 0.1);
        assert!(
            (film.pixels[0].rgba[0] as f64 - want).abs() < 1e-6,
            "step {step}: {} want {want}",
            film.pixels[0].rgba[0]
        );
    }
}

#[test]
fn isosurface_in_front_of_slice_in_front_of_volume_composite_in_depth_order() {
    // v = z. Volume: extinction 2 where v < 0 (behind the slice at z = 0); slice gray at
    // v = 0 over range [-1, 1] (0.5), opacity 0.5; isosurface v = 0.5 (z = 0.5) white at
    // opacity 0.25, lit head-on with diffuse 1 only.
    let body = r#"
[volume.ramp]
gradient = [0.0, 0.0, 1.0]
[volume.grid]
dimensions = [9, 9, 9]
[transfer]
color = [[0.0, 0.2, 0.4, 0.6]]
extinction = [[-0.01, 2.0], [0.0, 0.0]]
[[slice]]
axis = "z"
position = 0.0
colormap = "gray"
range = [-1.0, 1.0]
opacity = 0.5
[[isosurface]]
value = 0.5
opacity = 0.25
[shading]
ambient = 0.0
diffuse = 1.0
specular = 0.0
"#;
    for order in ["front-to-back", "back-to-front"] {
        let text = scene(1, 0.25, body).replace(
            "early_termination = 0.0",
            &format!("early_termination = 0.0\norder = \"{order}\""),
        );
        let p = render(&plan(&text), 0).pixels[0];
        let gray = volbatch::render::overlay::Colormap::named("gray")
            .unwrap()
            .eval(0.5)
            .x as f64;
        // Behind the slice: v in [-1, -0.01) has extinction 2 ramping to 0 at v = 0; its
        // optical depth is 2 * 0.99 + 2 * 0.01 / 2.
        let tau: f64 = 2.0 * 0.99 + 0.01;
        let volume: Vec<f64> = [0.2, 0.4, 0.6]
            .iter()
            .map(|c| c * (1.0 - (-tau).exp()))
            .collect();
        for (k, v) in volume.iter().enumerate() {
            let want = 0.25 * 1.0 + 0.75 * (0.5 * gray + 0.5 * v);
            assert!(
                (p.rgba[k] as f64 - want).abs() < 2e-3,
                "{order} channel {k}: {} want {want}",
                p.rgba[k]
            );
        }
        assert!((p.depth as f64 - 4.5).abs() < 1e-6, "depth {}", p.depth);
    }
}

#[test]
fn empty_space_skipping_changes_no_pixel() {
    let text =
        std::fs::read_to_string(crate::common::repo().join("scenes/quickstart.toml")).unwrap();
    let small = text
        .replace("width = 256", "width = 48")
        .replace("height = 256", "height = 40");
    let variants = [
        small.clone(),
        small.replace("[render]", "[scalar_clip]\nranges = [[0.3, 0.52]]\nsoft = 0.02\n[render]\ninterpolation = \"tricubic\""),
        small.replace("[render]", "[[isosurface]]\nvalue = 0.7\nopacity = 0.5\n[render]\ninterpolation = \"nearest\""),
    ];
    // Each variant on its dense grid, and the first also as a sparse brick volume (whose
    // macrocells are its bricks).
    let sparse = |mut p: volbatch::plan::Plan| {
        let volbatch::volume::VolumeSource::Grid(v) = &p.volume else {
            panic!("the quickstart field is sampled on a grid")
        };
        p.volume = volbatch::volume::VolumeSource::Sparse(
            volbatch::volume::sparse::SparseVolume::from_volume(v, 0.0).unwrap(),
        );
        p
    };
    let cases = variants
        .iter()
        .map(|t| (t, false))
        .chain([(&variants[0], true)]);
    for (i, (text, as_sparse)) in cases.enumerate() {
        let make = |skip: &str| {
            let p = plan(&text.replace("[render]", &format!("[render]\nskip_empty = {skip}")));
            if as_sparse {
                sparse(p)
            } else {
                p
            }
        };
        let (with_plan, without_plan) = (make("true"), make("false"));
        // Skipping has something to skip: some macrocells are invisible.
        let visible =
            volbatch::transfer::VisibleRanges::of(&with_plan.animation.transfer, None).unwrap();
        let cells = volbatch::render::skip::VisibleCellsCache::default().visible(
            with_plan.volume.macrocells().unwrap(),
            &visible,
            false,
        );
        assert!(
            !cells.all_visible(),
            "variant {i}: every macrocell is visible"
        );
        let with = render(&with_plan, 2);
        let without = render(&without_plan, 2);
        assert!(
            with.pixels.iter().any(|p| p.rgba[3] > 0.05),
            "variant {i} shows nothing"
        );
        let same = with.pixels.iter().zip(&without.pixels).all(|(a, b)| {
            a.rgba.map(f32::to_bits) == b.rgba.map(f32::to_bits)
                && a.depth.to_bits() == b.depth.to_bits()
        });
        assert!(same, "variant {i}: skipping changed pixels");
    }
}
