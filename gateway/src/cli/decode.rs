//! `gateway decode [--mit-ranges NAME] [FILE|-]`: candump -L lines in, one JSON object per
//! line out. A malformed line or undecodable frame gives `{"line":N,"error":"..."}` and
//! decoding goes on; blank lines are skipped.
//!
//! With `--protocol mit` each frame is classified by its shape: 8 bytes `FF…FC/FD/FE` are
//! enter / exit / zero; a 6- or 7-byte frame, or an 8-byte frame whose first byte equals the
//! low byte of its CAN id (CubeMars replies under the motor id and repeat it in byte 0), is a
//! motor reply; any other 8-byte frame is a command. A command whose position's high byte
//! happens to equal the motor id is therefore shown as a reply.

use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Write};
use std::path::PathBuf;

use anyhow::Context;
use canjoint_protocol::candump::{self, Entry, LogLine, frame_text};
use canjoint_protocol::mit::{self, MitFrame, MitRanges};
use canjoint_protocol::odrive::{self, Body, Message, Profile};
use canjoint_protocol::{Frame, ProtocolError};
use clap::Args;
use serde_json::{Map, Value, json};

use super::Cli;

#[derive(Debug, Args)]
pub struct DecodeArgs {
    /// MIT range preset used to scale frames with --protocol mit.
    #[arg(long, default_value = "ak80-6-v2")]
    pub mit_ranges: String,
    /// candump -L log; `-` or nothing reads standard input.
    pub file: Option<PathBuf>,
}

/// How frames are interpreted.
pub(super) enum Decoder {
    Odrive(Profile),
    Mit(MitRanges),
}

pub fn run(cli: &Cli, args: &DecodeArgs) -> anyhow::Result<()> {
    let decoder = match cli.protocol.odrive_profile() {
        Some(profile) => Decoder::Odrive(profile),
        None => Decoder::Mit(MitRanges::preset(&args.mit_ranges).context("--mit-ranges")?),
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
        raw.clear();
        if input
            .read_until(b'\n', &mut raw)
            .with_context(|| format!("reading {source}"))?
            == 0
        {
            break;
        }
        let value = match std::str::from_utf8(&raw) {
            Ok(text) => {
                let text = text.trim_end_matches(['\n', '\r']);
                if text.trim().is_empty() {
                    continue;
                }
                decode_line(&decoder, number, text)
            }
            Err(_) => json!({ "line": number, "error": "line is not UTF-8 text" }),
        };
        serde_json::to_writer(&mut out, &value)?;
        writeln!(out)?;
    }
    out.flush().context("writing standard output")
}

fn error_object(number: usize, error: String) -> Value {
    json!({ "line": number, "error": error })
}

fn decode_line(decoder: &Decoder, number: usize, text: &str) -> Value {
    let line = match candump::parse_line(text) {
        Ok(line) => line,
        Err(error) => return error_object(number, error.to_string()),
    };
    let mut object = Map::new();
    object.insert("line".into(), json!(number));
    object.insert("timestamp_s".into(), json!(line.timestamp.as_secs_f64()));
    object.insert("interface".into(), json!(line.interface));
    let Some(frame) = line.entry.frame() else {
        return error_frame(object, &line);
    };
    match frame_fields(decoder, &frame) {
        Ok(fields) => {
            object.extend(fields);
            Value::Object(object)
        }
        Err(error) => error_object(number, format!("{}: {error}", frame_text(&frame))),
    }
}

/// The JSON fields of one frame: id, extended, rtr, dlc, then node, message and its fields.
pub(super) fn frame_fields(
    decoder: &Decoder,
    frame: &Frame,
) -> Result<Map<String, Value>, ProtocolError> {
    let mut object = Map::new();
    object.insert("id".into(), json!(hex_id(frame)));
    object.insert("extended".into(), json!(frame.id().is_extended()));
    object.insert("rtr".into(), json!(frame.is_remote()));
    object.insert("dlc".into(), json!(frame.dlc()));
    object.extend(match decoder {
        Decoder::Odrive(profile) => decode_odrive(*profile, frame),
        Decoder::Mit(ranges) => decode_mit(frame, ranges),
    }?);
    Ok(object)
}

