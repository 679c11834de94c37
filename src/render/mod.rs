//! The renderer: a frame's rays through a volume into a [`film::Film`].

pub mod camera;
pub mod clip;
pub mod film;
pub mod integrate;
pub mod kernel;
pub mod overlay;
pub mod preview;
pub mod scatter;
pub mod shade;
pub mod skip;
mod trace;
pub mod vtk;

pub use trace::*;
