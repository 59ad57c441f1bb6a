//! `gateway decode [--mit-ranges NAME] [FILE|-]`: candump -L lines in, one JSON object per
//! line out. A malformed line or undecodable frame gives `{"line":N,"error":"..."}` and
//! decoding goes on; blank lines are skipped. Non-finite floats print as `"NaN"`, `"inf"` and
//! `"-inf"`.
//!
//! With `--protocol mit` and `damiao` each frame's direction is told by the CAN id the
//! motors reply under (`--reply-id`, else `[mit] reply_id` of `--config`, else the master id
//! 0): frames under it are replies, 8-byte frames under any other id are host frames, whatever
//! their bytes. Where motors reply under their own id (`--reply-id motor`) the shape decides: a
//! 6- or 7-byte frame, or an 8-byte one whose first byte is its id's low byte, is a reply.
//! Each object says which way the frame went and what told it (`"direction"`,
//! `"direction_by"`).

use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Write};
use std::path::PathBuf;

use anyhow::Context;
use canjoint_gateway::session::MitDialect;
use canjoint_protocol::candump::{self, Entry, frame_text};
use canjoint_protocol::mit::{self, Direction, Heading, MitFrame, MitRanges, ReplyId, ToldBy};
use canjoint_protocol::odrive::{self, Body, Message, Profile};
use canjoint_protocol::{Frame, ProtocolError};
use clap::Args;
use serde::Serialize;
use serde_json::{Map, Value, json};

use crate::args::Cli;
use crate::lines::{Line, read_line};

/// Longest input line decoded, bytes: a candump `-L` line of a 64-byte frame is under 200.
const MAX_LINE_BYTES: u64 = 4096;

#[derive(Debug, Args)]
pub struct DecodeArgs {
    /// MIT range preset used to scale frames with --protocol mit or damiao.
    #[arg(long, default_value = "ak80-6-v2")]
    pub mit_ranges: String,
    /// The CAN id MIT replies come under: a master id (Damiao: the motors' MST_ID), or
    /// `motor` for motors that reply under their own id [default: `[mit] reply_id`, 0].
    #[arg(long, value_name = "ID|motor")]
    pub reply_id: Option<ReplyId>,
    /// candump -L log; `-` or nothing reads standard input.
    pub file: Option<PathBuf>,
}

/// How frames are interpreted.
pub(crate) enum Decoder {
    Odrive(Profile),
    Mit(MitRanges, MitDialect),
}

pub fn run(cli: &Cli, args: &DecodeArgs) -> anyhow::Result<()> {
    let protocol = cli.protocol.assumed();
    let decoder = match protocol.odrive_profile() {
        Some(profile) => Decoder::Odrive(profile),
        None => {
            let mut config = cli.config()?;
            if let Some(reply_id) = args.reply_id {
                config.mit.reply_id = reply_id;
            }
            let ranges = MitRanges::preset(&args.mit_ranges).context("--mit-ranges")?;
            let dialect = config.mit_dialect_of(protocol, 0).context("--reply-id")?;
            Decoder::Mit(ranges, dialect)
        }
    };
    let (source, mut input): (String, Box<dyn BufRead>) = match &args.file {
        Some(path) if path.as_os_str() != "-" => {
            let file =
                File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
            (path.display().to_string(), Box::new(BufReader::new(file)))
        }
        _ => ("standard input".to_owned(), Box::new(io::stdin().lock())),
    };
    let mut out = BufWriter::new(io::stdout().lock());
    let mut raw = Vec::new();
    for number in 1.. {
        let read = read_line(&mut input, &mut raw, MAX_LINE_BYTES)
            .with_context(|| format!("reading {source}"))?;
        let value = match read {
            Line::End => break,
            Line::TooLong => Record::Error {
                line: number,
                error: format!("line longer than {MAX_LINE_BYTES} bytes: no candump line is"),
            },
            Line::Whole => match std::str::from_utf8(&raw) {
                Ok(text) => {
                    let text = text.trim_end_matches(['\n', '\r']);
                    if text.trim().is_empty() {
                        continue;
                    }
                    decode_line(&decoder, number, text)
                }
                Err(_) => Record::Error {
                    line: number,
                    error: "line is not UTF-8 text".to_owned(),
                },
            },
        };
        serde_json::to_writer(&mut out, &value)?;
        writeln!(out)?;
    }
    out.flush().context("writing standard output")
}

