//! Progressive preview (`volbatch render --preview`). Multiple scattering refines over
//! paths ([`render_sample_passes`]): the whole frame after 1, 4, 16, ... paths per pixel, each
//! pass continuing every pixel's sums, the last at `spp` bit-identical to the full render.
//! The other models refine over pixels: every 2^n-th pixel of each row and
//! column first (the gaps filled from the nearest traced pixel above-left: the first image),
//! then the lattice is halved level by level; a new lattice point is traced only where its
//! known neighbours on the coarser lattice differ by more than `threshold` (largest RGBA
//! channel difference), else it takes their mean. Threshold 0 traces every pixel, and the
//! result is then bit-identical to the full render (pixels come from
//! [`Renderer::render_pixels`], which traces exactly as the full render does).

use crate::render::film::{Film, Pixel};
use crate::render::frame::FrameParams;
use crate::render::Renderer;
use crate::volume::VolumeSource;
use std::time::Instant;

#[derive(Clone, Copy, Debug)]
pub struct PreviewOptions {
    /// The first pass traces every 2^level-th pixel.
    pub level: u32,
    /// Largest neighbour RGBA difference that is interpolated instead of traced (0: trace all).
    pub threshold: f32,
}

/// What a preview cost.
#[derive(Clone, Debug)]
pub struct PreviewStats {
    /// Seconds to the first (coarse, block-filled) image.
    pub first_image_seconds: f64,
    pub total_seconds: f64,
    /// Pixels traced, of width * height.
    pub traced: usize,
}

/// The first pass's traced pixels of `first` (the image `on_first` of [`render_preview`]
/// gets at `level`) as a small film: every 2^level-th pixel of every 2^level-th row.
pub fn lattice(first: &Film, level: u32) -> Film {
    let s = 1u32 << level.min(16);
    let (w, h) = (first.width.div_ceil(s), first.height.div_ceil(s));
    let pixels = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x * s, y * s)))
        .map(|(x, y)| *first.pixel(x, y))
        .collect();
    Film {
        width: w,
        height: h,
        pixels,
        error_aov: first.error_aov,
    }
}

