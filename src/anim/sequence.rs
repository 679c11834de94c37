//! Time-varying volume data: which file each frame shows.
//!
//! ```toml
//! [volume]
//! source = "data/sim.####.vti"   # `#` run or `%04d`: the file number, zero-padded
//! # sources = ["a.vti", "b.vti"] # or an explicit list, numbered from 0
//! frame_offset = 0               # file number of frame 0
//! frame_step = 1.0               # file numbers per frame (0.5: each file shows for 2 frames)
//! ```
//!
//! Frame f shows file number `frame_offset + floor(f * frame_step)`. The planner resolves the
//! keys into a [`VolumeSequence`]; the job loads a file only when a frame needs
//! it and keeps it while consecutive frames share it.

use crate::error::{Error, Result};
use crate::output::OutputPattern;
use std::path::PathBuf;

#[derive(Clone, Debug, PartialEq)]
pub enum SequenceFiles {
    /// A path with a frame-number placeholder (resolved against the scene's directory).
    Pattern(OutputPattern),
    /// An explicit list; file number n is the n-th entry.
    List(Vec<PathBuf>),
}

#[derive(Clone, Debug, PartialEq)]
pub struct VolumeSequence {
    pub files: SequenceFiles,
    pub frame_offset: i64,
    pub frame_step: f64,
}

impl VolumeSequence {
    /// The file number frame `frame` shows.
    pub fn file_number(&self, frame: i64) -> i64 {
        // The tiny bias keeps exact products like 3 * (1/3) from flooring to 0.
        self.frame_offset + (frame as f64 * self.frame_step + 1e-9).floor() as i64
    }

    /// The path of file number `n`, or None past the end of a list.
    pub fn path(&self, n: i64) -> Option<PathBuf> {
        match &self.files {
            SequenceFiles::Pattern(p) => Some(p.path(n)),
            SequenceFiles::List(l) => usize::try_from(n).ok().and_then(|i| l.get(i)).cloned(),
        }
    }

    pub fn path_of_frame(&self, frame: i64) -> Option<PathBuf> {
        self.path(self.file_number(frame))
    }

    /// Checks that every frame has a file and that the file exists: a frame past the end
    /// of `sources` is a usage error (exit 2), a missing file an input error (exit 3).
    pub fn check_frames(&self, frames: &[i64]) -> Result<()> {
        let mut missing: Vec<(i64, PathBuf)> = Vec::new();
        for &f in frames {
            let n = self.file_number(f);
            match self.path(n) {
                None => {
                    return Err(Error::usage(format!(
                        "frame {f} needs volume file number {n}, but `sources` lists {} files",
                        match &self.files {
                            SequenceFiles::List(l) => l.len(),
                            SequenceFiles::Pattern(_) => 0,
                        }
                    )))
                }
                Some(p) if !p.is_file() && !missing.iter().any(|(_, q)| *q == p) => {
                    missing.push((n, p))
                }
                Some(_) => {}
            }
        }
        let Some(first) = missing.first() else {
            return Ok(());
        };
        // Every missing file: by name when few, else a pattern's numbers as runs.
        let names = || {
            missing
                .iter()
                .map(|(_, p)| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        };
        let listed = match &self.files {
            SequenceFiles::Pattern(p) if missing.len() > 10 => {
                let mut numbers: Vec<i64> = missing.iter().map(|m| m.0).collect();
                numbers.sort_unstable();
                format!(
                    "{} numbered {}",
                    p.text(),
                    crate::anim::frames::runs(&numbers, usize::MAX)
                )
            }
            _ => names(),
        };
        Err(Error::input(
            &first.1,
            format!(
                "{} volume file(s) the frames need are missing: {listed}",
                missing.len()
            ),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_map_to_file_numbers() {
        let s = VolumeSequence {
            files: SequenceFiles::Pattern(OutputPattern::parse("d/sim.####.vti").unwrap()),
            frame_offset: 10,
            frame_step: 0.5,
        };
        let numbers: Vec<i64> = (0..5).map(|f| s.file_number(f)).collect();
        assert_eq!(numbers, [10, 10, 11, 11, 12]);
        assert_eq!(s.path_of_frame(3), Some(PathBuf::from("d/sim.0011.vti")));
        let third = VolumeSequence {
            frame_step: 1.0 / 3.0,
            frame_offset: 0,
            ..s.clone()
        };
        assert_eq!(
            (0..7).map(|f| third.file_number(f)).collect::<Vec<_>>(),
            [0, 0, 0, 1, 1, 1, 2]
        );
        let list = VolumeSequence {
            files: SequenceFiles::List(vec!["a".into(), "b".into()]),
            frame_offset: 0,
            frame_step: 1.0,
        };
        assert_eq!(list.path_of_frame(1), Some(PathBuf::from("b")));
        assert_eq!(list.path_of_frame(2), None);
        assert!(list
            .check_frames(&[0, 2])
            .unwrap_err()
            .message
            .contains("frame 2 needs volume file number 2"));
    }

    /// Every missing file is named: by name when there are few, else by number.
    #[test]
    fn all_missing_files_are_listed() {
        let s = VolumeSequence {
            files: SequenceFiles::Pattern(OutputPattern::parse("/no/such/sim.####.vti").unwrap()),
            frame_offset: 0,
            frame_step: 1.0,
        };
        let few = s.check_frames(&[0, 1, 2]).unwrap_err().message;
        assert!(
            few.ends_with("3 volume file(s) the frames need are missing: /no/such/sim.0000.vti, /no/such/sim.0001.vti, /no/such/sim.0002.vti"),
            "{few}"
        );
        let frames: Vec<i64> = (0..40).chain(50..60).collect();
        let many = s.check_frames(&frames).unwrap_err().message;
        assert!(
            many.ends_with("50 volume file(s) the frames need are missing: /no/such/sim.####.vti numbered 0-39, 50-59"),
            "{many}"
        );
    }
}
