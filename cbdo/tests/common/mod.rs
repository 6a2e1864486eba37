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

/// A scratch folder, removed with everything in it when dropped (also when
/// the test fails).
pub struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for Scratch {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A fresh scratch folder for the test `name` of the suite `suite`,
/// removed when the returned guard is dropped: keep it for as long as the
/// folder is used.
pub fn tmp(suite: &str, name: &str) -> Scratch {
    let d = std::env::temp_dir().join(format!("cbdo-{suite}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    Scratch(d)
}
