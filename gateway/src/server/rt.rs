//! Real-time setup for the control thread: SCHED_FIFO and mlockall.
//!
//! A 1 kHz loop on a busy machine is descheduled for milliseconds at normal priority, long
//! enough for the supervisor's feedback-age bound to stop it. Under SCHED_FIFO it preempts
//! every normal process. [`Realtime::Auto`] (the default) asks for it and carries on at
//! normal priority, with a warning, where the system does not permit it.

use std::str::FromStr;

/// The SCHED_FIFO priority the control thread asks for: above the kernel's threaded
/// interrupt handlers' default (50), below its watchdog and migration threads (99).
pub const PRIORITY: i32 = 80;

/// Whether the control thread runs under SCHED_FIFO with locked memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Realtime {
    /// Normal scheduling.
    Off,
    /// Real-time where permitted; a warning and normal scheduling where not.
    #[default]
    Auto,
    /// Real-time or a fault at start.
    On,
}

/// A name that is not a [`Realtime`] choice.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("'{0}': expected off, auto or on")]
pub struct UnknownRealtime(pub String);

impl FromStr for Realtime {
    type Err = UnknownRealtime;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "off" => Ok(Realtime::Off),
            "auto" => Ok(Realtime::Auto),
            "on" => Ok(Realtime::On),
            other => Err(UnknownRealtime(other.to_owned())),
        }
    }
}

/// Why real-time setup did not take effect.
#[derive(Debug, thiserror::Error)]
pub enum RtError {
    /// The process may not lock its memory.
    #[error(
        "real-time setup: mlockall failed ({0}); run as root or grant CAP_IPC_LOCK / raise `ulimit -l`, or run without real-time scheduling"
    )]
    MemoryLock(std::io::Error),
    /// The thread may not switch to SCHED_FIFO.
    #[error(
        "real-time setup: SCHED_FIFO priority {priority} not permitted ({source}); run as root, grant CAP_SYS_NICE or set an rtprio limit, or run without real-time scheduling"
    )]
    Scheduler {
        /// The priority asked for.
        priority: i32,
        /// Why not.
        source: std::io::Error,
    },
}

/// Sets up the calling (control) thread as `mode` asks; returns whether it runs real-time.
/// A loop on a virtual clock never needs it.
/// The bus's own I/O threads, if it has any, get the same priority.
pub(crate) fn setup(mode: Realtime, bus: &dyn crate::bus::Bus) -> Result<bool, RtError> {
    if bus.clock() == crate::bus::ClockKind::Virtual || mode == Realtime::Off {
        return Ok(false);
    }
    let realtime = make_current_thread_realtime(PRIORITY).and_then(|()| {
        bus.make_io_realtime(PRIORITY)
            .map_err(|source| RtError::Scheduler {
                priority: PRIORITY,
                source,
            })
    });
    match (mode, realtime) {
        (_, Ok(())) => Ok(true),
        (Realtime::Auto, Err(e)) => {
            tracing::warn!(
                "{e}; the control loop runs at normal priority and may stop on stale feedback when the machine is busy"
            );
            Ok(false)
        }
        (_, Err(e)) => Err(e),
    }
}

/// Lock all current and future pages and give the calling thread SCHED_FIFO at `priority` (1–99).
pub fn make_current_thread_realtime(priority: i32) -> Result<(), RtError> {
    // SAFETY: mlockall takes flags only and has no memory-safety preconditions.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        return Err(RtError::MemoryLock(std::io::Error::last_os_error()));
    }
    let param = libc::sched_param {
        sched_priority: priority.clamp(1, 99),
    };
    // SAFETY: `param` is a valid sched_param that outlives the call; pid 0 is the calling thread.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        return Err(RtError::Scheduler {
            priority,
            source: std::io::Error::last_os_error(),
        });
    }
    Ok(())
}
