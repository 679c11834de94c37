//! The optical models, blend modes, compositing orders and shading against closed forms.

use crate::common::{plan, render};
use volbatch::render::film::Film;

/// A homogeneous box spanning [-1, 1]^3 seen orthographically along -z; `extra` is
/// appended (more [render] keys, lights, scattering ...).
fn slab(sigma: f64, render_keys: &str, extra: &str) -> String {
    format!(
        r#"
[output]
path = "target/test-scratch/slab.exr"
width = 6
height = 4
[camera]
projection = "orthographic"
position = [0.0, 0.0, 5.0]
parallel_scale = 0.5
[volume.box]
[volume.grid]
dimensions = [5, 5, 5]
[transfer]
color = [[0.0, 0.8, 0.6, 0.4]]
extinction = [[0.0, {sigma}]]
[render]
early_termination = 0.0
background = [0.2, 0.3, 0.5]
{render_keys}
{extra}
"#
    )
}

fn assert_all(film: &Film, want: [f64; 4], tol: f64, what: &str) {
    for p in &film.pixels {
        for (k, &w) in want.iter().enumerate() {
            let err = (p.rgba[k] as f64 - w).abs();
            assert!(
                err <= tol * w.abs().max(1e-3),
                "{what}: channel {k} = {} want {}",
                p.rgba[k],
                w
            );
        }
    }
}

#[test]
fn absorption_only_sees_the_background_through_beer_lambert() {
    for step in ["step = 0.3", "step = 2.5", "step = 50.0"] {
        let film = render(
            &plan(&slab(0.9, &format!("model = \"absorption\"\n{step}"), "")),
            0,
        );
        let t = (-0.9f64 * 2.0).exp();
        assert_all(&film, [0.2 * t, 0.3 * t, 0.5 * t, 1.0 - t], 1e-6, step);
    }
}

#[test]
fn emission_only_adds_the_integral_of_the_source() {
    for step in ["step = 0.3", "step = 50.0"] {
        let film = render(
            &plan(&slab(0.7, &format!("model = \"emission\"\n{step}"), "")),
            0,
        );
        let l = 2.0 * 0.7;
        assert_all(
            &film,
            [0.2 + 0.8 * l, 0.3 + 0.6 * l, 0.5 + 0.4 * l, 0.0],
            1e-6,
            step,
        );
        // The additive blend is the same integral.
        let additive = render(
            &plan(&slab(0.7, &format!("blend = \"additive\"\n{step}"), "")),
            0,
        );
        assert_eq!(additive, film);
    }
}

/// A directional light shining straight down -z onto the slab, seen from +z: light and
/// view paths inside the slab have the same length s, so (isotropic phase p = 1/4pi,
/// albedo w, colour c, irradiance E) the single-scattered radiance is
/// `w c p E (1 - exp(-2 sigma L)) / 2` with shadows and `w c p E (1 - exp(-sigma L))` without.
#[test]
fn single_scattering_slab_matches_its_closed_form() {
    let (sigma, length, albedo, e) = (1.1f64, 2.0f64, 0.8f64, 3.0f64);
    let p = 1.0 / (4.0 * std::f64::consts::PI);
    let light = format!(
        "[[light]]\nkind = \"directional\"\ndirection = [0.0, 0.0, -1.0]\nintensity = {e}\n\
         [scattering]\nalbedo = {albedo}\n"
    );
    let t = (-sigma * length).exp();
    let cases = [
        (
            "shadows = true\nshadow_method = \"rays\"",
            (1.0 - (-2.0 * sigma * length).exp()) / 2.0,
            2e-4,
        ),
        (
            "shadows = true\nshadow_method = \"volume\"",
            (1.0 - (-2.0 * sigma * length).exp()) / 2.0,
            5e-3,
        ),
        ("shadows = false", 1.0 - t, 1e-5),
    ];
    for (shadow_keys, factor, tol) in cases {
        let text = slab(
            sigma,
            "model = \"single-scattering\"\nstep = 0.02",
            &format!("{light}{shadow_keys}"),
        );
        let film = render(&plan(&text), 0);
        let c = [0.8, 0.6, 0.4];
        let want: Vec<f64> = (0..3)
            .map(|k| albedo * c[k] * p * e * factor + [0.2, 0.3, 0.5][k] * t)
            .collect();
        assert_all(
            &film,
            [want[0], want[1], want[2], 1.0 - t],
            tol,
            shadow_keys,
        );
    }
}

