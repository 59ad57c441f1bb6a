//! python-can's socketcand client (README: "python-can's `interface="socketcand"` client works
//! against `--listen`") keeps working while another client sends malformed input through the
//! same sim-node: the sim-node drops what it cannot parse without an `< error … >` reply
//! (python-can's client cannot handle one) and forwards nothing malformed, so python-can
//! goes on receiving the node's heartbeats and the next good frame, and can still send.
//!
//! The python side is tests/python/socketcand_survives.py, run with `$CANJOINT_PYTHON` (a
//! venv with python-can, made by scripts/test.sh). Without it the test says it is skipped.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use canjoint_protocol::socketcand::{Message as Sc, Splitter};
use canjoint_system_tests::lines::LineChild;
use canjoint_system_tests::process::{Scratch, exclusive, wait_bounded};
use canjoint_system_tests::scenarios::NODE;
use canjoint_system_tests::sim_node::{SimNode, Transport};
use canjoint_system_tests::{ODRIVE, build_binaries};

/// The good frame sent after the malformed ones (a node id no sim-node node has).
const MARKER_ID: u32 = 0x7E5;
/// The frame the python client sends at the end.
const PYTHON_ID: u32 = 0x7E1;

/// Malformed or out-of-place messages a client may send after `rawmode`.
const MALFORMED: &[&str] = &[
    "< send 123 9 00 01 02 03 04 05 06 07 08 >",
    "< send 123 2 zz 00 >",
    "< send XYZ 1 00 >",
    "< send 1FFFFFFFF 1 00 >",
    "< send 123 >",
    "< send 123 3 01 02 >",
    "< frame 123 1.000000 00 >",
    "< open vcan1 >",
    "< no-such-command >",
    "<>",
    "< >",
    "stray text outside brackets",
    "< send 123 1 \u{00e9} >",
];

fn script() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("python/socketcand_survives.py")
}

/// A raw-mode client of our own, to send the malformed messages and see the python
/// client's frame.
fn raw_client(addr: &str) -> (TcpStream, Splitter) {
    let mut stream = TcpStream::connect(addr).expect("connect");
    stream
        .set_read_timeout(Some(Duration::from_secs(3)))
        .unwrap();
    let mut buf = [0u8; 64];
    for (send, wanted) in [
        (None, "< hi >"),
        (Some("< open vcan0 >"), "< ok >"),
        (Some("< rawmode >"), "< ok >"),
    ] {
        if let Some(text) = send {
            stream.write_all(text.as_bytes()).unwrap();
        }
        let n = stream.read(&mut buf).unwrap();
        assert_eq!(String::from_utf8_lossy(&buf[..n]), wanted, "handshake");
    }
    (stream, Splitter::new())
}

/// Whether `id` comes by on `stream` within `limit`.
fn sees(stream: &mut TcpStream, splitter: &mut Splitter, id: u32, limit: Duration) -> bool {
    let end = Instant::now() + limit;
    let mut buf = [0u8; 8192];
    while Instant::now() < end {
        let n = match stream.read(&mut buf) {
            Ok(0) | Err(_) => return false,
            Ok(n) => n,
        };
        splitter.push(&buf[..n]);
        while let Some(text) = splitter.next_message() {
            if let Ok(Ok(Sc::Frame(frame, _))) = text.map(|t| Sc::parse(&t)) {
                if frame.id().raw() == id {
                    return true;
                }
            }
        }
    }
    false
}

#[test]
fn python_can_survives_malformed_input_through_the_sim_node() {
    let Some(python) = std::env::var_os("CANJOINT_PYTHON") else {
        eprintln!("skipped: CANJOINT_PYTHON not set (scripts/test.sh sets it)");
        return;
    };
    let _slot = exclusive();
    build_binaries();
    let scratch = Scratch::new("python-can");
    let node = SimNode::start(&Transport::Socketcand, ODRIVE, NODE, &[], &scratch);
    let (host, port) = node.address().split_once(':').expect("HOST:PORT");
    let mut command = Command::new(&python);
    command
        .arg(script())
        .args([host, port, &NODE.to_string(), &format!("{MARKER_ID:X}")])
        .stdin(Stdio::piped());
    let mut child = LineChild::spawn(command, "the python client", &scratch.path("python.stderr"));
    let ready = child.expect_line(Duration::from_secs(20));
    assert_eq!(ready, "ready", "the python client did not get ready");

    let (mut raw, mut splitter) = raw_client(node.address());
    for message in MALFORMED {
        raw.write_all(message.as_bytes()).unwrap();
    }
    let too_long = format!("< send 123 1 {} >", "00 ".repeat(200));
    raw.write_all(too_long.as_bytes()).unwrap();
    raw.write_all(format!("< send {MARKER_ID:X} 2 C0 DE >").as_bytes())
        .unwrap();
    assert!(
        sees(&mut raw, &mut splitter, 0x61, Duration::from_secs(2)),
        "our raw client lost the node's heartbeat after the malformed input"
    );

    let mut stdin = child.child.0.stdin.take().unwrap();
    stdin.write_all(b"go\n").unwrap();
    drop(stdin);
    let python_sent = sees(&mut raw, &mut splitter, PYTHON_ID, Duration::from_secs(5));
    let (status, _) = wait_bounded(&mut child.child, Duration::from_secs(20), "python client");
    let summary = child.expect_line(Duration::from_secs(5));
    drop(node);
    eprintln!("python client: {status}; {summary}");
    assert!(status.success(), "python-can failed: {}", child.stderr());
    let summary: serde_json::Value = serde_json::from_str(&summary)
        .unwrap_or_else(|e| panic!("python summary {summary:?}: {e}"));
    assert!(
        summary["heartbeats_before"].as_u64() >= Some(3),
        "no heartbeats before: {summary}"
    );
    assert!(
        summary["heartbeats_after"].as_u64() >= Some(4),
        "python-can stopped receiving heartbeats after the malformed input: {summary}"
    );
    assert_eq!(
        summary["marker"],
        serde_json::json!(["c0de"]),
        "the good frame after the malformed ones, exactly once: {summary}"
    );
    let ids: Vec<u64> = summary["ids_after"]
        .as_array()
        .expect("ids_after")
        .iter()
        .filter_map(|v| v.as_u64())
        .collect();
    assert!(
        ids.iter()
            .all(|&id| id == u64::from(MARKER_ID) || id >> 5 == u64::from(NODE)),
        "frames nobody sent well reached python-can: ids {ids:x?}"
    );
    assert!(
        python_sent,
        "python-can's own frame did not come through the sim-node"
    );
}
