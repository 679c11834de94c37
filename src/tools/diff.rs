//! Image differences: the metrics shared by `volbatch diff` and the reference tests
//! (`tests/suite/vtk_reference.rs`), and the pass / warn / fail decision.
//!
//! In: two images with the same size (usually EXR frames read by [`crate::output::read_exr`]).
//! Only the colour channels `R`, `G`, `B`, `A` present in both are compared (`Z` and other
//! AOVs are ignored); pixels within `mask_border` of the image edge are left out of every
//! metric. Out: [`Stats`] and a [`Verdict`].
//!
//! Metrics, over the compared pixels `p` and channels `c` (n = pixels x channels):
//! * `mean_abs = sum |a - b| / n`, `rmse = sqrt(sum (a - b)^2 / n)`, `max_abs = max |a - b|`;
//! * `psnr = 10 log10(1 / mse)` dB with a peak of 1.0 (infinite for identical images);
//! * `ssim`: Wang et al. 2004 on the luminance `Y = 0.2126 R + 0.7152 G + 0.0722 B`
//!   (the alpha channel is not in it), Gaussian window sigma 1.5 truncated at 11 x 11,
//!   `C1 = (0.01 L)^2`, `C2 = (0.03 L)^2`, `L = 1`; near the edges the window is cut off and
//!   renormalised; the mean of the SSIM map over the compared pixels. 1 means identical.
//! * `over`: the share of compared pixels in which some channel differs by more than the
//!   per-pixel threshold (`--fail` with `--metric max`, as OIIO's `idiff -fail`).
//!
//! The decision (`volbatch diff` exit codes follow OIIO idiff): 0 ok, 1 warn, 2 fail,
//! 3 size mismatch, 4 a file could not be read. With `--metric max` (the default) a pixel
//! fails when some channel differs by more than `--fail T` and the image fails when more than
//! `--fail-percent P` percent of the pixels fail (default 0: any). With `rmse` the image fails
//! when `rmse > T`, with `psnr` when `psnr < T`, with `ssim` when `ssim < T`. `--warn` works the
//! same way with its own threshold (and the same percentage). No FLIP: see docs/validation.md.
//!
//! [`Tolerance`] is the format of `reference/<scene>/tolerance.toml`: the thresholds the
//! reference tests apply, all of which must hold (`volbatch diff --tolerances FILE`).

use serde::Deserialize;
use std::fmt;

/// The per-pixel threshold of a plain `volbatch diff` (`--metric max` without `--fail`):
/// a quarter of an 8-bit display step, so differences no display shows pass.
pub const DEFAULT_MAX_ABS: f64 = 1e-3;

/// `reference/<scene>/tolerance.toml`: every threshold given must hold.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Tolerance {
    /// Pixels left out at each image edge.
    #[serde(default)]
    pub mask_border: usize,
    /// Per-pixel largest channel difference allowed ...
    pub max_abs: Option<f64>,
    /// ... in all but this percentage of the pixels.
    #[serde(default)]
    pub max_percent: f64,
    pub rmse: Option<f64>,
    /// Minimum SSIM.
    pub ssim: Option<f64>,
}

impl Tolerance {
    /// Reads a tolerance file; errors name it (and the line of a bad key).
    pub fn load(path: &std::path::Path) -> crate::Result<Tolerance> {
        let text = std::fs::read_to_string(path).map_err(|e| crate::Error::input(path, e))?;
        toml::from_str(&text).map_err(|e| crate::Error::input(path, e.message()))
    }

    /// The per-pixel threshold [`compare`] counts [`Stats::over`] with.
    pub fn threshold(&self) -> f64 {
        self.max_abs.unwrap_or(f64::INFINITY)
    }

