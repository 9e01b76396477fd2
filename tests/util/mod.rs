//! Shared helpers for the integration tests: the independent oracle, the
//! mock autopilots, and a runner for the real `riskplan` executable.

pub mod oracle;
pub mod real;
pub mod sitl;

use std::path::PathBuf;
use std::process::{Command, Output};

/// Runs the built `riskplan` binary with `args`.
pub fn riskplan(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_riskplan")).args(args).output().expect("run riskplan")
}

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}
