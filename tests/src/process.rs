//! Process plumbing for the multi-process tests: bounded waits, signals by PID, one
//! wall-clock run at a time per test process, and scratch directories.

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use crate::Child;

/// How often a bounded wait looks at the child.
const POLL: Duration = Duration::from_millis(2);

/// Waits for `child` at most `limit`; on timeout kills it (by PID) and panics naming `what`.
/// Returns the exit status and how long the wait took.
pub fn wait_bounded(child: &mut Child, limit: Duration, what: &str) -> (ExitStatus, Duration) {
    let start = Instant::now();
    loop {
        match child.0.try_wait() {
            Ok(Some(status)) => return (status, start.elapsed()),
            Ok(None) if start.elapsed() < limit => std::thread::sleep(POLL),
            Ok(None) => {
                let _ = child.0.kill();
                let _ = child.0.wait();
                panic!("{what} still running after {limit:?}: killed");
            }
            Err(e) => panic!("cannot wait for {what}: {e}"),
        }
    }
}

/// The exit code, or 128 + the signal number for a process killed by a signal (as shells do).
pub fn exit_code(status: ExitStatus) -> i32 {
    status
        .code()
        .or_else(|| status.signal().map(|signal| 128 + signal))
        .unwrap_or(-1)
}

/// Sends SIGINT (what Ctrl-C sends) to `child`, by its PID.
pub fn interrupt(child: &Child) {
    let pid = libc::pid_t::try_from(child.0.id()).expect("PID fits pid_t");
    // SAFETY: kill(2) with a PID this test started and has not reaped yet (so it is not
    // reused) and a valid signal number; it touches no memory of ours.
    let rc = unsafe { libc::kill(pid, libc::SIGINT) };
    assert_eq!(
        rc,
        0,
        "kill -INT {pid}: {}",
        std::io::Error::last_os_error()
    );
}

/// Holds the wall-clock slot: the tests of one process run their real-time runs one after
/// another, so that two 1 kHz loops never compete for the 2 cores of a CI machine.
pub fn exclusive() -> MutexGuard<'static, ()> {
    static SLOT: Mutex<()> = Mutex::new(());
    SLOT.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A fresh directory for one test's files, removed when dropped unless the test panicked
/// (then it is kept and named on stderr, for the post-mortem).
#[derive(Debug)]
pub struct Scratch {
    dir: PathBuf,
}

impl Scratch {
    /// `$TMPDIR/canjoint-systest-PID-LABEL`, emptied first.
    pub fn new(label: &str) -> Self {
        let dir =
            std::env::temp_dir().join(format!("canjoint-systest-{}-{label}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)
            .unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
        Scratch { dir }
    }

    /// A path inside the directory.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("files of the failed test kept in {}", self.dir.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}
