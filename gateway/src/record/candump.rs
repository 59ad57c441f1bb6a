//! `--candump FILE`: a [`Bus`] decorator that logs every frame, both directions, as candump
//! `-L` lines, written by a [`RecordWriter`] thread as the run goes. One writer for every
//! transport, so a log from the embedded sim and one from can0 read the same in can-utils,
//! python-can or `gateway decode`.
//!
//! Lines are in time order, as candump writes them: each carries the time the frame was sent
//! or received by this process, never earlier than the line before. Virtual-time buses log bus
//! time from 0; wall-clock buses log Unix time.

use std::fs::File;
use std::io::{self, BufWriter, Write};

use canjoint_protocol::candump::{Entry, LogLine, Timestamp};
use canjoint_protocol::{Frame, TimedFrame};

use super::writer::{Health, RecordWriter, Sink};
use crate::bus::{Bus, BusError, ClockKind, Decorator};

struct CandumpSink {
    out: BufWriter<File>,
    /// Per bus index, its interface name.
    interfaces: Vec<String>,
    unix_epoch_s: f64,
    last_s: f64,
}

/// One logged frame: its time, the index of its bus, the frame.
type Logged = (f64, u8, Frame);

impl Sink<Logged> for CandumpSink {
    fn write(&mut self, (t_s, bus, frame): Logged) -> io::Result<()> {
        self.last_s = self.last_s.max(t_s);
        let interface = self
            .interfaces
            .get(usize::from(bus))
            .or(self.interfaces.first())
            .map_or("can", String::as_str);
        let line = LogLine {
            timestamp: Timestamp::from_secs_f64(self.last_s + self.unix_epoch_s),
            interface,
            entry: Entry::Frame(frame),
        };
        writeln!(self.out, "{line}")
    }

    fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

/// Wraps a bus and logs its traffic.
pub struct RecordingBus<B: Bus> {
    inner: B,
    writer: RecordWriter<Logged>,
}

impl<B: Bus> RecordingBus<B> {
    /// Logs `inner`'s traffic to `file` (already created: the caller checks the path before
    /// any motion), each frame under the interface name of its bus (`interfaces`, by bus
    /// index; one name for one bus); `what` names the record in errors.
    pub fn new(inner: B, file: File, interfaces: &[String], what: &str) -> io::Result<Self> {
        let sink = CandumpSink {
            out: BufWriter::with_capacity(1 << 16, file),
            interfaces: interfaces.to_vec(),
            unix_epoch_s: inner.unix_epoch_s(),
            last_s: f64::NEG_INFINITY,
        };
        let lossless = inner.clock() == ClockKind::Virtual;
        Ok(RecordingBus {
            writer: RecordWriter::spawn(what, sink, lossless)?,
            inner,
        })
    }

    /// The record's health, for the joint server to watch.
    pub fn health(&self) -> Health {
        self.writer.health()
    }
}

impl<B: Bus> Decorator for RecordingBus<B> {
    type Inner = B;

    fn inner(&self) -> &B {
        &self.inner
    }

    fn inner_mut(&mut self) -> &mut B {
        &mut self.inner
    }

    fn send_frame(&mut self, frame: &Frame) -> Result<(), BusError> {
        self.inner.send(frame)?;
        let bus = self.inner.bus_index_of_frame(frame);
        self.writer.push((self.inner.now_s(), bus, *frame));
        Ok(())
    }

    fn recv_frame_until(&mut self, deadline_s: f64) -> Result<Option<TimedFrame>, BusError> {
        let received = self.inner.recv_until(deadline_s)?;
        if let Some(timed) = &received {
            self.writer.push((timed.rx_s, timed.bus, timed.frame));
        }
        Ok(received)
    }
}
