//! Render-farm conventions: frame strings (Deadline/OpenJD style) and output file names
//! (`#` runs are zero-padded frame numbers, as in Blender; `%04d` also accepted).

use std::path::PathBuf;

/// Parses a frame string: comma-separated items, each `N`, `A-B`, `A-BxS` or `A-B:S`
/// (every S-th frame from A to B inclusive; B < A counts down). Duplicates are dropped,
/// keeping the first occurrence.
pub fn parse_frames(s: &str) -> Result<Vec<i64>, String> {
    let mut frames = Vec::new();
    let mut seen = std::collections::HashSet::new();
    if s.trim().is_empty() {
        return Err("the frame list is empty".to_string());
    }
    for item in s.split(',') {
        let item = item.trim();
        let bad = |why: &str| {
            format!("bad frame item `{item}`: {why} (write e.g. `1-100`, `1-100x5`, `1,5,10-20`, `0-99:2`)")
        };
        let (range, step) = match item.find(['x', ':']) {
            Some(at) => (&item[..at], Some(&item[at + 1..])),
            None => (item, None),
        };
        let (first, last) = split_range(range).ok_or_else(|| bad("not a number or range"))?;
        let step: i64 = match step {
            None => 1,
            Some(st) => st
                .trim()
                .parse()
                .map_err(|_| bad("the step is not a whole number"))?,
        };
        if step <= 0 {
            return Err(bad("the step must be positive"));
        }
        if step != 1 && first == last && !range.contains('-') {
            return Err(bad("a step needs a range"));
        }
        let count = (last - first).unsigned_abs() / step as u64 + 1;
        if count > 10_000_000 {
            return Err(bad("more than 10 million frames"));
        }
        let dir = if last >= first { 1 } else { -1 };
        for n in 0..count as i64 {
            let f = first + dir * n * step;
            if seen.insert(f) {
                frames.push(f);
            }
        }
    }
    Ok(frames)
}

/// `A` or `A-B` with optionally negative numbers (`-5--1`).
fn split_range(s: &str) -> Option<(i64, i64)> {
    let s = s.trim();
    let body_start = usize::from(s.starts_with('-'));
    match s[body_start..].find('-') {
        None => s.parse().ok().map(|a| (a, a)),
        Some(at) => {
            let at = at + body_start;
            Some((
                s[..at].trim().parse().ok()?,
                s[at + 1..].trim().parse().ok()?,
            ))
        }
    }
}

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
    fn frame_strings() {
        assert_eq!(parse_frames("1-5").unwrap(), vec![1, 2, 3, 4, 5]);
        assert_eq!(parse_frames("1-10x5").unwrap(), vec![1, 6]);
        assert_eq!(parse_frames("0-9:3").unwrap(), vec![0, 3, 6, 9]);
        assert_eq!(parse_frames("1,5,10-12").unwrap(), vec![1, 5, 10, 11, 12]);
        assert_eq!(parse_frames("3-1").unwrap(), vec![3, 2, 1]);
        assert_eq!(parse_frames("-2-0").unwrap(), vec![-2, -1, 0]);
        assert_eq!(parse_frames("1-3,2-4").unwrap(), vec![1, 2, 3, 4]);
        assert_eq!(parse_frames(" 7 ").unwrap(), vec![7]);
        for bad in ["", "a", "1-", "1-5x0", "1-5x-2", "1-5xq", "1,,2", "5x2"] {
            assert!(parse_frames(bad).is_err(), "{bad:?} should be rejected");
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
