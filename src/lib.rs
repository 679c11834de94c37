//! volbatch: a batch, offline volume renderer. Scene file -> plan -> frames -> EXR.
//!
//! The stages, each depending only on those before it: [`scene`] (TOML mirror),
//! [`plan`] (all I/O and validation), [`anim`] (per-frame parameters), [`render`]
//! (ray casting into a [`film::Film`]), [`output`] (EXR files).

// `!(x > 0.0)` is how this crate rejects NaN together with the out-of-range values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod error;
/// The OpenVDB C shim's bindings (feature `openvdb`).
#[cfg(feature = "openvdb")]
mod ffi;
pub mod scene;
pub mod sequence;
pub mod shade;
pub mod volume;

pub use error::{Error, ErrorKind, Result};
pub mod accel;
pub mod anim;
pub mod bench;
pub mod camera;
pub mod cli;
pub mod clip;
pub mod converge;
pub mod diff;
pub mod farm;
pub mod film;
pub mod integrate;
pub mod job;
pub mod lanes;
pub mod manifest;
pub mod output;
pub mod overlay;
pub mod plan;
pub mod prep_bench;
pub mod preview;
pub mod preview_render;
pub mod progress;
pub mod render;
pub mod scatter;
pub mod track;
pub mod transfer;
pub mod vtkcompat;
pub mod write_bench;
