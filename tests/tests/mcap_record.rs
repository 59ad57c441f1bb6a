//! `--record FILE.mcap` writes what `--record FILE.csv` writes, plus the cycle timing, in a
//! file that an independent reader opens: the `mcap` Python package (the format's reference
//! reader, in the venv that scripts/test.sh makes; `$CANJOINT_PYTHON`) reads the file of a
//! two-joint step. Every joint message must equal the CSV row of the same deterministic run, on
//! its joint's channel, and every cycle must have one timing message at the time of its rows;
//! each message has its time in ns and the fields that its channel's JSON Schema describes.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use canjoint_system_tests::cli::{SHORT_STEP, gateway};
use canjoint_system_tests::process::Scratch;
use canjoint_system_tests::records::read_csv;
use serde_json::Value;

/// Long enough for a debug build of a 0.5 s virtual-time run beside two CPU hogs.
const LIMIT: Duration = Duration::from_secs(60);

fn reader() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("python/read_mcap.py")
}

fn step_recorded(scratch: &Scratch, file: &str) {
    let path = scratch.path(file);
    let args = [
        &["--node", "0,1"][..],
        &SHORT_STEP,
        &["--record", path.to_str().unwrap()],
    ]
    .concat();
    gateway(&args, scratch, LIMIT).assert_exit(0, LIMIT);
}

