//! The Foxglove test client of `tests/node/` (Node.js, with `@foxglove/ws-protocol`, `ws` and
//! `ajv` from npm) as a child process: one JSON request a line on its stdin, one JSON answer a
//! line on its stdout. The npm packages go into a directory under `target/`, never into the
//! product: `$CANJOINT_NODE_MODULES` (scripts/test.sh installs them there before the CPU hogs
//! start) or, unset, a directory of the test's own that it installs once.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{ChildStdin, Command, Stdio};
use std::time::Duration;

use serde_json::Value;

use crate::lines::LineChild;

/// Where scripts/test.sh put the client's npm packages (a directory with `node_modules/`).
pub const NODE_MODULES_VAR: &str = "CANJOINT_NODE_MODULES";

/// `node`, if the machine has it (said on stderr when not).
pub fn node() -> Option<PathBuf> {
    let found = Command::new("node")
        .arg("--version")
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !found {
        eprintln!(
            "skipped: node is not installed (scripts/test.sh needs node and npm for this test)"
        );
    }
    found.then(|| PathBuf::from("node"))
}

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
}

/// The directory whose `node_modules/` has the client's packages, installed if need be.
pub fn packages(scratch_root: &Path) -> PathBuf {
    let dir = std::env::var_os(NODE_MODULES_VAR)
        .map(PathBuf::from)
        .unwrap_or_else(|| scratch_root.join("foxglove-node"));
    if !dir.join("node_modules/@foxglove/ws-protocol").exists() {
        std::fs::create_dir_all(&dir).expect("npm directory");
        std::fs::copy(repo("tests/node/package.json"), dir.join("package.json"))
            .expect("package.json");
        let status = Command::new("npm")
            .args(["install", "--no-audit", "--no-fund", "--prefix"])
            .arg(&dir)
            .status()
            .expect("run npm install");
        assert!(status.success(), "npm install in {} failed", dir.display());
    }
    dir
}

/// A running `tests/node/foxglove_client.js`.
#[derive(Debug)]
pub struct FoxgloveClient {
    /// The process and its stdout.
    pub process: LineChild,
    stdin: ChildStdin,
}

impl FoxgloveClient {
    /// Connects to `url` with the packages of `packages`; stderr to `stderr`.
    pub fn connect(node: &Path, packages: &Path, url: &str, stderr: &Path) -> Self {
        let mut command = Command::new(node);
        command
            .arg(repo("tests/node/foxglove_client.js"))
            .arg(url)
            .env("NODE_PATH", packages.join("node_modules"))
            .stdin(Stdio::piped());
        let mut process = LineChild::spawn(command, "the foxglove client", stderr);
        let stdin = process.child.0.stdin.take().expect("piped stdin");
        FoxgloveClient { process, stdin }
    }

    /// The next line as JSON, within `limit`.
    pub fn line(&self, limit: Duration) -> Value {
        let line = self.process.expect_line(limit);
        serde_json::from_str(&line).unwrap_or_else(|e| panic!("client line {line}: {e}"))
    }

    /// Sends `request` and returns its answer, skipping event lines (collected in `events`).
    pub fn request(&mut self, request: &Value, limit: Duration, events: &mut Vec<Value>) -> Value {
        writeln!(self.stdin, "{request}").expect("write to the client");
        loop {
            let line = self.line(limit);
            if line.get("op").is_some() {
                return line;
            }
            events.push(line);
        }
    }
}