    /// Each threshold given with its measured value and whether it holds, as report lines
    /// (`stats` from [`compare`] with [`Tolerance::threshold`]).
    pub fn check(&self, stats: &Stats) -> Vec<(bool, String)> {
        let mut out = Vec::new();
        if let Some(t) = self.max_abs {
            out.push((
                !exceeds(stats, Metric::Max, t, self.max_percent),
                format!(
                    "{:.4}% of pixels differ by more than max_abs {t} (allowed {}%; max {:.4e} at {:?})",
                    stats.over * 100.0,
                    self.max_percent,
                    stats.max_abs,
                    stats.max_at
                ),
            ));
        }
        if let Some(t) = self.rmse {
            out.push((
                !exceeds(stats, Metric::Rmse, t, 0.0),
                format!("RMSE {:.4e} (at most {t})", stats.rmse),
            ));
        }
        if let Some(t) = self.ssim {
            out.push((
                !exceeds(stats, Metric::Ssim, t, 0.0),
                format!("SSIM {:.6} (at least {t})", stats.ssim),
            ));
        }
        out
    }
}

/// Which number `--fail` / `--warn` are compared with.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Metric {
    /// Per-pixel largest channel difference (with `--fail-percent`).
    #[default]
    Max,
    Rmse,
    /// Lower is worse.
    Psnr,
    /// Lower is worse.
    Ssim,
}

/// A planar float image: `channels[i]` is named `names[i]`, row-major, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Planes {
    pub width: usize,
    pub height: usize,
    pub names: Vec<String>,
    pub channels: Vec<Vec<f32>>,
}

impl Planes {
    /// The R, G, B, A channels of an EXR image that it has.
    pub fn from_exr(img: &crate::output::ExrImage) -> Planes {
        let mut names = Vec::new();
        let mut channels = Vec::new();
        for c in ["R", "G", "B", "A"] {
            if let Some(v) = img.channel(c) {
                names.push(c.to_string());
                channels.push(v.to_vec());
            }
        }
        Planes {
            width: img.width,
            height: img.height,
            names,
            channels,
        }
    }

    /// An RGBA image from interleaved pixels (e.g. a [`crate::render::film::Film`]).
    pub fn from_rgba(width: usize, height: usize, rgba: impl Iterator<Item = [f32; 4]>) -> Planes {
        let mut channels: Vec<Vec<_>> =
            (0..4).map(|_| Vec::with_capacity(width * height)).collect();
        for p in rgba {
            for c in 0..4 {
                channels[c].push(p[c]);
            }
        }
        Planes {
            width,
            height,
            names: ["R", "G", "B", "A"].iter().map(|s| s.to_string()).collect(),
            channels,
        }
    }

    fn channel(&self, name: &str) -> Option<&[f32]> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.channels[i].as_slice())
    }
}

/// Why two images could not be compared.
#[derive(Clone, Debug, PartialEq)]
pub enum DiffError {
    SizeMismatch {
        a: (usize, usize),
        b: (usize, usize),
    },
    /// No colour channel in common, or the border mask leaves no pixel.
    Nothing(String),
}

impl fmt::Display for DiffError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DiffError::SizeMismatch { a, b } => write!(
                f,
                "the images differ in size: {}x{} and {}x{}",
                a.0, a.1, b.0, b.1
            ),
            DiffError::Nothing(m) => f.write_str(m),
        }
    }
}

/// The measured differences of two images.
#[derive(Clone, Debug, PartialEq)]
pub struct Stats {
    pub mean_abs: f64,
    pub rmse: f64,
    pub max_abs: f64,
    /// Where `max_abs` is: (x, y, channel name).
    pub max_at: (usize, usize, String),
    pub psnr: f64,
    pub ssim: f64,
    /// Share (0..1) of compared pixels with some channel differing by more than `threshold`.
    pub over: f64,
    pub threshold: f64,
    /// Pixels compared and channels compared.
    pub pixels: usize,
    pub channels: Vec<String>,
}

