//! Output file names: a path pattern whose `#` run (as in Blender) or `%04d` is the
//! zero-padded frame number, and where a sequence's manifest goes.

use std::path::{Path, PathBuf};

/// An output path pattern with one frame-number placeholder (or none, for a single frame).
#[derive(Clone, Debug, PartialEq)]
pub struct OutputPattern {
    prefix: String,
    suffix: String,
    /// Zero-padded width, or None when the pattern has no placeholder.
    width: Option<usize>,
}

impl OutputPattern {
    pub fn parse(pattern: &str) -> Result<OutputPattern, String> {
        let hash = pattern.find('#');
        let printf = find_printf(pattern);
        match (hash, printf) {
            (Some(_), Some(_)) => {
                Err("use either `#` or `%0Nd` for the frame number, not both".into())
            }
            (Some(at), None) => {
                let run = pattern[at..].chars().take_while(|&c| c == '#').count();
                let rest = &pattern[at + run..];
                if rest.contains('#') {
                    return Err("the output path has more than one run of `#`".into());
                }
                Ok(OutputPattern {
                    prefix: pattern[..at].into(),
                    suffix: rest.into(),
                    width: Some(run),
                })
            }
            (None, Some((at, len, width))) => Ok(OutputPattern {
                prefix: pattern[..at].into(),
                suffix: pattern[at + len..].into(),
                width: Some(width),
            }),
            (None, None) => Ok(OutputPattern {
                prefix: pattern.into(),
                suffix: String::new(),
                width: None,
            }),
        }
    }

    pub fn has_placeholder(&self) -> bool {
        self.width.is_some()
    }

    /// The pattern as `#` runs (`d/sim.####.vti`).
    pub fn text(&self) -> String {
        let hashes = "#".repeat(self.width.unwrap_or(0));
        format!("{}{hashes}{}", self.prefix, self.suffix)
    }

    /// The file name of frame `frame` (negative frames keep their sign before the digits).
    pub fn path(&self, frame: i64) -> PathBuf {
        let number = match self.width {
            None => String::new(),
            Some(w) if frame < 0 => format!("-{:0w$}", frame.unsigned_abs()),
            Some(w) => format!("{frame:0w$}"),
        };
        PathBuf::from(format!("{}{number}{}", self.prefix, self.suffix))
    }
}

impl OutputPattern {
    /// The pattern of a split frame's parts: `tag` before the extension, always EXR
    /// (`out/f.####.png` -> `out/f.####.brick-3-of-8.exr`).
    pub fn for_part(&self, tag: &str) -> OutputPattern {
        let retag = |s: &str| {
            let lower = s.to_ascii_lowercase();
            let stem = if lower.ends_with(".exr") || lower.ends_with(".png") {
                &s[..s.len() - 4]
            } else {
                s
            };
            format!("{stem}{tag}.exr")
        };
        match self.width {
            Some(_) => OutputPattern {
                suffix: retag(&self.suffix),
                ..self.clone()
            },
            None => OutputPattern {
                prefix: retag(&self.prefix),
                ..self.clone()
            },
        }
    }

    /// Where the manifest of a sequence goes: next to the frames, named after the part of
    /// the pattern before the frame number (`out/f.####.exr` -> `out/f.manifest.json`);
    /// `tag` tells shards apart (`out/f.manifest.shard-0-of-4.json`).
    pub fn manifest_path(&self, tag: &str) -> PathBuf {
        let base = if self.has_placeholder() {
            self.prefix.clone()
        } else {
            let p = Path::new(&self.prefix);
            p.with_extension("").to_string_lossy().into_owned()
        };
        let stem = base.trim_end_matches(['.', '_', '-', ' ']);
        let name = if stem.is_empty() || stem.ends_with('/') {
            format!("{stem}manifest{tag}.json")
        } else {
            format!("{stem}.manifest{tag}.json")
        };
        PathBuf::from(name)
    }
}

/// The file format of frames, from the extension of their names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameFormat {
    /// OpenEXR, float R, G, B, A, Z (`.exr`, or no extension).
    Exr,
    /// 8-bit sRGB PNG (`.png`; [`crate::output::png`]).
    Png,
}

impl FrameFormat {
    /// The format `path`'s extension names; an error naming the supported ones otherwise.
    pub fn of(path: &Path) -> Result<FrameFormat, String> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            None | Some("exr") => Ok(FrameFormat::Exr),
            Some("png") => Ok(FrameFormat::Png),
            Some(other) => Err(format!(
                "`.{other}` is not a frame format volbatch writes: name the frames .exr (float \
                 channels, the default) or .png (8-bit sRGB, for quick looks)"
            )),
        }
    }
}

impl OutputPattern {
    /// The format of the frames this pattern names.
    pub fn format(&self) -> Result<FrameFormat, String> {
        FrameFormat::of(&self.path(0))
    }
}

/// `%d` or `%0Nd`: (position, length of the directive, width).
fn find_printf(p: &str) -> Option<(usize, usize, usize)> {
    let at = p.find('%')?;
    let rest = &p[at + 1..];
    let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
    if rest[digits.len()..].starts_with('d') {
        let width = digits.trim_start_matches('0').parse().unwrap_or(1);
        Some((at, digits.len() + 2, width))
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manifest_names() {
        let p = OutputPattern::parse("out/f.####.exr").unwrap();
        assert_eq!(p.manifest_path(""), PathBuf::from("out/f.manifest.json"));
        assert_eq!(
            p.manifest_path(".shard-0-of-4"),
            PathBuf::from("out/f.manifest.shard-0-of-4.json")
        );
        assert_eq!(
            OutputPattern::parse("out/####.exr")
                .unwrap()
                .manifest_path(""),
            PathBuf::from("out/manifest.json")
        );
        assert_eq!(
            OutputPattern::parse("still.exr").unwrap().manifest_path(""),
            PathBuf::from("still.manifest.json")
        );
    }

    #[test]
    fn formats_follow_the_extension() {
        let f = |p: &str| OutputPattern::parse(p).unwrap().format();
        assert_eq!(f("out/f.####.exr"), Ok(FrameFormat::Exr));
        assert_eq!(f("out/f.####.PNG"), Ok(FrameFormat::Png));
        assert_eq!(f("/dev/null"), Ok(FrameFormat::Exr));
        for bad in ["x.jpg", "f.####.tif"] {
            let e = f(bad).unwrap_err();
            assert!(e.contains(".exr") && e.contains(".png"), "{e}");
        }
    }

    #[test]
    fn output_patterns() {
        let p = OutputPattern::parse("out/f.####.exr").unwrap();
        assert_eq!(p.path(7), PathBuf::from("out/f.0007.exr"));
        assert_eq!(p.path(123456), PathBuf::from("out/f.123456.exr"));
        assert_eq!(p.path(-3), PathBuf::from("out/f.-0003.exr"));
        let p = OutputPattern::parse("f_%03d.exr").unwrap();
        assert_eq!(p.path(5), PathBuf::from("f_005.exr"));
        assert_eq!(
            OutputPattern::parse("f%d.exr").unwrap().path(12),
            PathBuf::from("f12.exr")
        );
        let single = OutputPattern::parse("still.exr").unwrap();
        assert!(!single.has_placeholder());
        assert!(OutputPattern::parse("a#b#.exr").is_err());
        assert!(OutputPattern::parse("a#%04d.exr").is_err());
    }
}
