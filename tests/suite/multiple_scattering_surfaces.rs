//! Isosurfaces and slices in the path tracer, against closed forms: a plane isosurface is a
//! Lambertian reflector lit by a directional light and the environment, shadowing what lies
//! behind it and seen through an absorbing medium; a translucent one reflects a fraction
//! equal to its opacity; a slice is composited in depth order through the medium; frames
//! with surfaces are bit-identical for any thread count.

use crate::common::{plan, render};
use crate::multiple_scattering::on_threads;
use volbatch::render::film::Film;

const PI: f64 = std::f64::consts::PI;

/// The ramp `v = 0.5 x` on a 9^3 grid over [-1, 1]^3 (so the isosurface 0 is the plane
/// x = 0, trilinear exactly), seen orthographically along -x from x = 5, with extinction
/// `sigma` (constant where `v >= from`, 0 below), a directional light travelling along
/// `light` of irradiance 2, and `extra` tables or keys appended (after `[scattering]`).
fn plane_scene(sigma: f64, from: f64, light: [f64; 3], scattering: &str, extra: &str) -> String {
    let extinction = if from > -0.5 {
        format!(
            "[[-0.5, 0.0], [{from}, 0.0], [{}, {sigma}], [0.5, {sigma}]]",
            from + 1e-3
        )
    } else {
        format!("[[-0.5, {sigma}], [0.5, {sigma}]]")
    };
    format!(
        r#"
[output]
path = "target/test-scratch/ms-surfaces.exr"
width = 8
height = 8
[camera]
projection = "orthographic"
position = [5.0, 0.0, 0.0]
focal_point = [0.0, 0.0, 0.0]
up = [0.0, 0.0, 1.0]
parallel_scale = 0.6
[volume.ramp]
gradient = [0.5, 0.0, 0.0]
[volume.grid]
dimensions = [9, 9, 9]
[transfer]
color = [[-0.5, 1.0, 1.0, 1.0], [0.5, 1.0, 1.0, 1.0]]
extinction = {extinction}
[render]
model = "multiple-scattering"
early_termination = 0.0
background = [0.0, 0.0, 0.0]
[[light]]
kind = "directional"
direction = [{lx}, {ly}, {lz}]
intensity = 2.0
[scattering]
{scattering}
{extra}
"#,
        lx = light[0],
        ly = light[1],
        lz = light[2],
    )
}

const ISO: &str = "[[isosurface]]\nvalue = 0.0\ncolor = [0.8, 0.5, 0.2]\nopacity = 1.0\n";
const ALBEDO: [f64; 3] = [0.8, 0.5, 0.2];

/// The mean over the film of channel `c` and its standard error (from the pixels' `E`,
/// the largest standard error over the channels, so an upper bound).
fn image_mean(film: &Film, c: usize) -> (f64, f64) {
    let n = film.pixels.len() as f64;
    let mean = film.pixels.iter().map(|p| p.rgba[c] as f64).sum::<f64>() / n;
    let var: f64 = film.pixels.iter().map(|p| (p.error as f64).powi(2)).sum();
    (mean, var.sqrt() / n)
}

#[test]
fn an_opaque_isosurface_reflects_light_and_the_environment_as_a_lambertian_surface() {
    // Light from the camera's side at 53 degrees to the normal (cos 0.6): every path sees
    // the plane, takes the light without shadow and escapes to the environment after its
    // one reflection, so each pixel is albedo * (E cos / pi + L) with no noise at all.
    let env = [0.1, 0.2, 0.3];
    let keys = format!(
        "spp = 16\nenvironment = [{}, {}, {}]",
        env[0], env[1], env[2]
    );
    let lit = render(
        &plan(&plane_scene(0.0, -1.0, [-0.6, 0.0, -0.8], &keys, ISO)),
        0,
    );
    for p in &lit.pixels {
        for c in 0..3 {
            let want = ALBEDO[c] * (2.0 * 0.6 / PI + env[c]);
            let got = p.rgba[c] as f64;
            assert!((got - want).abs() < 1e-6 * want, "{got} vs {want}");
        }
        assert_eq!(p.rgba[3], 1.0);
        assert!((p.depth - 5.0).abs() < 1e-5, "depth {}", p.depth);
        assert!(p.error < 1e-6, "error {}", p.error);
    }
    // Light from behind the plane: it lights the back, which the camera does not see.
    let behind = render(
        &plan(&plane_scene(0.0, -1.0, [0.6, 0.0, -0.8], &keys, ISO)),
        0,
    );
    for p in &behind.pixels {
        for c in 0..3 {
            let want = ALBEDO[c] * env[c];
            assert!((p.rgba[c] as f64 - want).abs() < 1e-6 * want);
        }
    }
}