/// One output object per input line; keys appear in this order.
#[derive(Serialize)]
#[serde(untagged)]
enum Record<'a> {
    Frame {
        line: usize,
        timestamp_s: f64,
        interface: &'a str,
        id: String,
        extended: bool,
        rtr: bool,
        dlc: u8,
        node: u32,
        message: &'static str,
        request: bool,
        #[serde(skip_serializing_if = "Option::is_none")]
        direction: Option<Direction>,
        #[serde(skip_serializing_if = "Option::is_none")]
        direction_by: Option<ToldBy>,
        fields: Map<String, Value>,
    },
    ErrorFrame {
        line: usize,
        timestamp_s: f64,
        interface: &'a str,
        error_frame: ErrorFrame,
    },
    Error {
        line: usize,
        error: String,
    },
}

#[derive(Serialize)]
struct ErrorFrame {
    class: String,
    dlc: u8,
    data: String,
}

/// What a protocol decoder makes of one frame.
struct Decoded {
    node: u32,
    message: &'static str,
    request: bool,
    /// MIT: which way it went, and what told it.
    heading: Option<Heading>,
    fields: Map<String, Value>,
}

fn decode_line<'a>(decoder: &Decoder, number: usize, text: &'a str) -> Record<'a> {
    let line = match candump::parse_line(text) {
        Ok(line) => line,
        Err(error) => {
            return Record::Error {
                line: number,
                error: error.to_string(),
            };
        }
    };
    let timestamp_s = line.timestamp.as_secs_f64();
    if let Entry::Error { class, data, len } = line.entry {
        let data = data[..usize::from(len.min(8))]
            .iter()
            .map(|b| format!("{b:02X}"))
            .collect();
        let error_frame = ErrorFrame {
            class: format!("0x{class:08X}"),
            dlc: len,
            data,
        };
        return Record::ErrorFrame {
            line: number,
            timestamp_s,
            interface: line.interface,
            error_frame,
        };
    }
    let Some(frame) = line.entry.frame() else {
        return Record::Error {
            line: number,
            error: "not a data or remote frame".to_owned(),
        };
    };
    let decoded = match decoder {
        Decoder::Odrive(profile) => decode_odrive(*profile, &frame),
        Decoder::Mit(ranges, dialect) => decode_mit(&frame, ranges, *dialect),
    };
    match decoded {
        Ok(Decoded {
            node,
            message,
            request,
            heading,
            mut fields,
        }) => {
            fields.values_mut().for_each(shorten_floats);
            Record::Frame {
                line: number,
                timestamp_s,
                interface: line.interface,
                id: hex_id(&frame),
                extended: frame.id().is_extended(),
                rtr: frame.is_remote(),
                dlc: frame.dlc(),
                node,
                message,
                request,
                direction: heading.map(|h| h.direction),
                direction_by: heading.map(|h| h.told_by),
                fields,
            }
        }
        Err(error) => Record::Error {
            line: number,
            error: format!("{}: {error}", frame_text(&frame)),
        },
    }
}

/// Every wire float is an f32: print it with the f32's shortest digits (0.16, not 0.1599999964).
fn shorten_floats(value: &mut Value) {
    match value {
        Value::Number(number) if number.is_f64() => {
            if let Some(short) = number
                .as_f64()
                .and_then(|x| (x as f32).to_string().parse::<f64>().ok())
            {
                *value = json!(short);
            }
        }
        Value::Array(items) => items.iter_mut().for_each(shorten_floats),
        Value::Object(map) => map.values_mut().for_each(shorten_floats),
        _ => {}
    }
}

fn hex_id(frame: &Frame) -> String {
    if frame.id().is_extended() {
        format!("0x{:08X}", frame.id().raw())
    } else {
        format!("0x{:03X}", frame.id().raw())
    }
}

fn decode_odrive(profile: Profile, frame: &Frame) -> Result<Decoded, ProtocolError> {
    let decoded = odrive::decode(profile, frame)?;
    let (request, fields) = match &decoded.body {
        Body::Request => (true, Map::new()),
        Body::Message(message) => (false, odrive_fields(profile, message)),
    };
    Ok(Decoded {
        node: u32::from(decoded.node_id),
        message: decoded.cmd.name(profile),
        request,
        heading: None,
        fields,
    })
}

/// The message's fields as a JSON object (serde's externally tagged form, untagged).
fn odrive_fields(profile: Profile, message: &Message) -> Map<String, Value> {
    let mut fields = variant_fields(message);
    if let Message::Heartbeat(heartbeat) = message {
        let other_profile: &[&str] = match profile {
            Profile::Fw06 => &[
                "motor_error_flag",
                "encoder_error_flag",
                "controller_error_flag",
            ],
            Profile::Fw05 => &["procedure_result"],
        };
        for key in other_profile {
            fields.remove(*key);
        }
        let names = odrive::axis_error_names(profile, heartbeat.axis_error);
        fields.insert("axis_error_names".into(), json!(names));
    }
    fields
}

