//! System tests for canjoint: they cross crates and processes.
//!
//! Helpers: [`binary`] builds a workspace binary once per test process and returns its path
//! (a test of this crate cannot use `CARGO_BIN_EXE_` of other packages), and [`Child`] kills
//! the process it started, by PID, when dropped.
//!
//! For the multi-process runs of the real `gateway` against the real `sim-node`:
//! [`process`] (bounded waits, signals, exclusive wall-clock slot, scratch directories),
//! [`lines`] (a child's stdout read line by line, without blocking it),
//! [`sim_node`] (a sim-node on a transport: socketcand on 127.0.0.1 or SocketCAN),
//! [`gateway`] (one gateway run and its JSON, exit code and stderr), [`records`] (the
//! `--candump` and `--record` files read back and checked) and [`scenarios`] (the checks
//! themselves, shared by the socketcand tests and the `vcan_tests` variants), [`observer`]
//! (a second socketcand client that records what the drive did) and [`cli`] (short runs
//! that must end by themselves: bad input, parse errors), [`node`] (the Foxglove test client
//! in Node.js). [`python_reference`] runs one of the
//! independent Python references in `tests/python/` (JSON in, JSON out).
//!
//! ```
//! use canjoint_system_tests::records::parse_candump;
//!
//! let log = "(0.001000) vcan0 00E#0000803F\n";
//! let frames = parse_candump(log).unwrap();
//! assert_eq!((frames.len(), frames[0].frame.id().raw()), (1, 0x00E));
//! ```

pub mod cli;
pub mod gateway;
pub mod lines;
pub mod node;
pub mod observer;
pub mod process;
pub mod python_reference;
pub mod records;
pub mod scenarios;
pub mod serve;
pub mod sim_node;

use std::path::PathBuf;
use std::process::Command;
use std::sync::{Mutex, OnceLock};

/// Where prebuilt binaries are taken from instead of building them (the vcan test VM, which
/// has no cargo, sets it).
pub const BIN_DIR_VAR: &str = "CANJOINT_BIN_DIR";

/// Builds `bin` of `package` (debug profile) once and returns the executable's path; where
/// [`BIN_DIR_VAR`] names a directory, its `bin` instead, unbuilt.
pub fn binary(package: &str, bin: &str) -> PathBuf {
    if let Some(dir) = std::env::var_os(BIN_DIR_VAR) {
        let path = PathBuf::from(dir).join(bin);
        assert!(
            path.exists(),
            "{} not found ({BIN_DIR_VAR})",
            path.display()
        );
        return path;
    }
    static BUILT: OnceLock<Mutex<Vec<(String, PathBuf)>>> = OnceLock::new();
    let built = BUILT.get_or_init(|| Mutex::new(Vec::new()));
    let mut built = built.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, path)) = built.iter().find(|(name, _)| name == bin) {
        return path.clone();
    }
    let mut build = Command::new(env!("CARGO"));
    build.args(["build", "--quiet", "-p", package, "--bin", bin]);
    // Without the variables cargo sets for this test: a build script that watches one
    // (ring's watches CARGO_MANIFEST_DIR and CARGO_PKG_NAME) would rebuild the binaries'
    // dependencies, unlike the build of scripts/test.sh beforehand, and scripts/test.sh's
    // next build again.
    for (key, _) in std::env::vars_os() {
        let key = key.to_string_lossy();
        if [
            "CARGO_PKG_",
            "CARGO_MANIFEST_",
            "CARGO_CRATE_",
            "CARGO_BIN_",
            "CARGO_TARGET_TMPDIR",
        ]
        .iter()
        .any(|prefix| key.starts_with(prefix))
            || key == "CARGO_PRIMARY_PACKAGE"
        {
            build.env_remove(key.as_ref());
        }
    }
    let status = build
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

/// Builds (or finds) the `gateway` and `sim-node` binaries. Call it before starting a
/// sim-node whose faults are timed from its start, so that no build runs on that clock.
pub fn build_binaries() {
    binary("canjoint-gateway-cli", "gateway");
    binary("canjoint-sim", "sim-node");
}

pub use canjoint_protocol::DriveProtocol as Protocol;

/// ODrive CANSimple, firmware 0.6 (`--protocol odrive-0.6`).
pub const ODRIVE: Protocol = Protocol::Odrive(canjoint_protocol::odrive::Profile::Fw06);
/// ODrive CANSimple, firmware 0.5 (`--protocol odrive-0.5`).
pub const ODRIVE_V3: Protocol = Protocol::Odrive(canjoint_protocol::odrive::Profile::Fw05);
/// MIT mode (`--protocol mit`).
pub const MIT: Protocol = Protocol::Mit;
/// Damiao's MIT mode (`--protocol damiao`).
pub const DAMIAO: Protocol = Protocol::Damiao;

/// A child process that is killed (by its PID) and reaped when dropped.
#[derive(Debug)]
pub struct Child(pub std::process::Child);

impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}
