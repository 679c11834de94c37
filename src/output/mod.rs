//! Output files: EXR frames and the job's manifest.

mod exr;
pub mod manifest;
mod pattern;

pub use exr::*;
pub use pattern::OutputPattern;
