//! volbatch: a batch, offline volume renderer. Scene file -> plan -> frames -> EXR.
//!
//! The stages, each depending only on those before it: [`scene`] (TOML mirror),
//! [`plan`] (all I/O and validation), [`anim`] (per-frame parameters), [`render`]
//! (ray casting into a [`render::film::Film`]), [`output`] (EXR files).

// `!(x > 0.0)` is how this crate rejects NaN together with the out-of-range values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod error;
/// The OpenVDB C shim's bindings (feature `openvdb`).
#[cfg(feature = "openvdb")]
mod ffi;
pub mod simd;
pub mod transfer;
pub mod volume;

pub mod render;

pub mod output;

pub mod anim;

pub mod scene;

pub mod plan;

pub mod job;
pub mod tools;

pub mod cli;

pub use error::{Error, ErrorKind, Result};
