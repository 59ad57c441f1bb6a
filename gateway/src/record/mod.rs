//! Records of a run, written off the control thread: the per-cycle rows (`--record`, as CSV or
//! MCAP) and the candump log (`--candump`), each by its own writer thread behind a bounded
//! queue.

mod candump;
mod csv;
mod cycle;
mod mcap;
mod writer;

pub use self::mcap::{
    CYCLE_SCHEMA_NAME, TIMING_SCHEMA_NAME, TIMING_TOPIC, cycle_schema, cycle_topic, mcap_writer,
    timing_schema,
};
pub use candump::RecordingBus;
pub use csv::csv_writer;
pub use cycle::{CycleRecord, CycleRow, TimingRow};
pub use writer::{Health, QUEUE_LEN, RecordError, RecordWriter, Sink};
