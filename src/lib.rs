//! volbatch: a batch, offline volume renderer. Scene file -> plan -> frames -> EXR.
//!
//! Data flows `scene` (the TOML mirror) -> [`plan`] (all I/O and checks) -> [`anim`] (each
//! frame's parameters) -> [`render`] (rays into a [`render::film::Film`]) -> [`output`]
//! (EXR files), driven by [`job`]. The modules are layered from the bottom: [`error`] and
//! [`simd`]; [`atomic`], [`memory`] and [`transfer`]; [`volume`]; [`render`]; [`output`]; [`anim`]; [`scene`];
//! [`plan`]; [`job`] and [`tools`]; [`cli`]. Each imports only from layers below it
//! (`tests/suite/layers.rs` checks it; docs/design.md says why).

// `!(x > 0.0)` is how this crate rejects NaN together with the out-of-range values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod atomic;
pub mod error;
/// The OpenVDB C shim's bindings (feature `openvdb`).
#[cfg(feature = "openvdb")]
mod ffi;
pub mod memory;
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
