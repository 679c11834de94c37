//! The tools beside rendering: `diff`, `png`, `info`, `converge`, `bench`.

pub mod bench;
pub mod converge;
pub mod diff;
pub mod info;
pub mod png;