/// The fields of an enum value serialised by serde: `{"Variant": {...}}` gives `{...}`;
/// a unit variant (a bare string) gives no fields.
fn variant_fields<T: serde::Serialize>(value: &T) -> Map<String, Value> {
    match to_json(value) {
        Value::Object(tagged) => match tagged.into_iter().next() {
            Some((_, Value::Object(fields))) => fields,
            _ => Map::new(),
        },
        _ => Map::new(),
    }
}

fn struct_fields<T: serde::Serialize>(value: &T) -> Map<String, Value> {
    match to_json(value) {
        Value::Object(fields) => fields,
        _ => Map::new(),
    }
}

/// `value` as JSON with its non-finite floats as the strings `"NaN"`, `"inf"` and `"-inf"`
/// (a drive can send them, and serde_json's `null` would not say which). CBOR's data model
/// keeps them: each `null` that is a non-finite float there gets its name.
fn to_json<T: serde::Serialize>(value: &T) -> Value {
    let mut json = serde_json::to_value(value).unwrap_or(Value::Null);
    if let Ok(cbor) = ciborium::Value::serialized(value) {
        name_non_finite(&mut json, &cbor);
    }
    json
}

fn name_non_finite(json: &mut Value, cbor: &ciborium::Value) {
    use ciborium::Value as Cbor;
    match (json, cbor) {
        (json @ Value::Null, Cbor::Float(x)) if !x.is_finite() => {
            *json = json!(if x.is_nan() {
                "NaN"
            } else if *x > 0.0 {
                "inf"
            } else {
                "-inf"
            });
        }
        (Value::Array(items), Cbor::Array(cbor_items)) => {
            for (item, cbor_item) in items.iter_mut().zip(cbor_items) {
                name_non_finite(item, cbor_item);
            }
        }
        (Value::Object(fields), Cbor::Map(entries)) => {
            for (key, cbor_value) in entries {
                if let Some(field) = key.as_text().and_then(|k| fields.get_mut(k)) {
                    name_non_finite(field, cbor_value);
                }
            }
        }
        (json, Cbor::Tag(_, inner)) => name_non_finite(json, inner),
        _ => {}
    }
}

fn decode_mit(
    frame: &Frame,
    ranges: &MitRanges,
    dialect: MitDialect,
) -> Result<Decoded, ProtocolError> {
    let (reply_id, damiao) = match dialect {
        MitDialect::Standard { reply_id } => (reply_id, false),
        MitDialect::Damiao { master_id } => (ReplyId::Master(master_id), true),
    };
    let heading = mit::heading(frame, reply_id);
    let (node, message, fields) = match (heading.direction, damiao) {
        (Direction::FromMotor, true) => {
            let reply = mit::decode_damiao_reply(frame, ranges)?;
            (u32::from(reply.motor_id), "Reply", struct_fields(&reply))
        }
        (Direction::FromMotor, false) => {
            let reply = mit::decode_reply(frame, ranges)?;
            (u32::from(reply.motor_id), "Reply", struct_fields(&reply))
        }
        (Direction::ToMotor, _) => {
            let node = frame.id().raw();
            let name = |mit: &'static str, damiao_name: &'static str| {
                if damiao { damiao_name } else { mit }
            };
            match mit::decode_host_frame(frame, ranges)? {
                MitFrame::Enter => (node, name("Enter_Motor_Mode", "Enable"), Map::new()),
                MitFrame::Exit => (node, name("Exit_Motor_Mode", "Disable"), Map::new()),
                MitFrame::Zero => (node, "Set_Zero_Position", Map::new()),
                MitFrame::ClearError => (node, "Clear_Error", Map::new()),
                MitFrame::Command(command) => (node, "Command", struct_fields(&command)),
            }
        }
    };
    Ok(Decoded {
        node,
        message,
        request: false,
        heading: Some(heading),
        fields,
    })
}

/// One live frame as `monitor` prints it: the `decode` object without line and interface.
pub(crate) fn frame_json(decoder: &Decoder, frame: &Frame) -> Result<Value, ProtocolError> {
    let mut decoded = match decoder {
        Decoder::Odrive(profile) => decode_odrive(*profile, frame),
        Decoder::Mit(ranges, dialect) => decode_mit(frame, ranges, *dialect),
    }?;
    decoded.fields.values_mut().for_each(shorten_floats);
    Ok(json!({
        "id": hex_id(frame),
        "rtr": frame.is_remote(),
        "dlc": frame.dlc(),
        "node": decoded.node,
        "message": decoded.message,
        "request": decoded.request,
        "direction": decoded.heading.map(|h| h.direction),
        "direction_by": decoded.heading.map(|h| h.told_by),
        "fields": decoded.fields,
    }))
}
