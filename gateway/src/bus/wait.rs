//! Waiting on sockets until one is readable or a deadline passes, on the calling thread.

use std::io;
use std::os::fd::{AsRawFd, BorrowedFd};
use std::time::Instant;

/// Makes the calling thread's timed waits wake within a microsecond of their deadline (the
/// kernel's default timer slack lets them wake up to 50 µs late).
pub fn set_fine_timer_slack() {
    // SAFETY: PR_SET_TIMERSLACK takes an integer argument and touches no memory of ours.
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1_000u64, 0u64, 0u64, 0u64);
    }
}

/// Sleeps until `fd` is readable (true) or `deadline` passes (false). A deadline in the past
/// only looks once. Interrupted system calls are retried.
pub(crate) fn readable(fd: BorrowedFd<'_>, deadline: Instant) -> io::Result<bool> {
    let mut ready = [false];
    any_readable(&[fd], Some(deadline), &mut ready)
}

/// Sleeps until at least one of `fds` is readable (true) or `deadline` passes (false; `None`:
/// no deadline). `ready[i]` tells whether `fds[i]` is readable. Interrupted system calls are
/// retried.
pub(crate) fn any_readable(
    fds: &[BorrowedFd<'_>],
    deadline: Option<Instant>,
    ready: &mut [bool],
) -> io::Result<bool> {
    const MAX_FDS: usize = 4;
    assert!(fds.len() <= MAX_FDS && ready.len() == fds.len());
    let mut pollfds = [libc::pollfd {
        fd: -1,
        events: libc::POLLIN,
        revents: 0,
    }; MAX_FDS];
    for (p, fd) in pollfds.iter_mut().zip(fds) {
        p.fd = fd.as_raw_fd();
    }
    loop {
        let timeout = deadline.map(|d| {
            let left = d.saturating_duration_since(Instant::now());
            libc::timespec {
                tv_sec: libc::time_t::try_from(left.as_secs()).unwrap_or(libc::time_t::MAX),
                tv_nsec: libc::c_long::from(left.subsec_nanos()),
            }
        });
        let timeout_ptr = timeout
            .as_ref()
            .map_or(std::ptr::null(), |t| t as *const libc::timespec);
        // SAFETY: `pollfds` holds `fds.len()` valid pollfds and `timeout_ptr` is null or a
        // valid timespec, both outliving the call; no signal mask.
        let rc = unsafe {
            libc::ppoll(
                pollfds.as_mut_ptr(),
                fds.len() as libc::nfds_t,
                timeout_ptr,
                std::ptr::null(),
            )
        };
        if rc >= 0 {
            for (r, p) in ready.iter_mut().zip(&pollfds) {
                *r = p.revents != 0;
            }
            return Ok(rc > 0);
        }
        let error = io::Error::last_os_error();
        if error.kind() != io::ErrorKind::Interrupted {
            return Err(error);
        }
    }
}
