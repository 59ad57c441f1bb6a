//! A child process whose stdout is read line by line on a thread of its own (so it never
//! blocks on a full pipe), each line stamped with when it was read; its stderr goes to a file.
//! The child is killed by PID when dropped.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc::{self, Receiver};
use std::time::{Duration, Instant};

use crate::Child;

/// A running child and the lines it has printed.
#[derive(Debug)]
pub struct LineChild {
    /// The process.
    pub child: Child,
    lines: Receiver<(Instant, String)>,
    stderr: PathBuf,
    what: String,
}

impl LineChild {
    /// Starts `command` (named `what` in panics) with stdout piped and stderr to `stderr`;
    /// stdin is what `command` sets (set it: `Stdio::null()` or `Stdio::piped()`).
    pub fn spawn(mut command: Command, what: &str, stderr: &Path) -> Self {
        let mut child = Child(
            command
                .stdout(Stdio::piped())
                .stderr(File::create(stderr).expect("stderr file"))
                .spawn()
                .unwrap_or_else(|e| panic!("cannot start {what}: {e}")),
        );
        let stdout = child.0.stdout.take().expect("piped stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { return };
                if tx.send((Instant::now(), line)).is_err() {
                    return;
                }
            }
        });
        LineChild {
            child,
            lines,
            stderr: stderr.to_owned(),
            what: what.to_owned(),
        }
    }

    /// The next line and when it was read, within `limit`; `None` when none came (or stdout
    /// closed).
    pub fn next(&self, limit: Duration) -> Option<(Instant, String)> {
        self.lines.recv_timeout(limit).ok()
    }

    /// The next line within `limit`; panics with the child's stderr otherwise.
    pub fn expect_line(&self, limit: Duration) -> String {
        self.next(limit).map(|(_, line)| line).unwrap_or_else(|| {
            panic!(
                "{} printed no line within {limit:?}; stderr:\n{}",
                self.what,
                self.stderr()
            )
        })
    }

    /// Everything on stderr so far.
    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }
}
