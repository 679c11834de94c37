//! EXR -> PNG for looking at frames and making README figures: clamps, applies the sRGB
//! transfer curve, and places several frames side by side.

use crate::error::{Error, Result};
use crate::output::{read_exr, write_atomically};
use std::path::Path;

/// Reads each EXR (R, G, B channels), lays them out left to right with `gap` black pixels
/// between, and writes an 8-bit sRGB PNG scaled by `2^exposure`.
pub fn contact_sheet(inputs: &[&Path], output: &Path, exposure: f32, gap: usize) -> Result<()> {
    let images = inputs
        .iter()
        .map(|p| read_exr(p))
        .collect::<Result<Vec<_>>>()?;
    let height = images.iter().map(|i| i.height).max().unwrap_or(0);
    let width =
        images.iter().map(|i| i.width).sum::<usize>() + gap * images.len().saturating_sub(1);
    if width == 0 || height == 0 {
        return Err(Error::usage("no images to write"));
    }
    let mut rgb = vec![0u8; width * height * 3];
    let scale = exposure.exp2();
    let mut x0 = 0;
    for (img, path) in images.iter().zip(inputs) {
        let planes: Vec<&[f32]> = ["R", "G", "B"]
            .iter()
            .map(|c| {
                img.channel(c)
                    .ok_or_else(|| Error::input(path, format!("has no {c} channel")))
            })
            .collect::<Result<_>>()?;
        for y in 0..img.height {
            for x in 0..img.width {
                for (c, plane) in planes.iter().enumerate() {
                    rgb[(y * width + x0 + x) * 3 + c] = srgb8(plane[y * img.width + x] * scale);
                }
            }
        }
        x0 += img.width + gap;
    }
    write_atomically(output, |tmp| {
        let file = std::fs::File::create(tmp).map_err(|e| e.to_string())?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width as u32, height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|e| e.to_string())?;
        w.write_image_data(&rgb).map_err(|e| e.to_string())
    })
}

/// Linear value -> 8-bit sRGB code (NaN and negatives -> 0).
pub fn srgb8(v: f32) -> u8 {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    let s = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_curve_end_points() {
        assert_eq!(srgb8(0.0), 0);
        assert_eq!(srgb8(1.0), 255);
        assert_eq!(srgb8(f32::NAN), 0);
        assert_eq!(srgb8(0.2159), 128);
    }
}
