//! `--record FILE.mcap`: the per-cycle records as an MCAP file, which Foxglove, PlotJuggler and
//! the `mcap` tools open. Each joint has a channel `/canjoint/node<N>/cycle` whose messages are
//! its [`CycleRow`]s as JSON objects (units in the key names, `null` where the CSV has NaN);
//! the channel [`TIMING_TOPIC`] has one [`TimingRow`] per cycle. Each channel's messages are
//! described by a JSON Schema. A message's log and publish times are its `t_s`, the time since
//! the start of the trajectory, in ns. Chunks are left uncompressed.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter, Write};

use mcap::records::MessageHeader;

use schemars::JsonSchema;
use serde::Serialize;

use super::cycle::{CycleRecord, CycleRow, TimingRow};
use super::writer::{RecordWriter, Sink};

/// The topic of a joint's cycle records, `/canjoint/node<N>/cycle`.
pub fn cycle_topic(node: u8) -> String {
    format!("/canjoint/node{node}/cycle")
}

/// The name of the rows' schema in the file.
pub const CYCLE_SCHEMA_NAME: &str = "canjoint.CycleRow";

/// The topic of the cycle timing.
pub const TIMING_TOPIC: &str = "/canjoint/timing";

/// The name of the timing's schema in the file.
pub const TIMING_SCHEMA_NAME: &str = "canjoint.TimingRow";

/// Longest time a row may carry, s: rows come from bounded experiments, far below it, and the
/// conversion to ns stays in range.
const MAX_ROW_TIME_S: f64 = 1e9;

struct McapSink {
    /// `None` once finished.
    writer: Option<mcap::Writer<BufWriter<File>>>,
    row_schema_id: u16,
    timing_channel_id: u16,
    /// (node, channel id), in the order the nodes first appeared.
    channels: Vec<(u8, u16)>,
    sequence: u32,
}

/// An MCAP error as an I/O error; a write error stays itself (its message names the cause,
/// e.g. a full disk).
fn mcap_error(error: mcap::McapError) -> io::Error {
    match error {
        mcap::McapError::Io(error) => error,
        other => io::Error::other(other),
    }
}

impl McapSink {
    fn writer(&mut self) -> io::Result<&mut mcap::Writer<BufWriter<File>>> {
        self.writer
            .as_mut()
            .ok_or_else(|| io::Error::other("the MCAP file is already finished"))
    }

    fn channel(&mut self, node: u8) -> io::Result<u16> {
        if let Some(&(_, id)) = self.channels.iter().find(|(n, _)| *n == node) {
            return Ok(id);
        }
        let schema_id = self.row_schema_id;
        let id = add_channel(self.writer()?, schema_id, &cycle_topic(node))?;
        self.channels.push((node, id));
        Ok(id)
    }

    fn message(&mut self, channel_id: u16, t_s: f64, value: &impl Serialize) -> io::Result<()> {
        let data = serde_json::to_vec(value).map_err(io::Error::other)?;
        let time_ns = (t_s.clamp(0.0, MAX_ROW_TIME_S) * 1e9) as u64;
        let header = MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.writer()?
            .write_to_known_channel(&header, &data)
            .map_err(mcap_error)
    }
}

/// The JSON Schema of the messages on each [`cycle_topic`] ([`CycleRow`], named
/// [`CYCLE_SCHEMA_NAME`]), as the file carries it; the live view (`serve --foxglove`) advertises
/// the same bytes.
pub fn cycle_schema() -> Vec<u8> {
    json_schema::<CycleRow>()
}

/// The JSON Schema of the messages on [`TIMING_TOPIC`] ([`TimingRow`], named
/// [`TIMING_SCHEMA_NAME`]), as the file carries it.
pub fn timing_schema() -> Vec<u8> {
    json_schema::<TimingRow>()
}

fn json_schema<T: JsonSchema>() -> Vec<u8> {
    serde_json::to_vec(&schemars::schema_for!(T)).expect("a derived JSON Schema serialises")
}

fn add_schema(
    writer: &mut mcap::Writer<BufWriter<File>>,
    name: &str,
    schema: &[u8],
) -> io::Result<u16> {
    writer
        .add_schema(name, "jsonschema", schema)
        .map_err(mcap_error)
}

