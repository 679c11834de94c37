//! Render-farm conventions: frame strings (Deadline/OpenJD style), output file names
//! (`#` runs are zero-padded frame numbers, as in Blender; `%04d` also accepted), splitting a
//! job's frames into shards (`--shard I/N`, round robin) or chunks (`--chunk I/N`,
//! contiguous), and the `--resume` test of whether a frame on disk is complete.
//! Everything here is pure except [`frame_is_complete`], which reads a file.

use crate::output::{read_exr, ATTR_FRAME, ATTR_SCENE_HASH};
use std::path::{Path, PathBuf};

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

impl OutputPattern {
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

/// How a job's frames are split between farm tasks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Split {
    /// Task `index` of `count` renders the frames at positions p with p mod count == index
    /// (round robin: every task gets early and late frames).
    Shard { index: usize, count: usize },
    /// Task `index` of `count` renders one contiguous run of frames (sizes differ by at
    /// most one).
    Chunk { index: usize, count: usize },
}

impl Split {
    /// The frames of `frames` this task renders, in their order.
    pub fn select(self, frames: &[i64]) -> Vec<i64> {
        match self {
            Split::Shard { index, count } => frames
                .iter()
                .enumerate()
                .filter(|(p, _)| p % count == index)
                .map(|(_, &f)| f)
                .collect(),
            Split::Chunk { index, count } => {
                let n = frames.len();
                frames[index * n / count..(index + 1) * n / count].to_vec()
            }
        }
    }

    /// `-shard-I-of-N` / `-chunk-I-of-N`, for file names.
    pub fn tag(self) -> String {
        match self {
            Split::Shard { index, count } => format!(".shard-{index}-of-{count}"),
            Split::Chunk { index, count } => format!(".chunk-{index}-of-{count}"),
        }
    }
}

