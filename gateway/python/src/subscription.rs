//! A bounded subscription to the server's snapshots at a chosen rate: an iterator, or a
//! callback on a thread of its own. The server never waits for it: when its queue is full the
//! server drops the snapshot and counts it, and the next snapshot delivered says how many were
//! lost just before it (`State.missed`); `dropped` adds them up.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use canjoint_gateway::server::Snapshot;
use pyo3::prelude::*;

use crate::gateway::Gateway;
use crate::state::State;

/// The receiving end, once the server runs.
#[derive(Default)]
enum Slot {
    /// The server starts with the first motion; the subscription is made then.
    #[default]
    Waiting,
    /// Subscribed.
    Open(Receiver<Arc<Snapshot>>),
    /// The server has ended, or the subscription was closed.
    Closed,
}

/// The shared part of a subscription: the gateway hands it its receiver.
#[derive(Default)]
pub struct Feed {
    slot: Mutex<Slot>,
    received: AtomicU64,
    dropped: AtomicU64,
    closed: AtomicBool,
}

/// What one look at the feed found.
enum Next {
    Snapshot(Arc<Snapshot>),
    Nothing,
    End,
}

impl Feed {
    /// The server's receiver for this feed.
    pub fn open(&self, rx: Receiver<Arc<Snapshot>>) {
        let mut slot = self.slot.lock().unwrap_or_else(|p| p.into_inner());
        if !self.closed.load(Ordering::Relaxed) {
            *slot = Slot::Open(rx);
        }
    }

    /// No server will feed it (the gateway closed before it started).
    pub fn end(&self) {
        *self.slot.lock().unwrap_or_else(|p| p.into_inner()) = Slot::Closed;
    }

    /// Waits up to `slice` for the next snapshot.
    fn next(&self, slice: Duration) -> Next {
        let slot = self.slot.lock().unwrap_or_else(|p| p.into_inner());
        let got = match &*slot {
            Slot::Closed => return Next::End,
            Slot::Waiting => {
                drop(slot);
                std::thread::sleep(slice);
                return Next::Nothing;
            }
            Slot::Open(rx) => rx.recv_timeout(slice),
        };
        match got {
            Ok(snapshot) => {
                self.received.fetch_add(1, Ordering::Relaxed);
                self.dropped.fetch_add(snapshot.missed, Ordering::Relaxed);
                Next::Snapshot(snapshot)
            }
            Err(RecvTimeoutError::Timeout) => Next::Nothing,
            Err(RecvTimeoutError::Disconnected) => {
                drop(slot);
                self.end();
                Next::End
            }
        }
    }

    fn close(&self) {
        self.closed.store(true, Ordering::Relaxed);
        self.end();
    }
}

/// Snapshots of the server at a chosen rate, through a bounded queue.
///
/// Iterate over it (`for state in sub:`), or give `subscribe` a callback. The iteration ends
/// when the server ends (its last state has phase `stopped`). `received` counts the states
/// delivered, `dropped` those the server dropped because the queue was full.
#[pyclass(frozen, module = "canjoint", name = "Subscription")]
pub struct Subscription {
    feed: Arc<Feed>,
    gateway: Py<Gateway>,
    every: u64,
    callback: Mutex<Option<JoinHandle<()>>>,
}

impl Subscription {
    /// An iterator over `feed`, one state every `every` cycles.
    pub fn new(feed: Arc<Feed>, gateway: Py<Gateway>, every: u64) -> Self {
        Subscription {
            feed,
            gateway,
            every,
            callback: Mutex::new(None),
        }
    }

    /// Calls `callback` with each state, on a thread of its own, until the server ends or the
    /// subscription is closed. An exception in the callback ends the subscription; it is
    /// reported through `sys.unraisablehook`.
    pub fn call(&self, callback: Py<PyAny>) -> std::io::Result<()> {
        let feed = self.feed.clone();
        let thread = std::thread::Builder::new()
            .name("canjoint-py-callback".into())
            .spawn(move || {
                loop {
                    match feed.next(crate::wait::SLICE) {
                        Next::End => break,
                        Next::Nothing => continue,
                        Next::Snapshot(snapshot) => {
                            let failed = Python::attach(|py| {
                                let state = Py::new(py, State::new(snapshot))?;
                                callback.call1(py, (state,)).map(|_| ())
                            });
                            if let Err(e) = failed {
                                Python::attach(|py| e.write_unraisable(py, None));
                                feed.close();
                                break;
                            }
                        }
                    }
                }
            })?;
        *self.callback.lock().unwrap_or_else(|p| p.into_inner()) = Some(thread);
        Ok(())
    }
}

#[pymethods]
impl Subscription {
    /// States delivered so far.
    #[getter]
    fn received(&self) -> u64 {
        self.feed.received.load(Ordering::Relaxed)
    }

    /// States the server dropped so far because this subscription's queue was full.
    #[getter]
    fn dropped(&self) -> u64 {
        self.feed.dropped.load(Ordering::Relaxed)
    }

    /// One state every this many control cycles.
    #[getter]
    fn every(&self) -> u64 {
        self.every
    }

    /// Ends the subscription (a callback's thread finishes its call first).
    fn close(&self, py: Python<'_>) {
        self.feed.close();
        let thread = self
            .callback
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .take();
        if let Some(thread) = thread {
            py.detach(|| {
                let _ = thread.join();
            });
        }
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    /// The next state; waits for it (Ctrl-C stops the joints, then raises).
    fn __next__(&self, py: Python<'_>) -> PyResult<Option<State>> {
        let got = crate::wait::until(
            py,
            None,
            |py| self.gateway.get().stop_on_signal(py),
            |slice| match self.feed.next(slice) {
                Next::Snapshot(s) => Some(Some(s)),
                Next::End => Some(None),
                Next::Nothing => None,
            },
        )?;
        Ok(got.flatten().map(State::new))
    }

    fn __enter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    #[pyo3(signature = (*_exc))]
    fn __exit__(&self, py: Python<'_>, _exc: &Bound<'_, pyo3::types::PyTuple>) {
        self.close(py);
    }
}
