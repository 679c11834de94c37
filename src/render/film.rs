//! The film: per-pixel RGBA (premultiplied, background composited under) and depth, in
//! scanline order from the top-left pixel.

/// One pixel's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pixel {
    /// Colour over the background, and the volume's own opacity `1 - transmittance`.
    pub rgba: [f32; 4],
    /// Distance along the ray to the first sample with non-zero opacity (inf if none).
    pub depth: f32,
    /// The integrator's estimate of the largest error over R, G, B, A (multiple scattering:
    /// the largest standard error of the mean; 0 if it has none).
    pub error: f32,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Pixel>,
    /// Whether the integrator (or the path tracer) estimated each pixel's error (written as
    /// the EXR channel `E`).
    pub error_aov: bool,
}

impl Film {
    pub fn pixel(&self, x: u32, y: u32) -> &Pixel {
        &self.pixels[(y * self.width + x) as usize]
    }

    /// One channel (0..4 = R, G, B, A) as a plane.
    pub fn channel(&self, c: usize) -> Vec<f32> {
        self.pixels.iter().map(|p| p.rgba[c]).collect()
    }

    pub fn depth(&self) -> Vec<f32> {
        self.pixels.iter().map(|p| p.depth).collect()
    }

    /// The error-estimate plane, when the integrator produced one.
    pub fn error(&self) -> Option<Vec<f32>> {
        self.error_aov
            .then(|| self.pixels.iter().map(|p| p.error).collect())
    }

    /// R, G, B, A of every pixel, widened.
    pub fn rgba_f64(&self) -> Vec<[f64; 4]> {
        self.pixels.iter().map(|p| p.rgba.map(f64::from)).collect()
    }
}

/// Per pixel and channel, the mean of `renders` (independent seeds of one frame, each with
/// N channels per pixel) and the squared standard error of that mean, from the spread
/// between them (sample variance over the number of renders).
pub fn seed_statistics<const N: usize>(renders: &[Vec<[f64; N]>]) -> Vec<[(f64, f64); N]> {
    let k = renders.len() as f64;
    (0..renders[0].len())
        .map(|i| {
            std::array::from_fn(|c| {
                let mean = renders.iter().map(|r| r[i][c]).sum::<f64>() / k;
                let var = renders
                    .iter()
                    .map(|r| (r[i][c] - mean).powi(2))
                    .sum::<f64>()
                    / (k - 1.0);
                (mean, var / k)
            })
        })
        .collect()
}