#[test]
fn an_isosurface_behind_an_absorbing_medium_is_seen_and_lit_through_it() {
    // Extinction 1 everywhere, albedo 0, the light along -x: the camera ray crosses one
    // unit of matter to the plane and so does the light, E / pi * albedo * e^-2.
    let film = render(
        &plan(&plane_scene(
            1.0,
            -1.0,
            [-1.0, 0.0, 0.0],
            "albedo = 0.0\nspp = 1024",
            ISO,
        )),
        0,
    );
    for (c, albedo) in ALBEDO.iter().enumerate() {
        let (mean, se) = image_mean(&film, c);
        let want = albedo * 2.0 / PI * (-2.0f64).exp();
        eprintln!("channel {c}: {mean:.5} +- {se:.5}, closed form {want:.5}");
        assert!((mean - want).abs() < 4.0 * se, "{mean} +- {se} vs {want}");
        assert!(se < 1e-3, "standard error {se}");
    }
    // Every path ends at the plane or in the matter before it: the coverage is 1.
    assert!(film.pixels.iter().all(|p| p.rgba[3] == 1.0));
}

#[test]
fn a_translucent_isosurface_reflects_its_opacity_and_lets_the_rest_through() {
    // Opacity 0.3, empty medium, background b: 0.3 of the paths reflect (as above), the
    // others pass and see the background, so the pixel is 0.3 a (E cos / pi + L) + 0.7 b
    // and its coverage 0.3.
    let iso = ISO.replace("opacity = 1.0", "opacity = 0.3");
    let scene = plane_scene(
        0.0,
        -1.0,
        [-0.6, 0.0, -0.8],
        "spp = 1024\nenvironment = [0.5, 0.5, 0.5]",
        &iso,
    )
    .replace(
        "background = [0.0, 0.0, 0.0]",
        "background = [0.2, 0.4, 0.6]",
    );
    let film = render(&plan(&scene), 0);
    let b = [0.2, 0.4, 0.6];
    for c in 0..4 {
        let (mean, se) = image_mean(&film, c);
        let want = if c == 3 {
            0.3
        } else {
            0.3 * ALBEDO[c] * (1.2 / PI + 0.5) + 0.7 * b[c]
        };
        eprintln!("channel {c}: {mean:.5} +- {se:.5}, closed form {want:.5}");
        assert!((mean - want).abs() < 4.0 * se, "{mean} +- {se} vs {want}");
        assert!(se < 0.01, "standard error {se}");
    }
}

#[test]
fn an_isosurface_shadows_the_medium_behind_it_by_its_opacity() {
    // Scattering matter only at x > 0.5 (v > 0.25), lit from the far side of the plane
    // x = 0, one bounce, no environment: every light path to the matter crosses the plane,
    // and the plane's lit side faces away from the camera. An opaque plane leaves the
    // frame black; one of opacity 0.5 halves the light of the frame without it.
    let keys = "albedo = 1.0\nmax_bounces = 1\nspp = 256";
    let scene = |iso: &str| plan_scene_with(iso, keys);
    let opaque = render(&plan(&scene(ISO)), 0);
    for p in &opaque.pixels {
        assert_eq!(&p.rgba[..3], &[0.0, 0.0, 0.0]);
    }
    let none = render(&plan(&scene("")), 0);
    let half = render(
        &plan(&scene(&ISO.replace("opacity = 1.0", "opacity = 0.5"))),
        0,
    );
    let (n, n_se) = image_mean(&none, 0);
    let (h, h_se) = image_mean(&half, 0);
    eprintln!("without the plane {n:.5} +- {n_se:.5}, behind opacity 0.5 {h:.5} +- {h_se:.5}");
    assert!(n > 0.05, "the matter is lit without the plane: {n}");
    let se = (h_se * h_se + 0.25 * n_se * n_se).sqrt();
    assert!(
        (h - 0.5 * n).abs() < 4.0 * se,
        "{h} vs half of {n} (+- {se})"
    );
}

/// [`plane_scene`] with scattering matter of extinction 2 at v > 0.25 only, lit along +x.
fn plan_scene_with(iso: &str, keys: &str) -> String {
    plane_scene(2.0, 0.25, [1.0, 0.0, 0.0], keys, iso)
}

