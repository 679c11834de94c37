//! `volbatch png`: EXR frames -> one 8-bit sRGB PNG for looking at frames and making README
//! figures. Frames are laid out in a grid, row by row, `columns` to a row; with labels,
//! each frame's number (its `volbatch/frame` header, else its place in the list) is drawn
//! in its top-left corner with a built-in 3x5 digit font. The tone mapping is the output
//! layer's ([`crate::output::png`]): scaled by `2^exposure`, clamped, sRGB.

use crate::error::{Error, Result};
use crate::output::png::{srgb8, write_rgb};
use crate::output::{read_exr, ATTR_FRAME};
use std::path::Path;

/// How `volbatch png` lays the frames out.
#[derive(Clone, Copy, Debug)]
pub struct Sheet {
    /// Exposure in stops.
    pub exposure: f32,
    /// Black pixels between frames.
    pub gap: usize,
    /// Frames per row (0: all in one row).
    pub columns: usize,
    /// Draw each frame's number.
    pub labels: bool,
}

/// Reads each EXR (R, G, B channels), lays them out in a grid of `sheet.columns` columns
/// with `sheet.gap` black pixels between, and writes an 8-bit sRGB PNG.
pub fn contact_sheet(inputs: &[&Path], output: &Path, sheet: Sheet) -> Result<()> {
    let images = inputs
        .iter()
        .map(|p| read_exr(p))
        .collect::<Result<Vec<_>>>()?;
    let n = images.len();
    let columns = if sheet.columns == 0 {
        n.max(1)
    } else {
        sheet.columns.min(n.max(1))
    };
    let rows = n.div_ceil(columns);
    let cell_w = images.iter().map(|i| i.width).max().unwrap_or(0);
    let cell_h = images.iter().map(|i| i.height).max().unwrap_or(0);
    // One row keeps each frame's own width (frames of different widths side by side).
    let widths: Vec<usize> = if rows == 1 {
        images.iter().map(|i| i.width).collect()
    } else {
        vec![cell_w; columns]
    };
    let width = widths.iter().take(columns).sum::<usize>() + sheet.gap * (columns - 1);
    let height = rows * cell_h + sheet.gap * rows.saturating_sub(1);
    if width == 0 || height == 0 {
        return Err(Error::usage("no images to write"));
    }
    let mut rgb = vec![0u8; width * height * 3];
    let scale = sheet.exposure.exp2();
    for (k, (img, path)) in images.iter().zip(inputs).enumerate() {
        let (row, col) = (k / columns, k % columns);
        let x0 = widths[..col].iter().sum::<usize>() + col * sheet.gap;
        let y0 = row * (cell_h + sheet.gap);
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
                    rgb[((y0 + y) * width + x0 + x) * 3 + c] =
                        srgb8(plane[y * img.width + x] * scale);
                }
            }
        }
        if sheet.labels {
            let label = img
                .attributes
                .get(ATTR_FRAME)
                .cloned()
                .unwrap_or_else(|| k.to_string());
            draw_label(&mut rgb, width, (x0, y0), (img.width, img.height), &label);
        }
    }
    write_rgb(output, width as u32, height as u32, &rgb)
}

/// The 3x5 glyphs of `0`-`9` and `-`, one row of 3 bits (high bit left) per entry.
const GLYPHS: [(char, [u8; 5]); 11] = [
    ('0', [7, 5, 5, 5, 7]),
    ('1', [2, 6, 2, 2, 7]),
    ('2', [7, 1, 7, 4, 7]),
    ('3', [7, 1, 3, 1, 7]),
    ('4', [5, 5, 7, 1, 1]),
    ('5', [7, 4, 7, 1, 7]),
    ('6', [7, 4, 7, 5, 7]),
    ('7', [7, 1, 2, 2, 2]),
    ('8', [7, 5, 7, 5, 7]),
    ('9', [7, 5, 7, 1, 7]),
    ('-', [0, 0, 7, 0, 0]),
];

/// Draws `text` (digits and `-`; other characters are skipped) in white on a black box at
/// the top-left corner `at` of a frame of `size` inside an RGB image `width` wide: glyphs
/// 3x5 cells, each cell `size.1 / 64` pixels (at least 1), clipped to the frame.
fn draw_label(rgb: &mut [u8], width: usize, at: (usize, usize), size: (usize, usize), text: &str) {
    let glyphs: Vec<[u8; 5]> = text
        .chars()
        .filter_map(|c| GLYPHS.iter().find(|g| g.0 == c).map(|g| g.1))
        .collect();
    let cell = (size.1 / 64).max(1);
    let (box_w, box_h) = ((glyphs.len() * 4 + 1) * cell, 7 * cell);
    for y in 0..box_h.min(size.1) {
        for x in 0..box_w.min(size.0) {
            let (gx, gy) = (x / cell, y / cell);
            // Cell column gx - 1 is column (gx - 1) % 4 of glyph (gx - 1) / 4 (the 4th: a gap).
            let lit = (1..=5).contains(&gy) && gx >= 1 && {
                let (k, c) = ((gx - 1) / 4, (gx - 1) % 4);
                k < glyphs.len() && c < 3 && (glyphs[k][gy - 1] >> (2 - c)) & 1 == 1
            };
            let v = if lit { 255 } else { 0 };
            let i = ((at.1 + y) * width + at.0 + x) * 3;
            rgb[i..i + 3].fill(v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_draw_the_digits() {
        // "10" at cell size 1: a 9 x 7 box; row 1 is the glyphs' top rows.
        let (w, h) = (12, 8);
        let mut rgb = vec![9u8; w * h * 3];
        draw_label(&mut rgb, w, (0, 0), (w, h), "10");
        let row = |y: usize| -> String {
            (0..w)
                .map(|x| match rgb[(y * w + x) * 3] {
                    255 => '#',
                    0 => '.',
                    _ => ' ',
                })
                .collect()
        };
        assert_eq!(row(0), ".........   ");
        assert_eq!(row(1), "..#..###.   ");
        assert_eq!(row(2), ".##..#.#.   ");
        assert_eq!(row(5), ".###.###.   ");
        assert_eq!(row(7), "            ");
    }
}
