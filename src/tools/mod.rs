//! The tools beside rendering: `diff`, `png`, `info`, `converge`, `bench`, `composite`.

pub mod bench;
pub mod composite;
pub mod converge;
pub mod diff;
pub mod info;
pub mod png;
