//! A [`Bus`] decorator that logs every frame, both directions, as candump `-L` lines
//! (`--candump FILE`). One writer for every transport, so a log from the embedded sim and one
//! from can0 read the same in can-utils, python-can or `gateway decode`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use canjoint_protocol::Frame;
use canjoint_protocol::candump::{Entry, LogLine, Timestamp};
use canjoint_sim::plant::Truth;

use super::{Bus, BusError, BusStats, ClockKind, TimedFrame};

/// Wraps a bus and writes its traffic to a candump log. Flushed by [`RecordingBus::finish`]
/// and on drop, so the log is complete however the run ends.
pub struct RecordingBus<B: Bus> {
    inner: B,
    out: BufWriter<File>,
    interface: String,
    epoch_offset_s: f64,
    write_error: Option<std::io::Error>,
}

impl<B: Bus> RecordingBus<B> {
    /// Log `inner`'s traffic to `path` under the interface name `interface`. Virtual-time
    /// buses log bus time from 0; wall-clock buses log Unix time.
    pub fn create(inner: B, path: &Path, interface: &str) -> std::io::Result<Self> {
        let out = BufWriter::with_capacity(1 << 16, File::create(path)?);
        let epoch_offset_s = match inner.clock() {
            ClockKind::Virtual => 0.0,
            ClockKind::Wall => {
                SystemTime::now()
                    .duration_since(UNIX_EPOCH)
                    .map_or(0.0, |d| d.as_secs_f64())
                    - inner.now_s()
            }
        };
        Ok(RecordingBus {
            inner,
            out,
            interface: interface.to_owned(),
            epoch_offset_s,
            write_error: None,
        })
    }

    fn log(&mut self, t_s: f64, frame: &Frame) {
        if self.write_error.is_some() {
            return;
        }
        let line = LogLine {
            timestamp: Timestamp::from_secs_f64(t_s + self.epoch_offset_s),
            interface: &self.interface,
            entry: Entry::Frame(*frame),
        };
        if let Err(e) = writeln!(self.out, "{line}") {
            self.write_error = Some(e);
        }
    }

    /// Flush the log; reports the first write error of the run, if any.
    pub fn finish(&mut self) -> std::io::Result<()> {
        if let Some(e) = self.write_error.take() {
            return Err(e);
        }
        self.out.flush()
    }

    /// The wrapped bus.
    pub fn inner(&self) -> &B {
        &self.inner
    }
}

impl<B: Bus> Drop for RecordingBus<B> {
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

impl<B: Bus> Bus for RecordingBus<B> {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.inner.send(frame)?;
        let t_s = self.inner.now_s();
        self.log(t_s, frame);
        Ok(())
    }

    fn recv_until(&mut self, deadline_s: f64) -> Result<Option<TimedFrame>, BusError> {
        let received = self.inner.recv_until(deadline_s)?;
        if let Some(timed) = &received {
            self.log(timed.t_s, &timed.frame);
        }
        Ok(received)
    }

    fn now_s(&self) -> f64 {
        self.inner.now_s()
    }

    fn clock(&self) -> ClockKind {
        self.inner.clock()
    }

    fn carries_remote_frames(&self) -> bool {
        self.inner.carries_remote_frames()
    }

    fn describe(&self) -> String {
        self.inner.describe()
    }

    fn stats(&self) -> BusStats {
        self.inner.stats()
    }

    fn truth(&self, node_id: u8) -> Option<Truth> {
        self.inner.truth(node_id)
    }

    fn link_encoder(&self, node_id: u8) -> Option<(f64, f64)> {
        self.inner.link_encoder(node_id)
    }
}
