//! What the command-line tests share: the program, the shipped grids and
//! a scratch folder per test.

// each test binary uses some of these helpers, not all
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// The `cbdo` program built for these tests.
pub fn cbdo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cbdo"))
}

/// The shipped grids (`data/grids`).
pub fn grids() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/grids")
}

/// A fresh scratch folder for the test `name` of the suite `suite`.
pub fn tmp(suite: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cbdo-{suite}-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}
