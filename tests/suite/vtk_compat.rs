//! `compat = "vtk"` (src/vtkcompat.rs): planner errors for what it cannot mimic, the sample
//! lattice anchored at the near plane, the missing rim, VTK's discrete sum on a
//! homogeneous box, early termination, and bit-identical frames for any thread count.
//! The comparison with VTK's own images is tests/suite/vtk_reference.rs.

use crate::common::{plan, plan_error, render};
use volbatch::render::film::Film;

/// A constant box spanning [-1, 1]^3 (9^3 points), seen orthographically along -z from
/// z = 5; `near` is the near clipping distance.
fn box_scene(near: f64, opacity: f64, extra: &str) -> String {
    format!(
        r#"
[output]
path = "target/test-scratch/vtk_compat.exr"
width = 32
height = 32
[camera]
projection = "orthographic"
position = [0.0, 0.0, 5.0]
parallel_scale = 2.0645161290322580
clipping_range = [{near}, 20.0]
[volume.box]
value = 1.0
[volume.grid]
dimensions = [9, 9, 9]
[transfer]
color = [[0.0, 1.0, 0.5, 0.25]]
opacity = [[0.0, {opacity}]]
unit_distance = 0.1
[render]
step = 0.1
step_unit = "world"
compat = "vtk"
{extra}
"#
    )
}

fn gauss_scene(near: f64, extra: &str) -> String {
    format!(
        r#"
[output]
path = "target/test-scratch/vtk_compat.exr"
width = 48
height = 40
[camera]
projection = "orthographic"
position = [2.0, 1.5, 3.5]
parallel_scale = 1.1
clipping_range = [{near}, 9.0]
[volume.gaussian]
center = [0.1, 0.0, -0.1]
sigma = 0.4
[volume.grid]
dimensions = [24, 24, 24]
[transfer]
color = [[0.0, 0.1, 0.2, 0.9], [0.5, 1.0, 0.6, 0.1], [1.0, 1.0, 1.0, 1.0]]
opacity = [[0.0, 0.0], [0.3, 0.05], [1.0, 0.4]]
unit_distance = 0.1
[render]
step = 0.5
compat = "vtk"
{extra}
"#
    )
}

fn max_diff(a: &Film, b: &Film) -> f32 {
    a.pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| (0..4).map(move |c| (p.rgba[c] - q.rgba[c]).abs()))
        .fold(0.0, f32::max)
}

#[test]
fn compat_needs_the_clipping_range() {
    let text = box_scene(3.0, 0.05, "").replace("clipping_range = [3, 20.0]\n", "");
    assert!(!text.contains("clipping_range"));
    let e = plan_error(&text);
    assert!(e.contains("clipping_range") && e.contains("near"), "{e}");
}

#[test]
fn what_compat_cannot_mimic_is_a_planner_error() {
    for (extra, key) in [
        ("blend = \"average\"", "average"),
        ("interpolation = \"tricubic\"", "tricubic"),
        ("order = \"back-to-front\"", "render.order"),
        ("model = \"emission\"", "render.model"),
    ] {
        let e = plan_error(&box_scene(3.0, 0.05, extra));
        assert!(e.contains(key) && e.contains("compat"), "{extra}: {e}");
    }
    let ext =
        box_scene(3.0, 0.05, "").replace("opacity = [[0.0, 0.05]]", "extinction = [[0.0, 0.5]]");
    assert!(plan_error(&ext).contains("transfer.extinction"));
    let analytic = box_scene(3.0, 0.05, "").replace(
        "[volume.grid]",
        "[volume]\nevaluate = \"analytic\"\n[volume.grid]",
    );
    assert!(plan_error(&analytic).contains("analytic"));
}