/// Parses `I/N` (0 <= I < N). `slurm` reads the task of a Slurm job array from the
/// environment (through `env`): I = SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN,
/// N = SLURM_ARRAY_TASK_COUNT.
pub fn parse_split_index(
    s: &str,
    env: impl Fn(&str) -> Option<String>,
) -> Result<(usize, usize), String> {
    if s.trim() == "slurm" {
        let get = |k: &str| -> Result<i64, String> {
            let v = env(k).ok_or_else(|| format!("`slurm` needs {k} in the environment (run it inside a job array: sbatch --array=0-N)"))?;
            v.trim()
                .parse()
                .map_err(|_| format!("{k}={v} is not a whole number"))
        };
        let id = get("SLURM_ARRAY_TASK_ID")?;
        let count = get("SLURM_ARRAY_TASK_COUNT")?;
        let min = env("SLURM_ARRAY_TASK_MIN").map_or(Ok(0), |_| get("SLURM_ARRAY_TASK_MIN"))?;
        let step = env("SLURM_ARRAY_TASK_STEP").map_or(Ok(1), |_| get("SLURM_ARRAY_TASK_STEP"))?;
        if step != 1 {
            return Err(format!(
                "the job array has step {step}; use a contiguous array such as --array=0-{}",
                count - 1
            ));
        }
        let index = id - min;
        if index < 0 || count <= 0 || index >= count {
            return Err(format!(
                "task {id} (min {min}) is outside an array of {count} tasks; use --array=0-{}",
                count - 1
            ));
        }
        return Ok((index as usize, count as usize));
    }
    let bad = || format!("`{s}`: write I/N with 0 <= I < N, e.g. 0/4, or `slurm`");
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let i: usize = i.trim().parse().map_err(|_| bad())?;
    let n: usize = n.trim().parse().map_err(|_| bad())?;
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

/// True when `path` is a finished frame of this job: it exists, reads as an EXR of the
/// right size, and its header has the scene hash and frame number given.
pub fn frame_is_complete(path: &Path, scene_hash: &str, frame: i64, size: (u32, u32)) -> bool {
    if !path.is_file() {
        return false;
    }
    match read_exr(path) {
        Ok(img) => {
            img.attributes.get(ATTR_SCENE_HASH).map(String::as_str) == Some(scene_hash)
                && img.attributes.get(ATTR_FRAME) == Some(&(frame as f64).to_string())
                && (img.width, img.height) == (size.0 as usize, size.1 as usize)
        }
        Err(_) => false,
    }
}

/// Removes temporary frame files (`<frame file>.tmp-<pid>`, src/output.rs) that a killed
/// process left for frames of this job: those whose process is gone (Linux: no /proc/<pid>).
/// Returns how many were removed. Final frame names are never partial, so only these remain.
pub fn remove_stale_temps(pattern: &OutputPattern, frames: &[i64]) -> usize {
    let proc_fs = Path::new("/proc/self").exists();
    let mut dirs: Vec<(PathBuf, Vec<String>)> = Vec::new();
    for &f in frames {
        let path = pattern.path(f);
        let dir = path.parent().map_or(PathBuf::from("."), |d| {
            if d.as_os_str().is_empty() {
                PathBuf::from(".")
            } else {
                d.to_path_buf()
            }
        });
        let name = path
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned();
        match dirs.iter_mut().find(|(d, _)| *d == dir) {
            Some((_, names)) => names.push(name),
            None => dirs.push((dir, vec![name])),
        }
    }
    let mut removed = 0;
    for (dir, names) in dirs {
        let names: std::collections::HashSet<String> = names.into_iter().collect();
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in entries.flatten() {
            let file = entry.file_name().to_string_lossy().into_owned();
            let Some((frame_name, pid)) = file.rsplit_once(".tmp-") else {
                continue;
            };
            let Ok(pid) = pid.parse::<u32>() else {
                continue;
            };
            let alive = !proc_fs || Path::new(&format!("/proc/{pid}")).exists();
            if names.contains(frame_name) && !alive && std::fs::remove_file(entry.path()).is_ok() {
                removed += 1;
            }
        }
    }
    removed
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
    fn frame_string_errors_say_what_to_write() {
        let e = parse_frames("1-5x0").unwrap_err();
        assert!(
            e.contains("bad frame item `1-5x0`: the step must be positive"),
            "{e}"
        );
        assert!(parse_frames("").unwrap_err().contains("empty"));
        assert!(parse_frames("5x2")
            .unwrap_err()
            .contains("a step needs a range"));
        assert!(parse_frames("0-99999999")
            .unwrap_err()
            .contains("10 million"));
    }

    #[test]
    fn shards_cover_every_frame_once() {
        let frames = parse_frames("1-23,40-50x3").unwrap();
        for n in 1..=7 {
            let mut all: Vec<i64> = (0..n)
                .flat_map(|i| Split::Shard { index: i, count: n }.select(&frames))
                .collect();
            let mut chunks: Vec<i64> = (0..n)
                .flat_map(|i| Split::Chunk { index: i, count: n }.select(&frames))
                .collect();
            assert_eq!(chunks, frames, "chunks keep the order, n = {n}");
            all.sort();
            chunks.sort();
            assert_eq!(all, chunks, "n = {n}");
        }
        assert_eq!(
            Split::Shard { index: 1, count: 3 }.select(&[0, 1, 2, 3, 4, 5, 6]),
            [1, 4]
        );
        assert_eq!(
            Split::Chunk { index: 1, count: 3 }.select(&[0, 1, 2, 3, 4, 5, 6]),
            [2, 3]
        );
    }

    #[test]
    fn split_indices_and_slurm_environment() {
        let none = |_: &str| None;
        assert_eq!(parse_split_index("2/5", none), Ok((2, 5)));
        for bad in ["5/5", "1", "a/2", "0/0", "-1/3"] {
            assert!(parse_split_index(bad, none).is_err(), "{bad}");
        }
        let env = |vars: &'static [(&'static str, &'static str)]| {
            move |k: &str| vars.iter().find(|v| v.0 == k).map(|v| v.1.to_string())
        };
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_MIN", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ]);
        assert_eq!(parse_split_index("slurm", slurm), Ok((1, 3)));
        assert!(parse_split_index("slurm", none)
            .unwrap_err()
            .contains("SLURM_ARRAY_TASK_ID"));
        let stepped = env(&[
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
        ]);
        assert!(parse_split_index("slurm", stepped)
            .unwrap_err()
            .contains("step 2"));
    }

    #[test]
    fn stale_temporary_frames_are_removed_live_ones_kept() {
        let dir = std::env::temp_dir().join(format!("volbatch-stale-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let pattern = OutputPattern::parse(&format!("{}/f.####.exr", dir.display())).unwrap();
        let dead = dir.join("f.0001.exr.tmp-4000000000");
        let live = dir.join(format!("f.0002.exr.tmp-{}", std::process::id()));
        let other = dir.join("g.0001.exr.tmp-4000000000");
        for p in [&dead, &live, &other] {
            std::fs::write(p, b"partial").unwrap();
        }
        assert_eq!(remove_stale_temps(&pattern, &[1, 2, 3]), 1);
        assert!(!dead.exists() && live.exists() && other.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn manifest_names() {
        let p = OutputPattern::parse("out/f.####.exr").unwrap();
        assert_eq!(p.manifest_path(""), PathBuf::from("out/f.manifest.json"));
        assert_eq!(
            p.manifest_path(&Split::Shard { index: 0, count: 4 }.tag()),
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