fn hex_id(frame: &Frame) -> String {
    if frame.id().is_extended() {
        format!("0x{:08X}", frame.id().raw())
    } else {
        format!("0x{:03X}", frame.id().raw())
    }
}

fn error_frame(mut object: Map<String, Value>, line: &LogLine<'_>) -> Value {
    if let Entry::Error { class, data, len } = line.entry {
        let data: String = data[..usize::from(len.min(8))]
            .iter()
            .map(|b| format!("{b:02X}"))
            .collect();
        object.insert(
            "error_frame".into(),
            json!({ "class": format!("0x{class:08X}"), "dlc": len, "data": data }),
        );
    }
    Value::Object(object)
}

fn decode_odrive(profile: Profile, frame: &Frame) -> Result<Map<String, Value>, ProtocolError> {
    let decoded = odrive::decode(profile, frame)?;
    let (request, fields) = match &decoded.body {
        Body::Request => (true, Map::new()),
        Body::Message(message) => (false, odrive_fields(profile, message)),
    };
    Ok(Map::from_iter([
        ("node".into(), json!(decoded.node_id)),
        ("message".into(), json!(decoded.cmd.name(profile))),
        ("request".into(), json!(request)),
        ("fields".into(), Value::Object(fields)),
    ]))
}

/// The message's fields as a JSON object (serde's externally tagged form, untagged).
fn odrive_fields(profile: Profile, message: &Message) -> Map<String, Value> {
    let mut fields = variant_fields(message);
    if let Message::Heartbeat(heartbeat) = message {
        let other_profile: &[&str] = match profile {
            Profile::Odrive => &[
                "motor_error_flag",
                "encoder_error_flag",
                "controller_error_flag",
            ],
            Profile::OdriveV3 => &["procedure_result"],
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
    match serde_json::to_value(value) {
        Ok(Value::Object(tagged)) => match tagged.into_iter().next() {
            Some((_, Value::Object(fields))) => fields,
            _ => Map::new(),
        },
        _ => Map::new(),
    }
}

fn struct_fields<T: serde::Serialize>(value: &T) -> Map<String, Value> {
    match serde_json::to_value(value) {
        Ok(Value::Object(fields)) => fields,
        _ => Map::new(),
    }
}

fn is_special(payload: &[u8]) -> bool {
    payload.len() == 8
        && payload[..7].iter().all(|b| *b == 0xFF)
        && (0xFC..=0xFE).contains(&payload[7])
}

fn is_reply(frame: &Frame) -> bool {
    let payload = frame.payload();
    match payload.len() {
        6 | 7 => true,
        8 => !is_special(payload) && u32::from(payload[0]) == frame.id().raw() & 0xFF,
        _ => false,
    }
}

fn decode_mit(frame: &Frame, ranges: &MitRanges) -> Result<Map<String, Value>, ProtocolError> {
    let (node, message, fields) = if is_reply(frame) {
        let reply = mit::decode_reply(frame, ranges)?;
        (u32::from(reply.motor_id), "Reply", struct_fields(&reply))
    } else {
        let node = frame.id().raw();
        match mit::decode_host_frame(frame, ranges)? {
            MitFrame::Enter => (node, "Enter_Motor_Mode", Map::new()),
            MitFrame::Exit => (node, "Exit_Motor_Mode", Map::new()),
            MitFrame::Zero => (node, "Set_Zero_Position", Map::new()),
            MitFrame::Command(command) => (node, "Command", struct_fields(&command)),
        }
    };
    Ok(Map::from_iter([
        ("node".into(), json!(node)),
        ("message".into(), json!(message)),
        ("request".into(), json!(false)),
        ("fields".into(), Value::Object(fields)),
    ]))
}
