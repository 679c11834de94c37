//! Integration tests: one binary, a module per area.

mod bricks;
mod cli;
mod common;
mod docs;
mod farm;
mod first_look;
mod fuzz;
mod layers;
mod mitsuba;
mod multiple_scattering;
mod multiple_scattering_files;
mod multiple_scattering_surfaces;
mod optical_models;
mod overlays;
mod paged;
mod plan_checks;
mod preview;
mod render_closed_form;
mod scattering;
mod special_outputs;
mod stability;
#[cfg(feature = "openvdb")]
mod vdb;
mod vector_kernel;
mod vtk_compat;
mod vtk_io;
mod vtk_reference;