/// Compares `a` with `b`, leaving out `mask_border` pixels at each edge; `threshold` is the
/// per-pixel difference counted in [`Stats::over`].
pub fn compare(
    a: &Planes,
    b: &Planes,
    mask_border: usize,
    threshold: f64,
) -> Result<Stats, DiffError> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(DiffError::SizeMismatch {
            a: (a.width, a.height),
            b: (b.width, b.height),
        });
    }
    let (w, h) = (a.width, a.height);
    let names: Vec<String> = ["R", "G", "B", "A"]
        .iter()
        .filter(|c| a.channel(c).is_some() && b.channel(c).is_some())
        .map(|c| c.to_string())
        .collect();
    if names.is_empty() {
        return Err(DiffError::Nothing(
            "the images have no colour channel (R, G, B, A) in common".into(),
        ));
    }
    let k = mask_border;
    if w <= 2 * k || h <= 2 * k {
        return Err(DiffError::Nothing(format!(
            "--mask-border {k} leaves no pixel of a {w}x{h} image"
        )));
    }
    let inside = |x: usize, y: usize| x >= k && y >= k && x < w - k && y < h - k;
    let (mut sum_abs, mut sum_sq, mut max_abs) = (0.0f64, 0.0f64, -1.0f64);
    let mut max_at = (0, 0, names[0].clone());
    let mut over = 0usize;
    let mut pixels = 0usize;
    let planes: Vec<(&[f32], &[f32])> = names
        .iter()
        .map(|n| (a.channel(n).unwrap(), b.channel(n).unwrap()))
        .collect();
    for y in 0..h {
        for x in 0..w {
            if !inside(x, y) {
                continue;
            }
            pixels += 1;
            let i = y * w + x;
            let mut pixel_max = 0.0f64;
            for (c, (pa, pb)) in planes.iter().enumerate() {
                let d = (pa[i] as f64 - pb[i] as f64).abs();
                // NaN compares false: count a NaN difference as infinitely large.
                let d = if d.is_nan() { f64::INFINITY } else { d };
                sum_abs += d;
                sum_sq += d * d;
                if d > max_abs {
                    max_abs = d;
                    max_at = (x, y, names[c].clone());
                }
                pixel_max = pixel_max.max(d);
            }
            if pixel_max > threshold {
                over += 1;
            }
        }
    }
    let n = (pixels * names.len()) as f64;
    let mse = sum_sq / n;
    Ok(Stats {
        mean_abs: sum_abs / n,
        rmse: mse.sqrt(),
        max_abs,
        max_at,
        psnr: if mse > 0.0 {
            10.0 * (1.0 / mse).log10()
        } else {
            f64::INFINITY
        },
        ssim: ssim(&luminance(a), &luminance(b), w, h, &inside),
        over: over as f64 / pixels as f64,
        threshold,
        pixels,
        channels: names,
    })
}

/// Rec. 709 luminance of the R, G, B channels (a missing channel counts as 0).
fn luminance(p: &Planes) -> Vec<f64> {
    let n = p.width * p.height;
    let mut y = vec![0.0; n];
    for (name, wgt) in [("R", 0.2126), ("G", 0.7152), ("B", 0.0722)] {
        if let Some(c) = p.channel(name) {
            for (o, v) in y.iter_mut().zip(c) {
                *o += wgt * *v as f64;
            }
        }
    }
    y
}