/// An analytic Gaussian of width 0.3 seen orthographically; with colour = value and
/// opacity 1 per unit distance the projection blends show the value itself.
fn gaussian(render_keys: &str) -> String {
    format!(
        r#"
[output]
path = "target/test-scratch/g.exr"
width = 3
height = 1
[camera]
projection = "orthographic"
position = [0.0, 0.0, 4.0]
parallel_scale = 0.1
[volume]
evaluate = "analytic"
[volume.gaussian]
sigma = 0.3
[volume.grid]
dimensions = [41, 41, 41]
[transfer]
color = [[0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0]]
opacity = [[0.0, 1.0]]
[render]
step = 0.05
{render_keys}
"#
    )
}

#[test]
fn mip_of_a_gaussian_is_its_peak_and_minip_its_tail() {
    let film = render(&plan(&gaussian("blend = \"maximum\"")), 0);
    // Rays at x = -0.2, 0, 0.2: the maximum along z is exp(-x^2 / (2 * 0.09)).
    for (i, x) in [-0.2f64, 0.0, 0.2].iter().enumerate() {
        let want = (-x * x / 0.18).exp();
        let got = film.pixels[i].rgba[0] as f64;
        assert!((got - want).abs() < 2e-5, "pixel {i}: {got} want {want}");
        assert_eq!(film.pixels[i].rgba[3], 1.0);
    }
    let min = render(&plan(&gaussian("blend = \"minimum\"")), 0);
    // The outermost sample on the centre ray: the middle of the first segment, half a
    // step (0.05 voxel of 0.05) inside z = 1.
    let z = 1.0 - 0.5 * 0.05 * 0.05;
    let want = (-z * z / 0.18f64).exp();
    assert!(
        (min.pixels[1].rgba[0] as f64 - want).abs() < 1e-6,
        "{}",
        min.pixels[1].rgba[0]
    );
}

#[test]
fn average_of_a_gaussian_is_its_line_integral_over_the_length() {
    let film = render(&plan(&gaussian("blend = \"average\"")), 0);
    let s = 0.3f64;
    let integral =
        s * (2.0 * std::f64::consts::PI).sqrt() * libm::erf(1.0 / (s * std::f64::consts::SQRT_2));
    let want = integral / 2.0;
    assert!(
        (film.pixels[1].rgba[0] as f64 - want).abs() < 1e-4,
        "{} want {want}",
        film.pixels[1].rgba[0]
    );
}

#[test]
fn back_to_front_equals_front_to_back_without_early_termination() {
    let text =
        std::fs::read_to_string(crate::common::repo().join("scenes/quickstart.toml")).unwrap();
    let small = text
        .replace("width = 256", "width = 40")
        .replace("height = 256", "height = 30");
    let f2b = render(
        &plan(&small.replace("step = 0.5", "step = 0.5\nearly_termination = 0.0")),
        1,
    );
    let b2f = render(
        &plan(&small.replace(
            "step = 0.5",
            "step = 0.5\nearly_termination = 0.0\norder = \"back-to-front\"",
        )),
        1,
    );
    let mut worst = 0.0f32;
    for (a, b) in f2b.pixels.iter().zip(&b2f.pixels) {
        for k in 0..4 {
            worst = worst.max((a.rgba[k] - b.rgba[k]).abs());
        }
    }
    assert!(f2b.pixels.iter().any(|p| p.rgba[3] > 0.2));
    assert!(worst < 1e-6, "F2B and B2F differ by {worst}");
}

