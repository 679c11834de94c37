//! 8-bit sRGB PNG files: frames for quick looks (`-o f.####.png`) and the images of
//! `volbatch png`. Tone mapping: each linear channel is clamped to [0, 1], then encoded
//! with the sRGB curve; nothing else (no exposure, no curve). A frame with
//! `[render] transparent = true` gets an alpha channel: its premultiplied colour is divided
//! by the alpha first (PNG stores straight colour). A frame's PNG carries volbatch's header
//! attributes as text chunks, so `--resume` and `volbatch info` read them as from an EXR.

use crate::error::{Error, Result};
use crate::output::{
    write_atomically, FrameMeta, ATTR_FRAME, ATTR_INTEGRATOR, ATTR_PARTIAL, ATTR_SCENE_HASH,
    ATTR_SECONDS, ATTR_SOFTWARE, ATTR_STEP, PARTIAL,
};
use crate::render::film::Film;
use std::collections::BTreeMap;
use std::path::Path;

/// Linear value -> 8-bit sRGB code (clamped to [0, 1]; NaN and negatives -> 0).
pub fn srgb8(v: f32) -> u8 {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    let s = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

/// A frame as PNG bytes: RGB, or RGBA when `meta.transparent`.
pub fn encode_frame(film: &Film, meta: &FrameMeta) -> std::result::Result<Vec<u8>, String> {
    let channels = if meta.transparent { 4 } else { 3 };
    let mut data = Vec::with_capacity(film.pixels.len() * channels);
    for p in &film.pixels {
        let [r, g, b, a] = p.rgba;
        if meta.transparent {
            let straight = |c: f32| if a > 0.0 { c / a } else { 0.0 };
            data.extend([srgb8(straight(r)), srgb8(straight(g)), srgb8(straight(b))]);
            data.push((a.clamp(0.0, 1.0) * 255.0 + 0.5) as u8);
        } else {
            data.extend([srgb8(r), srgb8(g), srgb8(b)]);
        }
    }
    let mut text = vec![
        (
            ATTR_SOFTWARE,
            concat!("volbatch ", env!("CARGO_PKG_VERSION")).to_string(),
        ),
        (ATTR_SCENE_HASH, meta.scene_hash.clone()),
        (ATTR_FRAME, (meta.frame as f64).to_string()),
        (ATTR_SECONDS, meta.render_seconds.to_string()),
        (ATTR_STEP, meta.step.to_string()),
        (ATTR_INTEGRATOR, meta.integrator.clone()),
    ];
    if meta.partial {
        text.push((ATTR_PARTIAL, PARTIAL.to_string()));
    }
    encode(film.width, film.height, channels == 4, &data, &text)
}

/// An 8-bit RGB (or RGBA) image with text chunks as PNG bytes.
fn encode(
    width: u32,
    height: u32,
    alpha: bool,
    data: &[u8],
    text: &[(&str, String)],
) -> std::result::Result<Vec<u8>, String> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, width, height);
    enc.set_color(if alpha {
        png::ColorType::Rgba
    } else {
        png::ColorType::Rgb
    });
    enc.set_depth(png::BitDepth::Eight);
    for (k, v) in text {
        enc.add_text_chunk(k.to_string(), v.clone())
            .map_err(|e| e.to_string())?;
    }
    let mut w = enc.write_header().map_err(|e| e.to_string())?;
    w.write_image_data(data).map_err(|e| e.to_string())?;
    w.finish().map_err(|e| e.to_string())?;
    Ok(out)
}

/// Writes an 8-bit RGB image (`rgb`: 3 bytes a pixel, rows from the top) to `path`.
pub fn write_rgb(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    let bytes = encode(width, height, false, rgb, &[])
        .map_err(|m| Error::output(path, format!("cannot encode: {m}")))?;
    write_bytes(path, &bytes)
}

/// Writes `bytes` to `path` whole ([`write_atomically`]).
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomically(path, |tmp| {
        std::fs::write(tmp, bytes).map_err(|e| e.to_string())
    })
}

/// A PNG file's size and text chunks (volbatch's attributes), without its pixels.
pub fn read_info(path: &Path) -> Result<(usize, usize, BTreeMap<String, String>)> {
    let bad =
        |e: &dyn std::fmt::Display| Error::input(path, format!("not a readable PNG image: {e}"));
    let file = std::fs::File::open(path).map_err(|e| Error::input(path, e))?;
    let reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .map_err(|e| bad(&e))?;
    let info = reader.info();
    let text = info
        .uncompressed_latin1_text
        .iter()
        .map(|t| (t.keyword.clone(), t.text.clone()))
        .collect();
    Ok((info.width as usize, info.height as usize, text))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::film::Pixel;

    #[test]
    fn srgb_curve_end_points() {
        assert_eq!(srgb8(0.0), 0);
        assert_eq!(srgb8(1.0), 255);
        assert_eq!(srgb8(4.0), 255);
        assert_eq!(srgb8(f32::NAN), 0);
        assert_eq!(srgb8(0.2159), 128);
    }

    #[test]
    fn frames_round_trip_their_attributes_and_alpha() {
        let film = Film {
            width: 2,
            height: 1,
            pixels: vec![
                Pixel {
                    rgba: [0.25, 0.125, 0.0, 0.5],
                    depth: 1.0,
                    error: 0.0,
                },
                Pixel {
                    rgba: [0.0; 4],
                    depth: f32::INFINITY,
                    error: 0.0,
                },
            ],
            error_aov: false,
        };
        let mut meta = FrameMeta {
            frame: 12,
            scene_hash: "ab".into(),
            render_seconds: 0.5,
            step: 0.25,
            integrator: "exact".into(),
            compression: Default::default(),
            transparent: true,
            partial: false,
            part: None,
        };
        let dir = std::env::temp_dir().join(format!("volbatch-png-{}", std::process::id()));
        let path = dir.join("f.png");
        write_bytes(&path, &encode_frame(&film, &meta).unwrap()).unwrap();
        let (w, h, text) = read_info(&path).unwrap();
        assert_eq!((w, h), (2, 1));
        assert_eq!(text[ATTR_FRAME], "12");
        assert_eq!(text[ATTR_SCENE_HASH], "ab");
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        reader.next_frame(&mut buf).unwrap();
        // Straight colour: 0.25 / 0.5 = 0.5 -> 188 in sRGB; alpha 0.5 -> 128.
        assert_eq!(&buf[..8], &[188, 137, 0, 128, 0, 0, 0, 0]);
        meta.transparent = false;
        assert_eq!(
            encode_frame(&film, &meta).unwrap()[25],
            2,
            "colour type RGB"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
