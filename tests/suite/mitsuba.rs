//! Multiple scattering against Mitsuba 3: each scene of scenes/mitsuba/ rendered by volbatch
//! agrees with Mitsuba's `volpath` image of it (reference/mitsuba/<scene>/, made by
//! scripts/update_mitsuba_refs) within the two renderers' Monte Carlo standard errors, pixel
//! by pixel, per 8x8 block and over the whole image; and scripts/mitsuba_render.py, run
//! here, still reproduces a committed reference.

use crate::common::{repo, scratch, skip_or_fail};
use crate::multiple_scattering::mean_and_variance;
use std::path::Path;
use volbatch::output::read_exr;
use volbatch::plan::Plan;
use volbatch::render::film::Film;
use volbatch::scene::Scene;

/// Independent volbatch renders (seeds) per scene: their spread gives each pixel's standard
/// error per channel, with `SEEDS - 1` degrees of freedom.
const SEEDS: u64 = 16;

/// Paths per pixel of each seed.
const SPP: u32 = 64;

/// A mean and its standard error per pixel and channel (R, G, B), row-major.
struct Estimate {
    width: usize,
    height: usize,
    mean: Vec<[f64; 3]>,
    se: Vec<[f64; 3]>,
    /// Paths per pixel.
    paths: f64,
}

/// volbatch's image of `scene`: the mean of [`SEEDS`] renders of [`SPP`] paths, the
/// scene's `spp` and `seed` replaced.
fn volbatch_estimate(scene: &Path) -> Estimate {
    let text = std::fs::read_to_string(scene).unwrap();
    let mut table: toml::Table = text.parse().unwrap();
    let films: Vec<Film> = (0..SEEDS)
        .map(|seed| {
            let s = table
                .get_mut("scattering")
                .and_then(toml::Value::as_table_mut)
                .expect("the Mitsuba scenes have a [scattering] table");
            s.insert("spp".into(), toml::Value::Integer(SPP as i64));
            s.insert("seed".into(), toml::Value::Integer(seed as i64));
            let parsed = Scene::parse(scene, table.to_string()).unwrap_or_else(|e| panic!("{e}"));
            let plan = Plan::new(&parsed).unwrap_or_else(|e| panic!("{e}"));
            plan.renderer().render(&plan.volume, &plan.frame(0))
        })
        .collect();
    let (width, height) = (films[0].width as usize, films[0].height as usize);
    let stats = mean_and_variance(&films);
    let mean = stats.iter().map(|p| [p[0].0, p[1].0, p[2].0]).collect();
    let se = stats
        .iter()
        .map(|p| [p[0].1.sqrt(), p[1].1.sqrt(), p[2].1.sqrt()])
        .collect();
    Estimate {
        width,
        height,
        mean,
        se,
        paths: (SEEDS * SPP as u64) as f64,
    }
}

/// A Mitsuba reference written by scripts/mitsuba_render.py.
fn mitsuba_estimate(path: &Path) -> Estimate {
    let image = read_exr(path).unwrap_or_else(|e| panic!("{e}"));
    let channel = |name: &str| {
        image
            .channel(name)
            .unwrap_or_else(|| panic!("{}: no channel {name}", path.display()))
            .to_vec()
    };
    let (r, g, b) = (channel("R"), channel("G"), channel("B"));
    let (sr, sg, sb) = (channel("se.R"), channel("se.G"), channel("se.B"));
    let n = image.width * image.height;
    let number = |key: &str| -> f64 {
        image
            .attributes
            .get(key)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{}: no numeric `{key}` attribute", path.display()))
    };
    Estimate {
        paths: number("spp") * number("seeds"),
        width: image.width,
        height: image.height,
        mean: (0..n)
            .map(|i| [r[i] as f64, g[i] as f64, b[i] as f64])
            .collect(),
        se: (0..n)
            .map(|i| [sr[i] as f64, sg[i] as f64, sb[i] as f64])
            .collect(),
    }
}