/// An opaque analytic sphere (signed distance, positive inside) lit by the headlight,
/// seen orthographically: the first sample inside is fully opaque, so each pixel is
/// the Phong formula at that sample's normal.
#[test]
fn shading_of_a_sphere_matches_phong_at_centre_and_silhouette() {
    let text = r#"
[output]
path = "target/test-scratch/sphere.exr"
width = 41
height = 41
[camera]
projection = "orthographic"
position = [0.0, 0.0, 5.0]
parallel_scale = 1.0
[volume]
evaluate = "analytic"
[volume.sphere]
radius = 0.8
[volume.grid]
dimensions = [201, 201, 201]
[transfer]
color = [[0.0, 1.0, 1.0, 1.0]]
opacity = [[0.0, 0.0], [0.0, 1.0]]
[shading]
two_sided = false
[render]
step = 0.02
"#;
    let p = plan(text);
    let film = render(&p, 0);
    let (ka, kd, ks, power) = (0.1f64, 0.7f64, 0.2f64, 10.0f64);
    let mut checked = 0;
    for (i, px) in film.pixels.iter().enumerate() {
        let (x, y) = (i % 41, i / 41);
        let wx = (2.0 * (x as f64 + 0.5) / 41.0 - 1.0) * 1.0;
        let wy = 1.0 - 2.0 * (y as f64 + 0.5) / 41.0;
        let r = (wx * wx + wy * wy).sqrt();
        if y != 20 || r > 0.78 {
            continue;
        }
        // The sample's world position from the depth AOV; the outward normal is x / |x|.
        let z = 5.0 - px.depth as f64;
        let n_dot_l = z / (wx * wx + wy * wy + z * z).sqrt();
        let want = ka + kd * n_dot_l + ks * n_dot_l.powf(power);
        assert!(
            (px.rgba[0] as f64 - want).abs() < 2e-3,
            "pixel ({x}, {y}) r = {r}: {} want {want}",
            px.rgba[0]
        );
        checked += 1;
    }
    assert!(checked >= 19, "only {checked} pixels checked");
    // The centre pixel: head-on normal, all three terms in full.
    assert!((film.pixel(20, 20).rgba[0] as f64 - (ka + kd + ks)).abs() < 1e-3);
}

#[test]
fn tricubic_and_nearest_render_a_constant_field_exactly() {
    for interp in ["nearest", "tricubic"] {
        let film = render(
            &plan(&slab(0.9, &format!("interpolation = \"{interp}\""), "")),
            0,
        );
        let t = (-0.9f64 * 2.0).exp();
        let c = [0.8, 0.6, 0.4];
        let bg = [0.2, 0.3, 0.5];
        assert_all(
            &film,
            [
                c[0] * (1.0 - t) + bg[0] * t,
                c[1] * (1.0 - t) + bg[1] * t,
                c[2] * (1.0 - t) + bg[2] * t,
                1.0 - t,
            ],
            1e-5,
            interp,
        );
    }
}

/// The gradient volume (16 bytes per voxel) is built for a frame with shading and not for
/// an unshaded one, nor for VTK compat mode's (whose mapper has its own normals); the shaded
/// frames differ from the unshaded one, so they shaded.
#[test]
fn the_gradient_volume_is_built_only_when_shading_uses_it() {
    let text = crate::common::box_scene(
        "color = [[0, 1, 1, 1]]\nopacity = [[0, 0.5]]",
        "step = 0.1",
        8,
        8,
    );
    let grid = |p: &volbatch::plan::Plan| match &p.volume {
        volbatch::volume::VolumeSource::Grid(v) => v.gradients_built(),
        _ => panic!("the box scene is sampled on a grid"),
    };
    let unshaded = plan(&text);
    let plain = render(&unshaded, 0);
    assert!(
        !grid(&unshaded),
        "an unshaded frame built the gradient volume"
    );
    let shaded = plan(&text.replace("[render]", "[shading]\n[render]"));
    let lit = render(&shaded, 0);
    assert!(
        grid(&shaded),
        "a shaded frame did not build the gradient volume"
    );
    assert_ne!(plain.pixels[27].rgba, lit.pixels[27].rgba);
    // VTK compat mode shades with the mapper's own normals.
    let compat = |text: &str| {
        plan(
            &text
                .replace(
                    "[render]",
                    "[render]\ncompat = \"vtk\"\nstep_unit = \"world\"",
                )
                .replace(
                    "parallel_scale = 0.5",
                    "parallel_scale = 0.5\nclipping_range = [1.0, 9.0]",
                ),
        )
    };
    let compat_plain = render(&compat(&text), 0);
    let compat_shaded = compat(&text.replace("[render]", "[shading]\n[render]"));
    let compat_lit = render(&compat_shaded, 0);
    assert!(!grid(&compat_shaded), "a VTK compat frame built them");
    assert_ne!(compat_plain.pixels[27].rgba, compat_lit.pixels[27].rgba);
}