/// The centre pixel sees 2 world units of the box; samples at k * 0.1 from the near plane.
#[test]
fn homogeneous_box_is_vtks_discrete_sum() {
    // Near plane at z = 5 - 3.03 = 1.97: the box (z in [-1, 1]) is at 0.97 .. 2.97 from it,
    // samples k = 10 ..= 29: n = 20, each a' = 0.05 (step = unit distance: no correction).
    let film = render(&plan(&box_scene(3.03, 0.05, "")), 0);
    let p = film.pixel(16, 16).rgba;
    let want = 1.0 - 0.95f64.powi(20);
    assert!(
        (p[3] as f64 - want).abs() < 1e-3,
        "alpha {} vs 1 - 0.95^20 = {want}",
        p[3]
    );
    // Premultiplied colour (1, 0.5, 0.25) * alpha, over a black background.
    assert!(
        (p[0] as f64 - want).abs() < 2e-3 && (p[1] as f64 - 0.5 * want).abs() < 2e-3,
        "{p:?}"
    );
    // Halving the unit distance doubles the optical depth: a' = 1 - 0.95^2 per sample.
    let thick = render(
        &plan(&box_scene(3.03, 0.05, "").replace("unit_distance = 0.1", "unit_distance = 0.05")),
        0,
    );
    let want2 = 1.0 - 0.95f64.powi(40);
    assert!((thick.pixel(16, 16).rgba[3] as f64 - want2).abs() < 2e-3);
}

#[test]
fn early_termination_below_0xff_of_0x7fff() {
    // a' = 0.3 per sample: VTK stops once the remaining transmittance < 255/32767, after
    // 14 samples, not 20.
    let film = render(&plan(&box_scene(3.03, 0.3, "")), 0);
    let a = film.pixel(16, 16).rgba[3] as f64;
    let remaining = 1.0 - a;
    assert!(
        remaining < 255.0 / 32767.0 && remaining > 0.5 * 0.7f64.powi(14),
        "alpha {a}"
    );
    assert!(a < 1.0 - 0.7f64.powi(20));
}

#[test]
fn rim_pixels_inside_the_silhouette_are_not_cast() {
    // The box spans pixels 8.25 .. 23.75 in x and y (7.75 px per world unit).
    let film = render(&plan(&box_scene(3.03, 0.05, "")), 0);
    let a = |x: u32| film.pixel(x, 16).rgba[3];
    assert_eq!(a(8), 0.0, "left rim");
    assert_eq!(a(23), 0.0, "right rim");
    assert!(a(9) > 0.5 && a(22) > 0.5);
    // The default mode casts them.
    let default = render(
        &plan(&box_scene(3.03, 0.05, "").replace("compat = \"vtk\"", "")),
        0,
    );
    assert!(default.pixel(8, 16).rgba[3] > 0.5 && default.pixel(23, 16).rgba[3] > 0.5);
}

#[test]
fn samples_are_anchored_at_the_near_plane() {
    let base = render(&plan(&gauss_scene(2.0, "")), 0);
    let half = render(&plan(&gauss_scene(2.0 + 0.5 * 2.0 / 23.0 * 0.5, "")), 0);
    let whole = render(&plan(&gauss_scene(2.0 + 0.5 * 2.0 / 23.0, "")), 0);
    let (d_half, d_whole) = (max_diff(&base, &half), max_diff(&base, &whole));
    assert!(
        d_half > 1e-3,
        "half a step moves the samples: {d_half} (whole step {d_whole})"
    );
    // A whole step keeps the lattice (up to the float rounding of the positions).
    assert!(
        d_whole < 2e-3 && d_whole * 5.0 < d_half,
        "whole step {d_whole} vs half {d_half}"
    );
}

#[test]
fn frames_are_bit_identical_for_any_thread_count() {
    let shaded = gauss_scene(2.0, "").replace("[render]", "[shading]\n[render]");
    for text in [
        shaded,
        gauss_scene(2.0, "interpolation = \"nearest\""),
        gauss_scene(2.0, "blend = \"maximum\""),
    ] {
        let p = plan(&text);
        let run = |n: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
                .install(|| render(&p, 0))
        };
        let one = run(1);
        assert!(one.pixels.iter().any(|p| p.rgba[3] > 0.0));
        assert_eq!(one, run(3));
        assert_eq!(one, run(7));
    }
}
