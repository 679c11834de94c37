//! Render-farm conventions of a job: splitting its frames into shards (`--shard I/N`, round
//! robin) or chunks (`--chunk I/N`, contiguous), the `--resume` test of whether a frame on
//! disk is complete, the check that the output folders can be written before the first
//! frame, and the removal of temporary files a killed run left.

use crate::error::{Error, Result};
use crate::output::{
    read_exr, FrameFormat, OutputPattern, ATTR_FRAME, ATTR_PARTIAL, ATTR_SCENE_HASH,
};
use std::path::{Path, PathBuf};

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
/// right size, its header has the scene hash and frame number given, and it is not a
/// preview's pass before the last ([`ATTR_PARTIAL`]).
/// A `.png` frame's text chunks hold the same attributes.
pub fn frame_is_complete(path: &Path, scene_hash: &str, frame: i64, size: (u32, u32)) -> bool {
    if !path.is_file() {
        return false;
    }
    let read = match FrameFormat::of(path) {
        Ok(FrameFormat::Png) => crate::output::png::read_info(path),
        _ => read_exr(path).map(|img| (img.width, img.height, img.attributes)),
    };
    match read {
        Ok((width, height, attributes)) => {
            attributes.get(ATTR_SCENE_HASH).map(String::as_str) == Some(scene_hash)
                && attributes.get(ATTR_FRAME) == Some(&(frame as f64).to_string())
                && (width, height) == (size.0 as usize, size.1 as usize)
                && !attributes.contains_key(ATTR_PARTIAL)
        }
        Err(_) => false,
    }
}

/// The folder of a frame file, as the terminal summary names it (`out/shot/`).
pub fn folder_of(path: &Path) -> String {
    match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(d) => format!("{}/", d.display()),
        None => "./".to_string(),
    }
}

/// Makes the folder of every frame in `paths` and writes a probe file there (through
/// [`crate::atomic::write_file`], then removed), so that an output that cannot be written
/// fails before anything renders. The error says that nothing was rendered.
pub fn probe_output_dirs(paths: &[PathBuf]) -> Result<()> {
    let mut seen: Vec<PathBuf> = Vec::new();
    for path in paths {
        let dir = match path.parent().filter(|d| !d.as_os_str().is_empty()) {
            Some(d) => d.to_path_buf(),
            None => PathBuf::from("."),
        };
        // A frame that is a directory (or a socket) is refused here too.
        if std::fs::metadata(path).is_ok_and(|m| m.is_dir()) {
            return Err(Error::output(
                path,
                "cannot write the frame: is a directory, not a file; no frame was rendered",
            ));
        }
        // A device or a FIFO is written in place: its folder is not written.
        use std::os::unix::fs::FileTypeExt;
        let stream = std::fs::metadata(path)
            .is_ok_and(|m| m.file_type().is_char_device() || m.file_type().is_fifo());
        if stream || seen.contains(&dir) {
            continue;
        }
        let probe = dir.join(format!(".volbatch-probe-{}", std::process::id()));
        crate::atomic::write_file(&probe, |tmp| {
            std::fs::write(tmp, b"volbatch").map_err(|e| e.to_string())
        })
        .map_err(|m| {
            Error::output(
                &dir,
                format!("cannot write frames in this folder: {m}; no frame was rendered"),
            )
        })?;
        let _ = std::fs::remove_file(&probe);
        seen.push(dir);
    }
    Ok(())
}

/// Removes the temporary frame files that a killed run left for frames of this job (those
/// whose writer is gone: [`crate::atomic::stale_temporaries`]), wherever that run was.
/// Returns how many were removed. Final frame names are never partial, so only these remain.
pub fn remove_stale_temps(pattern: &OutputPattern, frames: &[i64]) -> usize {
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
    dirs.iter()
        .flat_map(|(dir, names)| crate::atomic::stale_temporaries(dir, names))
        .filter(|p| std::fs::remove_file(p).is_ok())
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anim::frames::parse_frames;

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
        let old = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
        let make = |name: &str| {
            let p = dir.join(name);
            let f = std::fs::File::create(&p).unwrap();
            f.set_modified(old).unwrap();
            (p, f)
        };
        let (dead, _) = make(".f.0001.exr.k3j2h1.tmp");
        let (live, live_file) = make(".f.0002.exr.q8w7e6.tmp");
        live_file.lock().unwrap();
        let (other, _) = make(".g.0001.exr.k3j2h1.tmp");
        assert_eq!(remove_stale_temps(&pattern, &[1, 2, 3]), 1);
        assert!(!dead.exists() && live.exists() && other.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