#[test]
fn a_slice_is_composited_in_depth_order_through_the_medium() {
    // A slice at x = 0 of opacity 0.6 over background b. Empty, the path tracer draws it as
    // the emission-absorption model does, exactly. In an absorbing medium of extinction
    // s (albedo 0) it is seen through one unit of matter and the background through two:
    // e^-s (slice) + 0.4 e^-2s b, coverage 1 - 0.4 e^-2s.
    let slice = "[[slice]]\naxis = \"x\"\nposition = 0.0\ncolormap = \"viridis\"\nrange = [-0.5, 0.5]\nopacity = 0.6\n";
    let b = [0.2, 0.4, 0.6, 0.0];
    let scene = |sigma: f64, keys: &str| {
        plane_scene(sigma, -1.0, [-1.0, 0.0, 0.0], keys, slice).replace(
            "background = [0.0, 0.0, 0.0]",
            "background = [0.2, 0.4, 0.6]",
        )
    };
    let ea_scene = scene(0.0, "")
        .replace(
            "model = \"multiple-scattering\"",
            "model = \"emission-absorption\"",
        )
        .replace("[scattering]\n", "");
    let ea = render(&plan(&ea_scene), 0);
    let empty = render(&plan(&scene(0.0, "spp = 4")), 0);
    for (m, e) in empty.pixels.iter().zip(&ea.pixels) {
        for c in 0..4 {
            assert!(
                (m.rgba[c] - e.rgba[c]).abs() < 1e-6,
                "{:?} vs {:?}",
                m.rgba,
                e.rgba
            );
        }
    }
    let s: f64 = 0.7;
    let dense = render(&plan(&scene(s, "albedo = 0.0\nspp = 512")), 0);
    for (c, b) in b.iter().enumerate() {
        let (mean, se) = image_mean(&dense, c);
        let want = if c == 3 {
            1.0 - 0.4 * (-2.0 * s).exp()
        } else {
            let card = ea.pixels.iter().map(|p| p.rgba[c] as f64).sum::<f64>()
                / ea.pixels.len() as f64
                - 0.4 * b;
            (-s).exp() * card + 0.4 * (-2.0 * s).exp() * b
        };
        eprintln!("channel {c}: {mean:.5} +- {se:.5}, closed form {want:.5}");
        assert!((mean - want).abs() < 4.0 * se, "{mean} +- {se} vs {want}");
        assert!(se < 0.01, "standard error {se}");
    }
}

#[test]
fn frames_with_surfaces_are_bit_identical_for_any_thread_count() {
    let iso = ISO.replace("opacity = 1.0", "opacity = 0.7");
    let extra = format!("{iso}[[slice]]\naxis = \"z\"\nposition = 0.3\nopacity = 0.5\n");
    let scene = plane_scene(
        1.5,
        0.0,
        [-0.6, 0.3, -0.8],
        "spp = 8\nenvironment = [0.2, 0.2, 0.2]",
        &extra,
    );
    let plan = plan(&scene);
    let one = on_threads(1, &plan);
    assert_eq!(one, on_threads(2, &plan));
    assert_eq!(one, on_threads(3, &plan));
    crate::stability::assert_sane(&one, "isosurface and slice");
}

#[test]
fn a_white_isosurface_in_a_white_furnace_gives_the_environment() {
    // Albedo 1 in the matter and on the surface, no light but an environment of radiance L
    // seen against the background L: whatever a path's mix of scattering, reflection and
    // passing through, it ends in the environment with throughput 1, so every pixel is L.
    for (sigma, opacity) in [(0.0, 1.0), (3.0, 1.0), (3.0, 0.4), (40.0, 0.4)] {
        let iso =
            format!("[[isosurface]]\nvalue = 0.0\ncolor = [1.0, 1.0, 1.0]\nopacity = {opacity}\n");
        let scene = plane_scene(
            sigma,
            -1.0,
            [-1.0, 0.0, 0.0],
            "albedo = 1.0\nspp = 64\nenvironment = [0.7, 0.7, 0.7]",
            &iso,
        )
        .replace(
            "background = [0.0, 0.0, 0.0]",
            "background = [0.7, 0.7, 0.7]",
        )
        .replace("intensity = 2.0", "intensity = 0.0");
        let film = render(&plan(&scene), 0);
        for p in &film.pixels {
            for c in 0..3 {
                assert!(
                    (p.rgba[c] - 0.7).abs() < 1e-5,
                    "sigma {sigma}, opacity {opacity}: {:?}",
                    p.rgba
                );
            }
        }
    }
}
