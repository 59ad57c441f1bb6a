//! System tests for canjoint: they cross crates and processes.
//!
//! Helpers: [`binary`] builds a workspace binary once per test process and returns its path
//! (a test of this crate cannot use `CARGO_BIN_EXE_` of other packages), and [`Child`] kills
//! the process it started, by PID, when dropped.

use std::path::PathBuf;
use std::process::Command;
use std::sync::{Mutex, OnceLock};

/// Builds `bin` of `package` (debug profile) once and returns the executable's path.
pub fn binary(package: &str, bin: &str) -> PathBuf {
    static BUILT: OnceLock<Mutex<Vec<(String, PathBuf)>>> = OnceLock::new();
    let built = BUILT.get_or_init(|| Mutex::new(Vec::new()));
    let mut built = built.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, path)) = built.iter().find(|(name, _)| name == bin) {
        return path.clone();
    }
    let status = Command::new(env!("CARGO"))
        .args(["build", "--quiet", "-p", package, "--bin", bin])
        .status()
        .unwrap_or_else(|e| panic!("cannot run cargo build for {bin}: {e}"));
    assert!(
        status.success(),
        "cargo build -p {package} --bin {bin} failed"
    );
    // The test executable lives in target/debug/deps; binaries one level up.
    let exe = std::env::current_exe().expect("test executable path");
    let path = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("target/debug")
        .join(bin);
    assert!(path.exists(), "{} not found after building", path.display());
    built.push((bin.to_owned(), path.clone()));
    path
}

/// A child process that is killed (by its PID) and reaped when dropped.
#[derive(Debug)]
pub struct Child(pub std::process::Child);

impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}