fn add_channel(
    writer: &mut mcap::Writer<BufWriter<File>>,
    schema_id: u16,
    topic: &str,
) -> io::Result<u16> {
    writer
        .add_channel(schema_id, topic, "json", &BTreeMap::new())
        .map_err(mcap_error)
}

impl Sink<CycleRecord> for McapSink {
    fn write(&mut self, record: CycleRecord) -> io::Result<()> {
        match record {
            CycleRecord::Joint(row) => {
                let channel_id = self.channel(row.node)?;
                self.message(channel_id, row.t_s, &row)
            }
            CycleRecord::Timing(timing) => {
                self.message(self.timing_channel_id, timing.t_s, &timing)
            }
        }
    }

    fn flush(&mut self) -> io::Result<()> {
        self.writer()?.flush().map_err(mcap_error)
    }

    fn finish(&mut self) -> io::Result<()> {
        let Some(mut writer) = self.writer.take() else {
            return Ok(());
        };
        writer.finish().map_err(mcap_error)?;
        writer.into_inner().flush()
    }
}

/// An MCAP writer thread for `file` (already created: the caller checks the path before any
/// motion), with the schemas and the timing channel written first; `what` names the record in
/// errors.
pub fn mcap_writer(
    file: File,
    what: &str,
    lossless: bool,
) -> io::Result<RecordWriter<CycleRecord>> {
    let mut writer =
        mcap::Writer::new(BufWriter::with_capacity(1 << 16, file)).map_err(mcap_error)?;
    let row_schema_id = add_schema(&mut writer, CYCLE_SCHEMA_NAME, &cycle_schema())?;
    let timing_schema_id = add_schema(&mut writer, TIMING_SCHEMA_NAME, &timing_schema())?;
    let timing_channel_id = add_channel(&mut writer, timing_schema_id, TIMING_TOPIC)?;
    let sink = McapSink {
        writer: Some(writer),
        row_schema_id,
        timing_channel_id,
        channels: Vec::new(),
        sequence: 0,
    };
    RecordWriter::spawn(what, sink, lossless)
}

#[cfg(test)]
mod tests {
    use super::super::csv::tests::sample_row;
    use super::*;

    #[test]
    fn rows_go_to_their_joints_channel_as_json() {
        let path = std::env::temp_dir().join(format!("canjoint-{}.mcap", std::process::id()));
        let writer = mcap_writer(File::create(&path).unwrap(), "r.mcap", true).unwrap();
        for node in [3, 1, 3] {
            writer.push(CycleRecord::Joint(sample_row(node)));
        }
        writer.push(CycleRecord::Timing(TimingRow {
            t_s: 0.002,
            ..TimingRow::default()
        }));
        writer.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        let messages: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(Result::unwrap)
            .collect();
        let topics: Vec<&str> = messages.iter().map(|m| m.channel.topic.as_str()).collect();
        assert_eq!(
            topics,
            [
                "/canjoint/node3/cycle",
                "/canjoint/node1/cycle",
                "/canjoint/node3/cycle",
                TIMING_TOPIC
            ]
        );
        let first: serde_json::Value = serde_json::from_slice(&messages[0].data).unwrap();
        assert_eq!(first["friction_est_nm"], 2.0);
        assert_eq!(messages[0].log_time, 1_000_000);
        assert_eq!(messages[3].log_time, 2_000_000);
        let timing: serde_json::Value = serde_json::from_slice(&messages[3].data).unwrap();
        assert_eq!(
            (timing["t_s"].as_f64(), timing["late"].as_bool()),
            (Some(0.002), Some(false))
        );
        let schema = messages[0].channel.schema.as_ref().unwrap();
        assert_eq!(
            (schema.name.as_str(), schema.encoding.as_str()),
            (CYCLE_SCHEMA_NAME, "jsonschema")
        );
    }

    #[test]
    fn a_full_disk_is_reported() {
        let Ok(full) = File::options().write(true).open("/dev/full") else {
            return;
        };
        // Seeking back for the header may already fail; else the first flush does.
        let written = mcap_writer(full, "--record x.mcap", true).and_then(|writer| {
            writer.push(CycleRecord::Joint(sample_row(0)));
            writer.finish().map_err(io::Error::other)
        });
        let err = written.unwrap_err().to_string();
        assert!(
            err.contains("No space left") || err.contains("x.mcap"),
            "{err}"
        );
    }
}
