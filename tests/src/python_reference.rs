//! The independent Python references in `tests/python/`: a script, run with the venv's
//! interpreter (`$CANJOINT_PYTHON`, which scripts/test.sh sets), that reads one JSON request
//! on stdin and answers one JSON object on stdout.

use std::ffi::OsStr;
use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

use serde_json::Value;

/// Runs `tests/python/<script>` with `python`, `request` on its stdin, and returns the JSON
/// it prints; panics with its stderr if it fails. The request is dropped once written out (a
/// large one need not be held twice while the answer is read).
pub fn run(python: &OsStr, script: &str, request: Value) -> Value {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("python")
        .join(script);
    let mut child = Command::new(python)
        .arg(&path)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("run {}: {e}", path.display()));
    // Written from a thread: a large request must not block on a child that is writing.
    let mut stdin = child.stdin.take().unwrap();
    let text = request.to_string();
    drop(request);
    let writer = std::thread::spawn(move || stdin.write_all(text.as_bytes()));
    let out = child.wait_with_output().unwrap();
    let written = writer.join().unwrap();
    assert!(
        out.status.success(),
        "{script}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    written.expect("write the request");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{script}'s JSON: {e}"))
}
