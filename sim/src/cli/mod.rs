//! The subcommands of `docksim`, one module each: the command's clap arguments and its
//! `run`. The arguments that several commands share, and the helpers they all use, are in
//! [`common`]. These modules belong to the binary (declared from `main.rs`), not to the
//! `sim` library.

pub mod adapters;
pub mod batch;
pub mod check;
pub mod common;
pub mod compare;
pub mod cpu;
pub mod dataset;
pub mod locate;
pub mod merge;
pub mod render;
pub mod run;
pub mod step_response;
