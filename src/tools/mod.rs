//! The tools beside rendering: `diff`, `png`, `converge`, `bench`.

pub mod bench;
pub mod converge;
pub mod diff;
pub mod png;