#[test]
fn the_mcap_record_holds_the_csv_rows_on_a_channel_per_joint() {
    let Some(python) = std::env::var_os("CANJOINT_PYTHON") else {
        eprintln!("skipped: CANJOINT_PYTHON not set (scripts/test.sh sets it)");
        return;
    };
    let scratch = Scratch::new("mcap-record");
    step_recorded(&scratch, "run.csv");
    step_recorded(&scratch, "run.mcap");
    let csv = read_csv(&scratch.path("run.csv"));

    let read = Command::new(&python)
        .arg(reader())
        .arg(scratch.path("run.mcap"))
        .output()
        .expect("run the python mcap reader");
    assert!(
        read.status.success(),
        "read_mcap.py: {}",
        String::from_utf8_lossy(&read.stderr)
    );
    let text = String::from_utf8(read.stdout).expect("utf-8");
    let mut lines = text
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap());
    let summary = lines.next().expect("the summary line");
    let messages: Vec<Value> = lines.collect();

    // A JSON Schema for the rows, whose properties are the CSV's columns, and one for the
    // timing; a channel per joint, and the timing channel.
    let schemas: Vec<(&str, &Value)> = summary["schemas"]
        .as_array()
        .unwrap()
        .iter()
        .map(|schema| {
            assert_eq!(schema["encoding"], "jsonschema", "{schema}");
            (
                schema["name"].as_str().unwrap(),
                &schema["data"]["properties"],
            )
        })
        .collect();
    let properties_of = |name: &str| {
        schemas
            .iter()
            .find(|(n, _)| *n == name)
            .unwrap_or_else(|| panic!("no schema {name}: {summary}"))
            .1
            .as_object()
            .unwrap()
    };
    assert_eq!(schemas.len(), 2, "{summary}");
    let row_properties = properties_of("canjoint.CycleRow");
    let timing_properties = properties_of("canjoint.TimingRow");
    let columns: BTreeSet<&str> = csv.columns.iter().map(String::as_str).collect();
    assert_eq!(
        row_properties
            .keys()
            .map(String::as_str)
            .collect::<BTreeSet<_>>(),
        columns
    );
    let timing_fields = [
        "t_s",
        "dt_s",
        "latency_s",
        "age_s",
        "late",
        "late_cycles",
        "lost_cycles",
        "bus_load_pct",
    ];
    assert_eq!(
        timing_properties
            .keys()
            .map(String::as_str)
            .collect::<BTreeSet<_>>(),
        timing_fields.into_iter().collect()
    );
    let mut topics: Vec<(&str, &str, &str)> = summary["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c["topic"].as_str().unwrap(),
                c["message_encoding"].as_str().unwrap(),
                c["schema"].as_str().unwrap(),
            )
        })
        .collect();
    topics.sort();
    assert_eq!(
        topics,
        [
            ("/canjoint/node0/cycle", "json", "canjoint.CycleRow"),
            ("/canjoint/node1/cycle", "json", "canjoint.CycleRow"),
            ("/canjoint/timing", "json", "canjoint.TimingRow"),
        ]
    );
    assert_eq!(summary["message_count"], messages.len());

    // Every row, in order, on its joint's channel; one timing message per cycle, after its
    // rows and at their time.
    let (timings, rows): (Vec<&Value>, Vec<&Value>) = messages
        .iter()
        .partition(|m| m["topic"] == "/canjoint/timing");
    assert!(csv.rows.len() > 900, "{} rows", csv.rows.len());
    assert_eq!(rows.len(), csv.rows.len());
    // Two joints: a cycle has the rows of one or both.
    assert!(
        (rows.len() / 2..=rows.len()).contains(&timings.len()),
        "{} timing messages for {} rows",
        timings.len(),
        rows.len()
    );
    let mut previous_sequence = -1_i64;
    // The time of the first row of the cycle whose timing is still to come.
    let mut cycle_t_s: Option<f64> = None;
    let (mut row_k, mut late) = (0, 0);
    for (k, message) in messages.iter().enumerate() {
        let data = message["data"].as_object().unwrap();
        let properties = if message["topic"] == "/canjoint/timing" {
            let t_s = data["t_s"].as_f64().unwrap();
            let rows_t_s = cycle_t_s.take();
            assert_eq!(
                Some(t_s),
                rows_t_s,
                "message {k}: timing at {t_s} s, its cycle's first row at {rows_t_s:?} s"
            );
            assert!(
                data["dt_s"].as_f64().unwrap() >= 0.0,
                "message {k}: {message}"
            );
            late += usize::from(data["late"].as_bool().unwrap());
            timing_properties
        } else {
            let row = &csv.rows[row_k];
            row_k += 1;
            for (column, &want) in csv.columns.iter().zip(row) {
                let got = &data[column];
                let same = match got {
                    Value::Null => want.is_nan(),
                    Value::Bool(b) => want == f64::from(u8::from(*b)),
                    // serde_json's default float parsing may be one ulp off.
                    Value::Number(n) => n
                        .as_f64()
                        .is_some_and(|got| (got - want).abs() <= 2.0 * f64::EPSILON * want.abs()),
                    _ => false,
                };
                assert!(
                    same,
                    "message {k}, {column}: {got} in the MCAP, {want} in the CSV"
                );
            }
            let node = data["node"].as_u64().unwrap();
            assert_eq!(message["topic"], format!("/canjoint/node{node}/cycle"));
            cycle_t_s.get_or_insert(data["t_s"].as_f64().unwrap());
            row_properties
        };
        assert_eq!(
            data.keys().collect::<BTreeSet<_>>(),
            properties.keys().collect::<BTreeSet<_>>(),
            "message {k}"
        );
        for (field, value) in data {
            let kind = match value {
                Value::Null => "null",
                Value::Bool(_) => "boolean",
                Value::Number(n) if n.is_u64() && properties[field]["type"] == "integer" => {
                    "integer"
                }
                _ => "number",
            };
            let allowed = match &properties[field]["type"] {
                Value::Array(kinds) => kinds.iter().any(|k| k == kind),
                kinds => kinds == kind,
            };
            assert!(
                allowed,
                "message {k}, {field}: {value} is not of {}",
                properties[field]["type"]
            );
        }
        let t_s = data["t_s"].as_f64().unwrap();
        let log_time_ns = message["log_time"].as_u64().unwrap();
        assert!(
            (log_time_ns as f64 - t_s * 1e9).abs() <= 1.0,
            "message {k}: log time {log_time_ns} ns for t = {t_s} s"
        );
        let sequence = message["sequence"].as_i64().unwrap();
        assert!(
            sequence > previous_sequence,
            "message {k}: sequence {sequence}"
        );
        previous_sequence = sequence;
    }
    assert_eq!(cycle_t_s, None, "the last cycle has no timing message");
    // A virtual-time run is never late.
    assert_eq!(late, 0);
}