/// How two estimates of one image differ, in units of their combined standard error.
#[derive(Debug)]
struct Agreement {
    /// Mean of z^2 over pixels and channels with a non-zero standard error, where
    /// z = (a - b) / sqrt(se_a^2 + se_b^2).
    chi2: f64,
    /// Largest |z| of an 8x8 block's mean.
    block_z: f64,
    /// The whole image's mean: relative difference, and |z|.
    image_relative: f64,
    image_z: f64,
    /// Largest difference where neither estimate has noise (pixels that see only the
    /// environment).
    noiseless: f64,
}

/// The variance of the difference of pixel `i`, channel `c`: both standard errors squared,
/// and the rounding of f32 values (a relative 1e-6, some ulps) where there is no noise.
/// Where the medium is very thin collisions are rare, and a renderer whose paths saw none
/// has a sample variance of 0 while its estimate is uncertain: there its variance is taken
/// as the other's variance of one path over its own number of paths (both trace delta
/// tracking with next-event estimation, so their variances per path are alike).
fn combined_variance(a: &Estimate, b: &Estimate, i: usize, c: usize) -> f64 {
    let rounding = 1e-6 * b.mean[i][c].abs();
    let (va, vb) = (a.se[i][c].powi(2), b.se[i][c].powi(2));
    let or_other = |own: f64, other: f64, ratio: f64| if own > 0.0 { own } else { other * ratio };
    let v = or_other(va, vb, b.paths / a.paths) + or_other(vb, va, a.paths / b.paths);
    if v > rounding * rounding {
        v + rounding * rounding
    } else {
        0.0
    }
}

fn agreement(a: &Estimate, b: &Estimate) -> Agreement {
    assert_eq!(
        (a.width, a.height),
        (b.width, b.height),
        "image sizes differ"
    );
    let (w, h) = (a.width, a.height);
    let (mut chi2, mut counted, mut noiseless) = (0.0, 0usize, 0.0f64);
    let (mut sum, mut sum_b, mut var) = (0.0, 0.0, 0.0);
    for i in 0..w * h {
        for c in 0..3 {
            let d = a.mean[i][c] - b.mean[i][c];
            let v = combined_variance(a, b, i, c);
            sum += d;
            sum_b += b.mean[i][c];
            var += v;
            if v > 0.0 {
                chi2 += d * d / v;
                counted += 1;
            } else {
                noiseless = noiseless.max(d.abs() / b.mean[i][c].abs().max(1.0));
            }
        }
    }
    let mut block_z = 0.0f64;
    for by in 0..h / 8 {
        for bx in 0..w / 8 {
            for c in 0..3 {
                let (mut d, mut v) = (0.0, 0.0);
                for y in by * 8..by * 8 + 8 {
                    for x in bx * 8..bx * 8 + 8 {
                        let i = y * w + x;
                        d += a.mean[i][c] - b.mean[i][c];
                        v += combined_variance(a, b, i, c);
                    }
                }
                if v > 0.0 {
                    block_z = block_z.max(d.abs() / v.sqrt());
                }
            }
        }
    }
    Agreement {
        chi2: chi2 / counted.max(1) as f64,
        block_z,
        image_relative: sum / sum_b,
        image_z: sum.abs() / var.sqrt(),
        noiseless,
    }
}

/// The bounds every scene must meet. With 16 seeds volbatch's standard errors have 15
/// degrees of freedom, so z follows Student's t and E[z^2] = 15/13 = 1.15 (a little less
/// for Mitsuba's share of the variance); the mean over 12,288 pixel-channels is known to a
/// few percent, so [0.8, 1.5] leaves room for the heavier tails of rare bright paths while a
/// bias of one standard error per pixel (E[z^2] = 2.15) fails. A block's mean averages 64
/// pixels, so its standard error is 8 times smaller: |z| <= 4.5 over the 192 block-channels
/// (a chance exceedance under 0.2%) catches a local bias of about half a pixel's standard
/// error, and the image mean a global one of about 1/20 of it.
fn check(name: &str) -> Agreement {
    let scene = repo().join("scenes/mitsuba").join(format!("{name}.toml"));
    let reference = repo()
        .join("reference/mitsuba")
        .join(name)
        .join("frame_0000.exr");
    let ours = volbatch_estimate(&scene);
    let theirs = mitsuba_estimate(&reference);
    let a = agreement(&ours, &theirs);
    eprintln!("mitsuba/{name}: {a:?}");
    assert!(
        (0.8..=1.5).contains(&a.chi2),
        "{name}: mean z^2 {:.3} outside [0.8, 1.5] ({a:?})",
        a.chi2
    );
    assert!(
        a.block_z <= 4.5,
        "{name}: an 8x8 block differs by {:.2} standard errors ({a:?})",
        a.block_z
    );
    assert!(
        a.image_z <= 4.5,
        "{name}: the image mean differs by {:.2e} (relative), {:.2} standard errors ({a:?})",
        a.image_relative,
        a.image_z
    );
    assert!(
        a.noiseless <= 1e-5,
        "{name}: a noiseless pixel differs by {:.2e} ({a:?})",
        a.noiseless
    );
    a
}

