//! A stop request from outside the control loop: a signal or the embedding program. Every
//! wait in the gateway is bounded and looks at it, so a stop is honoured within one wait slice
//! ([`Interrupt::SLICE_S`]) wherever the gateway is. The first request is the one kept: a later
//! one neither replaces its name nor hurries the safe stop that it started.
//!
//! [`Interrupt::on_signals`] raises it from every signal that would end the process by default
//! and that a handler may catch (SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGUSR1, SIGUSR2, SIGALRM,
//! …, the real-time signals), so each of them ends in the safe stop. A second signal, of any
//! kind, changes nothing: the stop it finds under way still sends zero torque and the idle
//! request and waits for the drives (at most `[control] stop_timeout_s`). Left to the drive's
//! watchdog: SIGKILL, which no process can catch, and the signals of a broken process
//! (SIGSEGV, SIGBUS, SIGILL, SIGFPE, SIGABRT).
//!
//! ```
//! use canjoint_gateway::Interrupt;
//!
//! let interrupt = Interrupt::new();
//! assert_eq!(interrupt.raised(), None);
//! interrupt.raise(15);
//! interrupt.raise(2);
//! assert_eq!(interrupt.raised(), Some("SIGTERM"));
//! ```

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use libc::c_int;
use libc::{
    SIGALRM, SIGHUP, SIGINT, SIGIO, SIGPROF, SIGPWR, SIGQUIT, SIGSTKFLT, SIGSYS, SIGTERM, SIGTRAP,
    SIGUSR1, SIGUSR2, SIGVTALRM, SIGXCPU, SIGXFSZ,
};

/// The catchable signals whose default action ends the process (Linux, signal(7)).
pub fn terminating_signals() -> Vec<c_int> {
    let standard = [
        SIGHUP, SIGINT, SIGQUIT, SIGTERM, SIGUSR1, SIGUSR2, SIGALRM, SIGVTALRM, SIGPROF, SIGXCPU,
        SIGXFSZ, SIGIO, SIGPWR, SIGSTKFLT, SIGSYS, SIGTRAP,
    ];
    standard
        .into_iter()
        .chain(libc::SIGRTMIN()..=libc::SIGRTMAX())
        .collect()
}

/// A shared, cloneable stop flag that remembers which signal set it first.
#[derive(Debug, Clone, Default)]
pub struct Interrupt(Arc<AtomicUsize>);

impl Interrupt {
    /// Longest single wait between two looks at the flag, s.
    pub const SLICE_S: f64 = 0.05;

    /// A flag that is not raised.
    pub fn new() -> Self {
        Self::default()
    }

    /// A flag that every [`terminating_signals`] raises, for the life of the process: the
    /// signals no longer end it. Call it once, in the program's `main`.
    pub fn on_signals() -> std::io::Result<Self> {
        let interrupt = Self::new();
        for signal in terminating_signals() {
            let flag = interrupt.clone();
            // SAFETY: the action only does an atomic compare-and-swap (`Interrupt::raise`),
            // which is async-signal-safe: no allocation, no lock.
            unsafe { signal_hook::low_level::register(signal, move || flag.raise(signal)) }
                .map_err(|e| {
                    std::io::Error::new(
                        e.kind(),
                        format!("installing the handler of signal {signal}: {e}"),
                    )
                })?;
        }
        Ok(interrupt)
    }

    /// Raises the flag with `signal`, a signal number (0 or a negative value: a plain stop
    /// request from the program). A flag already raised keeps its first value. Safe to call
    /// from a signal handler: it neither allocates nor locks.
    pub fn raise(&self, signal: i32) {
        let value = usize::try_from(signal)
            .ok()
            .filter(|&s| s > 0)
            .unwrap_or(Self::REQUEST);
        // A failed exchange means the flag is up already: the first request stands.
        let _ = self
            .0
            .compare_exchange(0, value, Ordering::Relaxed, Ordering::Relaxed);
    }

    /// The stored value of a stop requested by the program rather than a signal.
    const REQUEST: usize = 1000;

    /// The name of what raised the flag, if it is raised.
    pub fn raised(&self) -> Option<&'static str> {
        match self.0.load(Ordering::Relaxed) {
            0 => None,
            Self::REQUEST => Some("stop request"),
            n => Some(
                i32::try_from(n)
                    .ok()
                    .and_then(signal_hook::low_level::signal_name)
                    .unwrap_or("a real-time signal"),
            ),
        }
    }
}
