//! `volbatch composite PARTS... -o frame.exr`: the parts of one split frame (`render
//! --bricks N --brick I`) read back, checked to be all N bricks of one frame of one scene,
//! and combined in depth order along each ray into the frame ([`crate::render::brick`]).

use crate::error::{Error, Result};
use crate::output::{
    read_exr, write_frame, Compression, ExrImage, FrameMeta, ATTR_BACKGROUND, ATTR_BRICK,
    ATTR_FRAME, ATTR_INTEGRATOR, ATTR_PART_MODE, ATTR_SCENE_HASH, ATTR_SECONDS, ATTR_STEP,
    PART_ENTRY_CHANNEL, PART_VALUE_CHANNEL,
};
use crate::render::brick::{composite, Brick, PartMode, PartPixels};
use crate::render::film::Pixel;
use glam::Vec3;
use std::path::{Path, PathBuf};

/// What `composite` reports when it has written the frame.
#[derive(Debug)]
pub struct Composited {
    pub parts: usize,
    pub width: usize,
    pub height: usize,
}

/// Reads `parts`, checks them and writes their frame to `output` (EXR or PNG, by its
/// extension), compressed as `compression`.
pub fn run(parts: &[PathBuf], output: &Path, compression: Compression) -> Result<Composited> {
    let read: Vec<Part> = parts.iter().map(|p| Part::read(p)).collect::<Result<_>>()?;
    let first = read
        .first()
        .ok_or_else(|| Error::usage("composite needs the parts of a frame"))?;
    let count = first.brick.count;
    for p in &read[1..] {
        let differs = |what: &str, a: &str, b: &str| {
            Error::usage(format!(
                "{} and {} are not parts of one frame: their {what} differ ({a} and {b})",
                first.path.display(),
                p.path.display()
            ))
        };
        let same = |what: &str, key: &str| -> Result<()> {
            let (a, b) = (first.attr(key), p.attr(key));
            if a != b {
                return Err(differs(what, a, b));
            }
            Ok(())
        };
        same("scene hashes", ATTR_SCENE_HASH)?;
        same("frames", ATTR_FRAME)?;
        same("backgrounds", ATTR_BACKGROUND)?;
        same("modes", ATTR_PART_MODE)?;
        if p.brick.count != count {
            let (a, b) = (count.to_string(), p.brick.count.to_string());
            return Err(differs("brick counts", &a, &b));
        }
        if (p.image.width, p.image.height) != (first.image.width, first.image.height) {
            let size = |i: &ExrImage| format!("{}x{}", i.width, i.height);
            return Err(differs("sizes", &size(&first.image), &size(&p.image)));
        }
    }
    let mut seen: Vec<Option<&Path>> = vec![None; count as usize];
    for p in &read {
        if let Some(other) = seen[p.brick.index as usize] {
            return Err(Error::usage(format!(
                "{} and {} are both brick {} of {count}",
                other.display(),
                p.path.display(),
                p.brick.index
            )));
        }
        seen[p.brick.index as usize] = Some(&p.path);
    }
    let missing: Vec<String> = (0..count)
        .filter(|&i| seen[i as usize].is_none())
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(Error::usage(format!(
            "the frame of {} has {count} bricks, and brick(s) {} are missing: give every \
             part (`{}`)",
            first.path.display(),
            missing.join(", "),
            part_glob(&first.path, count)
        )));
    }
    let mode = PartMode::parse(first.attr(ATTR_PART_MODE)).ok_or_else(|| {
        first.invalid(&format!(
            "{ATTR_PART_MODE} `{}` is not a part mode",
            first.attr(ATTR_PART_MODE)
        ))
    })?;
    let background = first.background()?;
    let planes: Vec<(Vec<Pixel>, &[f32])> = read
        .iter()
        .map(|p| Ok((p.pixels(mode)?, p.channel(PART_ENTRY_CHANNEL)?)))
        .collect::<Result<_>>()?;
    let views: Vec<PartPixels> = planes
        .iter()
        .map(|(pixels, entry)| PartPixels { pixels, entry })
        .collect();
    let (width, height) = (first.image.width, first.image.height);
    let film = composite(&views, mode, background, width as u32);
    let number = |p: &Part, key: &str| p.attr(key).parse::<f64>().unwrap_or(0.0);
    let meta = FrameMeta {
        frame: number(first, ATTR_FRAME) as i64,
        scene_hash: first.attr(ATTR_SCENE_HASH).to_string(),
        // The work of the frame: the parts' render times together.
        render_seconds: read.iter().map(|p| number(p, ATTR_SECONDS)).sum(),
        step: number(first, ATTR_STEP),
        integrator: first.attr(ATTR_INTEGRATOR).to_string(),
        compression,
        transparent: false,
        partial: false,
        part: None,
    };
    write_frame(output, &film, &meta)?;
    Ok(Composited {
        parts: read.len(),
        width,
        height,
    })
}

/// A shell pattern naming every part of the frame of `path` (`f.0001.brick-*-of-8.exr`).
fn part_glob(path: &Path, count: u32) -> String {
    let name = path.display().to_string();
    match name.rfind(".brick-") {
        Some(at) => format!("{}.brick-*-of-{count}.exr", &name[..at]),
        None => name,
    }
}

/// One part read back.
struct Part {
    path: PathBuf,
    brick: Brick,
    image: ExrImage,
}

impl Part {
    fn read(path: &Path) -> Result<Part> {
        let image = read_exr(path)?;
        let brick = image.attributes.get(ATTR_BRICK).ok_or_else(|| {
            Error::input(
                path,
                "is not a part of a split frame (no volbatch/brick header): render parts \
                 with `volbatch render scene.toml --bricks N --brick I`",
            )
        })?;
        let brick = Brick::parse(brick)
            .map_err(|m| Error::input(path, format!("{ATTR_BRICK} header: {m}")))?;
        Ok(Part {
            path: path.to_path_buf(),
            brick,
            image,
        })
    }

    fn invalid(&self, what: &str) -> Error {
        Error::input(&self.path, format!("{what}: not a part volbatch wrote"))
    }

    fn attr(&self, key: &str) -> &str {
        self.image.attributes.get(key).map_or("", String::as_str)
    }

    fn channel(&self, name: &str) -> Result<&[f32]> {
        self.image
            .channel(name)
            .ok_or_else(|| self.invalid(&format!("no channel {name}")))
    }

    fn background(&self) -> Result<Vec3> {
        let text = self.attr(ATTR_BACKGROUND);
        let v: Vec<f32> = text
            .split_whitespace()
            .map(str::parse)
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| self.invalid(&format!("{ATTR_BACKGROUND} `{text}`")))?;
        match v[..] {
            [r, g, b] => Ok(Vec3::new(r, g, b)),
            _ => Err(self.invalid(&format!("{ATTR_BACKGROUND} `{text}`"))),
        }
    }

    /// The part's pixels (its extreme value in `error`, for a projection).
    fn pixels(&self, mode: PartMode) -> Result<Vec<Pixel>> {
        let [r, g, b, a, z] = ["R", "G", "B", "A", "Z"].map(|c| self.channel(c));
        let (r, g, b, a, z) = (r?, g?, b?, a?, z?);
        let value = match mode {
            PartMode::Over => None,
            _ => Some(self.channel(PART_VALUE_CHANNEL)?),
        };
        Ok((0..r.len())
            .map(|i| Pixel {
                rgba: [r[i], g[i], b[i], a[i]],
                depth: z[i],
                error: value.map_or(0.0, |v| v[i]),
            })
            .collect())
    }
}