/// Mean SSIM (Gaussian 11x11, sigma 1.5, renormalised at the edges) over the pixels `inside`.
pub fn ssim(
    a: &[f64],
    b: &[f64],
    w: usize,
    h: usize,
    inside: &dyn Fn(usize, usize) -> bool,
) -> f64 {
    const R: usize = 5;
    let g: Vec<f64> = (0..=2 * R)
        .map(|i| {
            let d = i as f64 - R as f64;
            (-d * d / (2.0 * 1.5 * 1.5)).exp()
        })
        .collect();
    // Separable weighted sums with the window cut off at the edges.
    let blur = |src: &[f64]| -> Vec<f64> {
        let mut tmp = vec![0.0; w * h];
        let mut out = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                let (mut s, mut ws) = (0.0, 0.0);
                for (t, gw) in g.iter().enumerate() {
                    let xx = x as isize + t as isize - R as isize;
                    if xx >= 0 && (xx as usize) < w {
                        s += gw * src[y * w + xx as usize];
                        ws += gw;
                    }
                }
                tmp[y * w + x] = s / ws;
            }
        }
        for y in 0..h {
            for x in 0..w {
                let (mut s, mut ws) = (0.0, 0.0);
                for (t, gw) in g.iter().enumerate() {
                    let yy = y as isize + t as isize - R as isize;
                    if yy >= 0 && (yy as usize) < h {
                        s += gw * tmp[yy as usize * w + x];
                        ws += gw;
                    }
                }
                out[y * w + x] = s / ws;
            }
        }
        out
    };
    let prod = |p: &[f64], q: &[f64]| p.iter().zip(q).map(|(x, y)| x * y).collect::<Vec<_>>();
    let (mu_a, mu_b) = (blur(a), blur(b));
    let (aa, bb, ab) = (blur(&prod(a, a)), blur(&prod(b, b)), blur(&prod(a, b)));
    let (c1, c2) = (0.01f64.powi(2), 0.03f64.powi(2));
    let (mut sum, mut n) = (0.0, 0usize);
    for y in 0..h {
        for x in 0..w {
            if !inside(x, y) {
                continue;
            }
            let i = y * w + x;
            let (ma, mb) = (mu_a[i], mu_b[i]);
            let va = (aa[i] - ma * ma).max(0.0);
            let vb = (bb[i] - mb * mb).max(0.0);
            let cov = ab[i] - ma * mb;
            sum += ((2.0 * ma * mb + c1) * (2.0 * cov + c2))
                / ((ma * ma + mb * mb + c1) * (va + vb + c2));
            n += 1;
        }
    }
    sum / n as f64
}

/// The outcome of a comparison, ordered by severity.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Verdict {
    Ok,
    Warn,
    Fail,
}

impl Verdict {
    /// `volbatch diff`'s exit code (OIIO idiff's).
    pub fn exit_code(self) -> u8 {
        match self {
            Verdict::Ok => 0,
            Verdict::Warn => 1,
            Verdict::Fail => 2,
        }
    }
}

/// Whether `stats` exceeds `threshold` in `metric`; for [`Metric::Max`], `stats.over` must
/// have been counted with this threshold and more than `percent` % of pixels must be over it.
pub fn exceeds(stats: &Stats, metric: Metric, threshold: f64, percent: f64) -> bool {
    match metric {
        Metric::Max => stats.over * 100.0 > percent,
        Metric::Rmse => !(stats.rmse <= threshold),
        Metric::Psnr => !(stats.psnr >= threshold),
        Metric::Ssim => !(stats.ssim >= threshold),
    }
}

/// `|a - b|` per channel, for writing a difference image.
pub fn abs_difference(a: &Planes, b: &Planes) -> Result<Planes, DiffError> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(DiffError::SizeMismatch {
            a: (a.width, a.height),
            b: (b.width, b.height),
        });
    }
    let mut out = Planes {
        width: a.width,
        height: a.height,
        names: vec![],
        channels: vec![],
    };
    for (i, name) in a.names.iter().enumerate() {
        if let Some(q) = b.channel(name) {
            out.names.push(name.clone());
            out.channels.push(
                a.channels[i]
                    .iter()
                    .zip(q)
                    .map(|(x, y)| (x - y).abs())
                    .collect(),
            );
        }
    }
    Ok(out)
}

/// Writes `p` as a float EXR (R, G, B, A as present; a missing A is written as 1).
pub fn write_planes(path: &std::path::Path, p: &Planes) -> crate::Result<()> {
    use exr::prelude::*;
    let get = |n: &str, default: f32| {
        p.channel(n)
            .map(|c| c.to_vec())
            .unwrap_or_else(|| vec![default; p.width * p.height])
    };
    let list = ["R", "G", "B", "A"].map(|n| {
        AnyChannel::new(
            n,
            FlatSamples::F32(get(n, if n == "A" { 1.0 } else { 0.0 })),
        )
    });
    let channels = AnyChannels::sort(smallvec::SmallVec::from_vec(list.to_vec()));
    let layer = Layer::new(
        (p.width, p.height),
        LayerAttributes::named("diff"),
        Encoding::SMALL_LOSSLESS,
        channels,
    );
    crate::output::write_seekable(path, |tmp| {
        Image::from_layer(layer)
            .write()
            .to_file(tmp)
            .map_err(|e| e.to_string())
    })
}