/// Renders `frame` progressively; `on_first` receives the first image (e.g. to write it).
pub fn render_preview(
    renderer: &Renderer,
    volume: &VolumeSource,
    frame: &FrameParams,
    opts: PreviewOptions,
    mut on_first: impl FnMut(&Film),
) -> (Film, PreviewStats) {
    let start = Instant::now();
    let (w, h) = (renderer.spec.width, renderer.spec.height);
    let idx = |x: u32, y: u32| (y * w + x) as usize;
    let empty = Pixel {
        rgba: [0.0; 4],
        depth: f32::INFINITY,
        error: 0.0,
    };
    let mut pixels = vec![empty; (w * h) as usize];
    let mut known = vec![false; (w * h) as usize];
    let mut traced = 0;
    let mut s = 1u32 << opts.level.min(16);
    // Coarse pass.
    let coarse: Vec<(u32, u32)> = (0..h)
        .step_by(s as usize)
        .flat_map(|y| (0..w).step_by(s as usize).map(move |x| (x, y)))
        .collect();
    for (p, &(x, y)) in renderer
        .render_pixels(volume, frame, &coarse)
        .into_iter()
        .zip(&coarse)
    {
        pixels[idx(x, y)] = p;
        known[idx(x, y)] = true;
    }
    traced += coarse.len();
    let mut first = Film {
        width: w,
        height: h,
        pixels: pixels.clone(),
        error_aov: renderer.spec.settings.integrator.estimates_error(),
    };
    for y in 0..h {
        for x in 0..w {
            first.pixels[idx(x, y)] = pixels[idx(x - x % s, y - y % s)];
        }
    }
    let first_image_seconds = start.elapsed().as_secs_f64();
    on_first(&first);
    // Refinement: halve the lattice spacing until every pixel is known.
    while s > 1 {
        let half = s / 2;
        let mut to_trace = Vec::new();
        let mut interpolated = Vec::new();
        for y in (0..h).step_by(half as usize) {
            for x in (0..w).step_by(half as usize) {
                if known[idx(x, y)] {
                    continue;
                }
                // Known neighbours on the coarser lattice (spacing s): the corners of the
                // coarse cell holding (x, y), inside the image.
                let (x0, y0) = (x - x % s, y - y % s);
                let mut at: smallvec::SmallVec<[(u32, u32); 4]> = smallvec::SmallVec::new();
                for (cx, cy) in [(x0, y0), (x0 + s, y0), (x0, y0 + s), (x0 + s, y0 + s)] {
                    // On a coarse row or column, the neighbours are along it only.
                    let c = (
                        if x % s == 0 { x } else { cx },
                        if y % s == 0 { y } else { cy },
                    );
                    if c.0 < w && c.1 < h && known[idx(c.0, c.1)] && !at.contains(&c) {
                        at.push(c);
                    }
                }
                let nb: smallvec::SmallVec<[Pixel; 4]> =
                    at.iter().map(|&(cx, cy)| pixels[idx(cx, cy)]).collect();
                let spread = (0..4)
                    .map(|c| {
                        let (lo, hi) = nb
                            .iter()
                            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), p| {
                                (a.min(p.rgba[c]), b.max(p.rgba[c]))
                            });
                        hi - lo
                    })
                    .fold(0.0f32, f32::max);
                if opts.threshold <= 0.0 || nb.len() < 2 || !(spread <= opts.threshold) {
                    to_trace.push((x, y));
                } else {
                    let n = nb.len() as f32;
                    let mut rgba = [0.0f32; 4];
                    for p in &nb {
                        for (sum, v) in rgba.iter_mut().zip(p.rgba) {
                            *sum += v / n;
                        }
                    }
                    let depth = nb.iter().map(|p| p.depth).fold(f32::INFINITY, f32::min);
                    interpolated.push((
                        (x, y),
                        Pixel {
                            rgba,
                            depth,
                            error: 0.0,
                        },
                    ));
                }
            }
        }
        for (p, &(x, y)) in renderer
            .render_pixels(volume, frame, &to_trace)
            .into_iter()
            .zip(&to_trace)
        {
            pixels[idx(x, y)] = p;
            known[idx(x, y)] = true;
        }
        traced += to_trace.len();
        for ((x, y), p) in interpolated {
            pixels[idx(x, y)] = p;
            known[idx(x, y)] = true;
        }
        s = half;
    }
    let film = Film {
        width: w,
        height: h,
        pixels,
        error_aov: renderer.spec.settings.integrator.estimates_error(),
    };
    // The passes trace pixel lists, not tiles: the frame's tiles count once it is complete.
    renderer.tiles_done.fetch_add(
        super::tiles_per_frame(w, h),
        std::sync::atomic::Ordering::Relaxed,
    );
    let stats = PreviewStats {
        first_image_seconds,
        total_seconds: start.elapsed().as_secs_f64(),
        traced,
    };
    (film, stats)
}

/// The path counts of multiple scattering's preview passes for `spp` paths per pixel: the
/// powers of 4 below `spp`, then `spp`.
pub fn sample_passes(spp: u32) -> Vec<u32> {
    let mut counts: Vec<u32> = std::iter::successors(Some(1u32), |&n| n.checked_mul(4))
        .take_while(|&n| n < spp)
        .collect();
    counts.push(spp.max(1));
    counts
}

/// Renders a multiple-scattering `frame` in the passes of [`sample_passes`] of its `spp`
/// (fewer paths where `target_error` is met, as in the full render): `on_pass` gets each
/// pass's film and path count and returns whether to go on. Returns the last pass traced
/// and its count; after the pass at `spp` the film is [`Renderer::render`]'s bit for bit.
/// The renderer's tile counter advances by each pass's share of the paths.
pub fn render_sample_passes(
    renderer: &Renderer,
    volume: &VolumeSource,
    frame: &FrameParams,
    spp: u32,
    mut on_pass: impl FnMut(&Film, u32) -> bool,
) -> (Film, u32) {
    let counts = sample_passes(spp);
    let tiles = super::tiles_per_frame(renderer.spec.width, renderer.spec.height);
    let (mut counted, mut reached) = (0u64, 0u32);
    let film = renderer.render_passes(volume, frame, &counts, &mut |film, count| {
        let share = tiles * count as u64 / spp.max(1) as u64;
        renderer
            .tiles_done
            .fetch_add(share - counted, std::sync::atomic::Ordering::Relaxed);
        (counted, reached) = (share, count);
        on_pass(film, count)
    });
    (film, reached)
}

/// Largest and mean absolute RGBA difference between two films of one size.
pub fn film_difference(a: &Film, b: &Film) -> (f32, f64) {
    let mut max = 0.0f32;
    let mut sum = 0.0f64;
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        for c in 0..4 {
            let d = (p.rgba[c] - q.rgba[c]).abs();
            max = max.max(d);
            sum += d as f64;
        }
    }
    (max, sum / (4 * a.pixels.len().max(1)) as f64)
}
