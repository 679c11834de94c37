//! Output files: frames (EXR, or PNG for quick looks) and the job's manifest.

mod exr;
pub mod manifest;
mod pattern;
pub mod png;

pub use exr::*;
pub use pattern::{FrameFormat, OutputPattern};

use crate::error::{Error, Result};
use crate::render::film::Film;
use std::path::Path;

/// A frame encoded in its file's format, ready to be written.
pub enum Encoded {
    /// Boxed: the encoder's state is a few KiB, a PNG's bytes a `Vec`.
    Exr(Box<EncodedFrame>),
    Png(Vec<u8>),
}

impl Encoded {
    /// Encodes `film` with `meta`'s header in `format`.
    pub fn new(
        film: &Film,
        meta: &FrameMeta,
        format: FrameFormat,
    ) -> std::result::Result<Encoded, String> {
        Ok(match format {
            FrameFormat::Exr => Encoded::Exr(Box::new(encode_frame(film, meta)?)),
            FrameFormat::Png => Encoded::Png(png::encode_frame(film, meta)?),
        })
    }

    /// Writes the file to `path` whole (a temporary file renamed into place, or in place
    /// for a device or FIFO), creating its directory.
    pub fn write(self, path: &Path) -> Result<()> {
        match self {
            Encoded::Exr(e) => e.write(path),
            Encoded::Png(bytes) => png::write_bytes(path, &bytes),
        }
    }
}

/// Writes `film` to `path` in the format its extension names ([`FrameFormat::of`]).
pub fn write_frame(path: &Path, film: &Film, meta: &FrameMeta) -> Result<()> {
    let format =
        FrameFormat::of(path).map_err(|m| Error::usage(format!("{}: {m}", path.display())))?;
    Encoded::new(film, meta, format)
        .map_err(|m| Error::output(path, format!("cannot encode: {m}")))?
        .write(path)
}
