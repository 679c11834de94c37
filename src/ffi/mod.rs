//! The C shim over OpenVDB (`vdb_shim.h` / `vdb_shim.cpp`, compiled by build.rs with the
//! `openvdb` feature) and its bindgen output. Only `volume::vdb` uses these; every function
//! returns a status code and a message instead of letting a C++ exception cross into Rust.
#![allow(
    non_camel_case_types,
    non_snake_case,
    non_upper_case_globals,
    dead_code,
    clippy::all
)]

include!(concat!(env!("OUT_DIR"), "/vdb_bindings.rs"));
