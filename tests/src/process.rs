//! Process plumbing for the multi-process tests: bounded waits, signals by PID, one
//! wall-clock run at a time per test process, and scratch directories.

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::sync::{Mutex, MutexGuard, OnceLock};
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

/// A signal the tests send to a child they started.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// What Ctrl-C sends.
    Int,
    /// What `kill` and service managers send.
    Term,
    /// What Ctrl-\\ sends.
    Quit,
    /// Cannot be caught: the process ends at once, without any stop of its own.
    Kill,
    /// Freezes the process (its sockets stay open), until [`Signal::Cont`].
    Stop,
    /// Lets a frozen process go on.
    Cont,
    /// User-defined signals and the alarm: they end a process that does not handle them.
    Usr1,
    Usr2,
    Alrm,
}

impl Signal {
    fn number(self) -> libc::c_int {
        match self {
            Signal::Int => libc::SIGINT,
            Signal::Term => libc::SIGTERM,
            Signal::Quit => libc::SIGQUIT,
            Signal::Kill => libc::SIGKILL,
            Signal::Stop => libc::SIGSTOP,
            Signal::Cont => libc::SIGCONT,
            Signal::Usr1 => libc::SIGUSR1,
            Signal::Usr2 => libc::SIGUSR2,
            Signal::Alrm => libc::SIGALRM,
        }
    }
}

/// Sends `signal` to `child`, by its PID.
pub fn signal(child: &Child, signal: Signal) {
    let pid = libc::pid_t::try_from(child.0.id()).expect("PID fits pid_t");
    // SAFETY: kill(2) with a PID this test started and has not reaped yet (so it is not
    // reused) and a valid signal number; it touches no memory of ours.
    let rc = unsafe { libc::kill(pid, signal.number()) };
    assert_eq!(
        rc,
        0,
        "kill {signal:?} {pid}: {}",
        std::io::Error::last_os_error()
    );
}

/// Sends SIGINT (what Ctrl-C sends) to `child`, by its PID.
pub fn interrupt(child: &Child) {
    signal(child, Signal::Int);
}

/// Whether this machine lets the wall-clock runs use `--rt` (SCHED_FIFO and mlockall) for
/// the gateway and the sim-node. Probed once per test process: a throwaway thread asks for
/// SCHED_FIFO priority 1, and locked memory needs an unlimited `RLIMIT_MEMLOCK` or
/// CAP_IPC_LOCK. Where it is not permitted, the runs go without `--rt` and a note on stderr
/// says why: on a loaded 2-core machine they may then stop on stale feedback.
pub fn realtime_permitted() -> bool {
    static PROBE: OnceLock<bool> = OnceLock::new();
    *PROBE.get_or_init(|| match probe_realtime() {
        Ok(()) => true,
        Err(why) => {
            eprintln!(
                "note: wall-clock runs go without --rt: {why}; under load they may stop on \
                 stale feedback"
            );
            false
        }
    })
}

fn probe_realtime() -> Result<(), String> {
    let scheduler = std::thread::spawn(|| {
        let param = libc::sched_param { sched_priority: 1 };
        // SAFETY: a valid sched_param for the calling thread, which ends right after.
        unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) }
    })
    .join()
    .map_err(|_| "the probe thread panicked".to_owned())?;
    if scheduler != 0 {
        return Err(format!(
            "SCHED_FIFO not permitted ({})",
            std::io::Error::from_raw_os_error(scheduler)
        ));
    }
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes into the rlimit we pass and nothing else.
    let unlimited = unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut limit) } == 0
        && limit.rlim_cur == libc::RLIM_INFINITY;
    if unlimited || has_capability(CAP_IPC_LOCK) {
        Ok(())
    } else {
        Err("mlockall not permitted (RLIMIT_MEMLOCK is finite and no CAP_IPC_LOCK)".into())
    }
}

/// Bit of CAP_IPC_LOCK in the capability sets.
const CAP_IPC_LOCK: u32 = 14;

/// Whether this process's effective capabilities include `bit` (from /proc/self/status).
fn has_capability(bit: u32) -> bool {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|line| line.strip_prefix("CapEff:"))
        .and_then(|hex| u64::from_str_radix(hex.trim(), 16).ok())
        .is_some_and(|caps| caps & (1 << bit) != 0)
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
