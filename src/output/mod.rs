//! Output files: EXR frames and the job's manifest.

mod exr;
pub mod manifest;

pub use exr::*;