#[test]
fn absorption_only_agrees_with_mitsuba() {
    check("absorption");
}

#[test]
fn single_scattering_agrees_with_mitsuba_max_depth_2() {
    check("single");
}

#[test]
fn multiple_scattering_albedo_08_isotropic_rgb_agrees_with_mitsuba() {
    check("albedo08-isotropic");
}

#[test]
fn multiple_scattering_albedo_099_isotropic_agrees_with_mitsuba() {
    check("albedo099-isotropic");
}

#[test]
fn multiple_scattering_albedo_08_hg_agrees_with_mitsuba() {
    check("albedo08-hg");
}

#[test]
fn multiple_scattering_albedo_099_hg_agrees_with_mitsuba() {
    check("albedo099-hg");
}

/// Every scene of scenes/mitsuba/ has a committed reference that says how it was made.
#[test]
fn every_mitsuba_scene_has_a_reference() {
    let mut names: Vec<String> = std::fs::read_dir(repo().join("scenes/mitsuba"))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter_map(|n| n.strip_suffix(".toml").map(str::to_string))
        .collect();
    names.sort();
    assert_eq!(names.len(), 6, "scenes/mitsuba/: {names:?}");
    for name in names {
        let dir = repo().join("reference/mitsuba").join(&name);
        let readme = std::fs::read_to_string(dir.join("README.md"))
            .unwrap_or_else(|_| panic!("{}: no README.md", dir.display()));
        assert!(
            readme.contains("scripts/mitsuba_render.py") && readme.contains("Mitsuba 3."),
            "{name}/README.md does not give the command and the Mitsuba version"
        );
        assert!(
            dir.join("frame_0000.exr").is_file(),
            "{name}: no frame_0000.exr"
        );
    }
}

/// scripts/mitsuba_render.py with the pinned Mitsuba still makes the committed image (a
/// fresh render at fewer paths, compared as volbatch's is).
#[test]
fn mitsuba_script_reproduces_its_reference() {
    let test = "mitsuba_script_reproduces_its_reference";
    let Some(python) = volbatch::tools::converge::vtk_python() else {
        return skip_or_fail(test, "scripts/setup found no Python venv");
    };
    let probe = std::process::Command::new(&python)
        .args(["-c", "import mitsuba"])
        .status();
    if !probe.is_ok_and(|s| s.success()) {
        return skip_or_fail(test, "the venv has no mitsuba (scripts/setup installs it)");
    }
    let name = "albedo08-isotropic";
    let out = scratch(test).join("mitsuba.exr");
    let scene = format!("scenes/mitsuba/{name}.toml");
    let status = std::process::Command::new(&python)
        .args(["scripts/mitsuba_render.py", &scene, "-o"])
        .arg(&out)
        .args(["--spp", "128", "--seeds", "8", "--threads", "2"])
        .current_dir(repo())
        .status()
        .unwrap();
    assert!(status.success(), "scripts/mitsuba_render.py failed");
    let fresh = mitsuba_estimate(&out);
    let committed = mitsuba_estimate(
        &repo()
            .join("reference/mitsuba")
            .join(name)
            .join("frame_0000.exr"),
    );
    let a = agreement(&fresh, &committed);
    eprintln!("{test}: {a:?}");
    // 8 seeds: 7 degrees of freedom, E[z^2] = 7/5 = 1.4.
    assert!((0.8..=2.0).contains(&a.chi2), "{a:?}");
    assert!(a.block_z <= 4.5 && a.image_z <= 4.5, "{a:?}");
}