/// The report `volbatch diff` prints: the measured figures, then the limit the decision
/// used for `metric` (`fail`: its `--fail`, if any).
pub fn report(stats: &Stats, metric: Metric, fail: Option<f64>) -> String {
    let mut s = format!(
        "  pixels compared  {} ({})\n  mean abs         {:.6e}\n  RMS              {:.6e}\n  max abs          {:.6e} at ({}, {}) {}\n  PSNR             {:.2} dB\n  SSIM             {:.6}",
        stats.pixels,
        stats.channels.join(""),
        stats.mean_abs,
        stats.rmse,
        stats.max_abs,
        stats.max_at.0,
        stats.max_at.1,
        stats.max_at.2,
        stats.psnr,
        stats.ssim,
    );
    let limit = match (metric, fail) {
        (Metric::Max, _) => format!(
            "over {:<11} {:.4}% of pixels",
            format!("{:.3e}", stats.threshold),
            stats.over * 100.0
        ),
        (_, None) => "limit            none (--fail not given: report only)".to_string(),
        (Metric::Rmse, Some(t)) => format!("limit            RMS <= {t:.3e}"),
        (Metric::Psnr, Some(t)) => format!("limit            PSNR >= {t} dB"),
        (Metric::Ssim, Some(t)) => format!("limit            SSIM >= {t}"),
    };
    s += "\n  ";
    s += &limit;
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn constant(w: usize, h: usize, rgba: [f32; 4]) -> Planes {
        Planes::from_rgba(w, h, std::iter::repeat_n(rgba, w * h))
    }

    fn noise(w: usize, h: usize) -> Planes {
        let mut s = 12345u32;
        let mut next = move || {
            s = s.wrapping_mul(1664525).wrapping_add(1013904223);
            (s >> 8) as f32 / (1u32 << 24) as f32
        };
        Planes::from_rgba(w, h, (0..w * h).map(|_| [next(), next(), next(), 1.0]))
    }

    #[test]
    fn identical_images_have_zero_error_and_ssim_one() {
        let a = noise(32, 24);
        let s = compare(&a, &a, 0, 0.0).unwrap();
        assert_eq!(
            (s.mean_abs, s.rmse, s.max_abs, s.over),
            (0.0, 0.0, 0.0, 0.0)
        );
        assert_eq!(s.psnr, f64::INFINITY);
        assert!((s.ssim - 1.0).abs() < 1e-12, "{}", s.ssim);
        assert!(!exceeds(&s, Metric::Max, 0.0, 0.0));
    }

    #[test]
    fn a_constant_offset_has_known_rmse_psnr_and_ssim() {
        let a = constant(20, 10, [0.25, 0.25, 0.25, 1.0]);
        let b = constant(20, 10, [0.35, 0.35, 0.35, 1.0]);
        let s = compare(&a, &b, 0, 0.05).unwrap();
        // RGB differ by 0.1, A by 0: mean over 4 channels.
        assert!((s.mean_abs - 0.075).abs() < 1e-7);
        let rmse = (3.0 * 0.01f64 / 4.0).sqrt();
        assert!((s.rmse - rmse).abs() < 1e-7, "{}", s.rmse);
        assert!((s.psnr - 10.0 * (1.0 / (rmse * rmse)).log10()).abs() < 1e-5);
        assert!((s.max_abs - 0.1).abs() < 1e-7);
        assert_eq!(s.over, 1.0);
        // Flat images: only the luminance term, (2 mu_a mu_b + C1) / (mu_a^2 + mu_b^2 + C1).
        let (ma, mb, c1) = (0.25f64, 0.35f64, 1e-4);
        let want = (2.0 * ma * mb + c1) / (ma * ma + mb * mb + c1);
        assert!((s.ssim - want).abs() < 1e-6, "{} vs {want}", s.ssim);
        assert!(exceeds(&s, Metric::Max, 0.05, 99.0));
        assert!(!exceeds(&s, Metric::Max, 0.05, 100.0));
        assert!(exceeds(&s, Metric::Rmse, 0.05, 0.0));
        assert!(!exceeds(&s, Metric::Rmse, 0.1, 0.0));
        assert!(exceeds(&s, Metric::Psnr, 30.0, 0.0));
        assert!(!exceeds(&s, Metric::Ssim, 0.9, 0.0));
    }

    #[test]
    fn the_border_mask_hides_edge_pixels() {
        let a = constant(10, 8, [0.0; 4]);
        let mut b = a.clone();
        b.channels[0][0] = 1.0; // pixel (0, 0)
        b.channels[1][8 * 10 - 1] = 1.0; // pixel (9, 7)
        let s = compare(&a, &b, 0, 0.5).unwrap();
        assert_eq!(s.max_abs, 1.0);
        assert_eq!(s.max_at, (0, 0, "R".to_string()));
        assert!((s.over - 2.0 / 80.0).abs() < 1e-12);
        let s = compare(&a, &b, 1, 0.5).unwrap();
        assert_eq!((s.max_abs, s.over, s.pixels), (0.0, 0.0, 8 * 6));
        assert!(matches!(
            compare(&a, &b, 4, 0.5),
            Err(DiffError::Nothing(_))
        ));
    }

    #[test]
    fn a_size_mismatch_is_its_own_error() {
        let e = compare(&constant(4, 4, [0.0; 4]), &constant(4, 5, [0.0; 4]), 0, 0.0).unwrap_err();
        assert_eq!(
            e,
            DiffError::SizeMismatch {
                a: (4, 4),
                b: (4, 5)
            }
        );
        assert!(e.to_string().contains("4x4 and 4x5"));
    }

    #[test]
    fn nan_counts_as_a_failing_difference() {
        let a = constant(3, 3, [0.0; 4]);
        let mut b = a.clone();
        b.channels[2][4] = f32::NAN;
        let s = compare(&a, &b, 0, 1.0).unwrap();
        assert_eq!(s.max_abs, f64::INFINITY);
        assert!(exceeds(&s, Metric::Max, 1.0, 0.0));
        assert!(exceeds(&s, Metric::Rmse, 1.0, 0.0));
    }

    #[test]
    fn the_report_states_the_limit_of_its_metric() {
        let a = constant(4, 4, [0.25; 4]);
        let b = constant(4, 4, [0.26; 4]);
        let s = compare(&a, &b, 0, 0.0).unwrap();
        let r = report(&s, Metric::Ssim, Some(0.99));
        assert!(r.ends_with("limit            SSIM >= 0.99"), "{r}");
        assert!(!r.contains("over 0.000e0"), "{r}");
        let r = report(&s, Metric::Rmse, None);
        assert!(r.ends_with("report only)"), "{r}");
        let s = compare(&a, &b, 0, 1e-3).unwrap();
        assert!(report(&s, Metric::Max, None).ends_with("over 1.000e-3    100.0000% of pixels"));
    }

    #[test]
    fn tolerance_files_hold_every_threshold_given() {
        let t: Tolerance = toml::from_str("max_abs = 0.05\nrmse = 0.001\n").unwrap();
        let a = constant(4, 4, [0.25; 4]);
        let b = constant(4, 4, [0.26; 4]);
        let s = compare(&a, &b, t.mask_border, t.threshold()).unwrap();
        let checks = t.check(&s);
        assert_eq!(checks.len(), 2);
        assert!(checks[0].0, "max 0.01 <= 0.05: {}", checks[0].1);
        assert!(!checks[1].0, "RMS 0.01 > 0.001: {}", checks[1].1);
        assert!(
            toml::from_str::<Tolerance>("max = 1").is_err(),
            "unknown keys"
        );
    }

    #[test]
    fn only_common_colour_channels_are_compared() {
        let a = constant(2, 2, [0.5, 0.5, 0.5, 1.0]);
        let mut b = a.clone();
        b.names.truncate(3);
        b.channels.truncate(3);
        let s = compare(&a, &b, 0, 0.0).unwrap();
        assert_eq!(s.channels, vec!["R", "G", "B"]);
        assert_eq!(s.max_abs, 0.0);
        let d = abs_difference(&a, &b).unwrap();
        assert_eq!(d.names, vec!["R", "G", "B"]);
    }
}
