//! Multiple scattering of volumes read from files: a CT scan (carotid.vtk from
//! ../shared/data) and a sparse OpenVDB fog volume, whose bricks are the majorant grid. On
//! each, one bounce agrees with the single-scattering model within the Monte Carlo error,
//! and full multiple scattering adds light, finite and non-negative everywhere.

use crate::common::{plan, render, repo, skip_or_fail};
use crate::multiple_scattering::mean_and_variance;
use volbatch::render::film::Film;

/// `source` seen from `position` towards `focal_point` (z up), 24x24, with a directional
/// light; `model` and `scattering` keys given.
fn scene(source: &str, camera: &str, transfer: &str, model: &str, scattering: &str) -> String {
    format!(
        r#"
[output]
path = "target/test-scratch/ms-files.exr"
width = 24
height = 24
[camera]
{camera}
up = [0.0, 0.0, 1.0]
fov = 30.0
[volume]
source = "{source}"
[transfer]
{transfer}
[render]
model = "{model}"
step = 0.1
early_termination = 0.0
background = [0.0, 0.0, 0.0]
[[light]]
kind = "directional"
direction = [-0.4, 0.5, -0.77]
intensity = 2.0
[scattering]
albedo = 0.9
phase = "henyey-greenstein"
g = 0.3
{scattering}
"#
    )
}

/// One bounce (16 seeds of 16 paths) against single scattering with shadow rays, and all
/// bounces against one; returns the mean z^2 of one bounce.
fn check(name: &str, source: &str, camera: &str, transfer: &str) -> f64 {
    let text = |model: &str, keys: &str| scene(source, camera, transfer, model, keys);
    let single = render(
        &plan(&text("single-scattering", "shadow_method = \"rays\"")),
        0,
    );
    let one: Vec<Film> = (0..16)
        .map(|seed| {
            let keys = format!("max_bounces = 1\nspp = 16\nseed = {seed}");
            render(&plan(&text("multiple-scattering", &keys)), 0)
        })
        .collect();
    let stats = mean_and_variance(&one);
    let (mut chi, mut n, mut lit) = (0.0, 0, 0);
    for (i, px) in stats.iter().enumerate() {
        for (c, &(mean, var)) in px.iter().take(3).enumerate() {
            let want = single.pixels[i].rgba[c] as f64;
            if var > 0.0 {
                chi += (mean - want).powi(2) / var;
                n += 1;
            } else {
                assert!(
                    (mean - want).abs() < 2e-3,
                    "{name}: pixel {i} c{c}: {mean} vs {want}"
                );
            }
            lit += usize::from(want > 1e-4);
        }
    }
    let chi = chi / n as f64;
    eprintln!("{name}: one bounce against single scattering: mean z^2 {chi:.3} over {n} values");
    assert!(
        lit > 300,
        "{name}: only {lit} lit pixel-channels: the scene misses the data"
    );
    // 15 degrees of freedom: 15/13 = 1.15 expected.
    assert!((0.7..1.7).contains(&chi), "{name}: mean z^2 {chi}");

    let all = render(&plan(&text("multiple-scattering", "spp = 64")), 0);
    let (sum_one, sum_all): (f64, f64) = stats
        .iter()
        .zip(&all.pixels)
        .map(|(s, p)| {
            assert!(
                p.rgba.iter().all(|v| v.is_finite() && *v >= 0.0),
                "{name}: {p:?}"
            );
            (
                s[0].0 + s[1].0 + s[2].0,
                (p.rgba[0] + p.rgba[1] + p.rgba[2]) as f64,
            )
        })
        .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
    eprintln!(
        "{name}: all bounces / one bounce = {:.3}",
        sum_all / sum_one
    );
    assert!(
        sum_all > 1.05 * sum_one,
        "{name}: more bounces add no light"
    );
    chi
}

#[test]
fn ct_scan_as_a_participating_medium() {
    let test = "ct_scan_as_a_participating_medium";
    let file = repo().join("../shared/data/vtk/carotid.vtk");
    if !file.is_file() {
        return skip_or_fail(test, "../shared/data/vtk/carotid.vtk is absent");
    }
    // The vessels (values above about 120 of 0..580) scatter; the tissue is clear.
    check(
        "carotid.vtk",
        file.to_str().unwrap(),
        "position = [137.5, -110.0, 80.0]\nfocal_point = [137.5, 104.0, 23.0]\nfit = true",
        "color = [[0.0, 1.0, 0.9, 0.8], [580.0, 1.0, 0.9, 0.8]]\n\
         extinction = [[0.0, 0.0], [120.0, 0.0], [250.0, 0.3], [580.0, 0.3]]",
    );
}

#[cfg(feature = "openvdb")]
#[test]
fn sparse_vdb_fog_as_a_participating_medium() {
    let file = repo().join("tests/fixtures/vdb/fog_sphere.vdb");
    check(
        "fog_sphere.vdb",
        file.to_str().unwrap(),
        "position = [1.0, -6.0, 6.5]\nfocal_point = [1.0, 2.0, 3.0]",
        "color = [[0.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0]]\n\
         extinction = [[0.0, 0.0], [1.0, 1.5]]",
    );
}
