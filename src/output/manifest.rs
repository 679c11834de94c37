//! The per-sequence manifest: a JSON file next to the frames recording what a job made
//! and how (frames, file and pixel hashes, timings, settings, scene hash), written
//! atomically at the end of every job -- also after failures and interruptions.
//!
//! Name: `<pattern prefix>.manifest[.shard-I-of-N].json` (see `OutputPattern::manifest_path`),
//! so the tasks of a job array never write the same manifest.
//!
//! Two hashes per frame: `file_sha256` (the EXR file's bytes, which include the render time
//! in the header, so they differ between runs) and `pixels_sha256` (the R, G, B, A, Z planes
//! as little-endian f32, row-major, in that order: equal exactly when the pixels are
//! bit-identical; `volbatch pixel-hash FILE` prints it for any frame).

use crate::error::{Error, Result};
use crate::output::{read_exr, write_atomically};
use crate::render::film::Film;
use serde::Serialize;
use sha2::{Digest, Sha256};
use std::path::Path;

/// One frame's entry.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct FrameEntry {
    pub frame: i64,
    pub file: String,
    /// `rendered`, `skipped` (already complete, `--resume`), `failed`, or `not-rendered`
    /// (the job stopped before it).
    pub status: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file_sha256: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pixels_sha256: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub volume: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

#[derive(Clone, Debug, Serialize)]
pub struct Manifest {
    pub volbatch: &'static str,
    pub scene: String,
    pub scene_hash: String,
    /// Seconds since the Unix epoch when the job finished.
    pub finished_unix: u64,
    pub command: Vec<String>,
    pub settings: serde_json::Value,
    pub split: Option<String>,
    pub frames: Vec<FrameEntry>,
    pub summary: serde_json::Value,
}

impl Manifest {
    pub fn write(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| Error::output(path, format!("cannot encode the manifest: {e}")))?;
        write_atomically(path, |tmp| {
            std::fs::write(tmp, text + "\n").map_err(|e| e.to_string())
        })
    }
}

fn hex(d: impl AsRef<[u8]>) -> String {
    d.as_ref().iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of planes given as f32 slices, in order.
fn planes_hash<'a>(planes: impl IntoIterator<Item = &'a [f32]>) -> String {
    let mut h = Sha256::new();
    for plane in planes {
        for v in plane {
            h.update(v.to_le_bytes());
        }
    }
    hex(h.finalize())
}

/// The pixel hash of a film (R, G, B, A, Z).
pub fn film_pixels_hash(film: &Film) -> String {
    let planes = [
        film.channel(0),
        film.channel(1),
        film.channel(2),
        film.channel(3),
        film.depth(),
    ];
    planes_hash(planes.iter().map(Vec::as_slice))
}

/// The pixel hash of an EXR frame on disk (its R, G, B, A, Z channels).
pub fn exr_pixels_hash(path: &Path) -> Result<String> {
    let img = read_exr(path)?;
    let mut planes = Vec::new();
    for c in ["R", "G", "B", "A", "Z"] {
        planes.push(
            img.channel(c)
                .ok_or_else(|| Error::input(path, format!("no channel {c}")))?,
        );
    }
    Ok(planes_hash(planes))
}

/// SHA-256 of a file's bytes.
pub fn file_hash(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| Error::input(path, e))?;
    Ok(hex(Sha256::digest(&bytes)))
}
