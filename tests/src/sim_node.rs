//! The real `sim-node` binary on a transport: socketcand raw mode on a free port of
//! 127.0.0.1, or a SocketCAN interface (vcan0, where the kernel has one).

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use crate::process::Scratch;
use crate::{Child, Protocol, binary};

/// How long the sim-node may take to start listening.
const START_LIMIT: Duration = Duration::from_secs(10);
/// How long a SocketCAN sim-node is given to open its interface before it counts as up.
const CAN_SETTLE: Duration = Duration::from_millis(300);
/// The sim-node ends by itself after this long, should a test process die without dropping it.
const BACKSTOP_S: &str = "120";

/// Where the sim-node serves and the gateway connects.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Transport {
    /// socketcand raw mode over TCP on 127.0.0.1 (port chosen by the sim-node).
    Socketcand,
    /// A SocketCAN interface such as `vcan0`.
    SocketCan(String),
}

/// A running sim-node, killed by PID when dropped.
#[derive(Debug)]
pub struct SimNode {
    child: Child,
    bus: String,
}

impl SimNode {
    /// Starts `sim-node --protocol P --node N [--fault F]…` on `transport`; its stderr goes to
    /// `sim-node.log` in `scratch`.
    pub fn start(
        transport: &Transport,
        protocol: Protocol,
        node: u8,
        faults: &[&str],
        scratch: &Scratch,
    ) -> Self {
        let mut command = Command::new(binary("canjoint-sim", "sim-node"));
        match transport {
            Transport::Socketcand => command.args(["--listen", "127.0.0.1:0"]),
            Transport::SocketCan(interface) => command.args(["--bus", interface]),
        };
        command
            .args([
                "--protocol",
                protocol.cli_name(),
                "--node",
                &node.to_string(),
            ])
            .args(["--duration", BACKSTOP_S]);
        for fault in faults {
            command.args(["--fault", fault]);
        }
        let log = File::create(scratch.path("sim-node.log")).expect("sim-node log file");
        let mut child = Child(
            command
                .env("RUST_LOG", "warn")
                .stdin(Stdio::null())
                .stdout(Stdio::piped())
                .stderr(log)
                .spawn()
                .expect("start sim-node"),
        );
        let bus = match transport {
            Transport::Socketcand => {
                let addr = listening_address(&mut child);
                format!("socketcand://{addr}/vcan0")
            }
            Transport::SocketCan(interface) => {
                std::thread::sleep(CAN_SETTLE);
                if let Ok(Some(status)) = child.0.try_wait() {
                    panic!(
                        "sim-node --bus {interface} ended at once ({status}): {}",
                        std::fs::read_to_string(scratch.path("sim-node.log")).unwrap_or_default()
                    );
                }
                interface.clone()
            }
        };
        SimNode { child, bus }
    }

    /// The gateway's `--bus` value for this node.
    pub fn bus(&self) -> &str {
        &self.bus
    }

    /// Kills the sim-node now (SIGKILL by PID) and reaps it.
    pub fn kill(&mut self) {
        self.child.0.kill().expect("kill sim-node");
        self.child.0.wait().expect("reap sim-node");
    }
}

/// Reads `listening 127.0.0.1:PORT` from the first stdout line, bounded by [`START_LIMIT`].
fn listening_address(child: &mut Child) -> String {
    let stdout = child.0.stdout.take().expect("piped stdout");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut reader = BufReader::new(stdout);
        let mut line = String::new();
        let _ = reader.read_line(&mut line);
        let _ = tx.send(line);
        // Keep the pipe open (and drained) for as long as the sim-node lives.
        for _ in reader.lines() {}
    });
    let line = rx
        .recv_timeout(START_LIMIT)
        .unwrap_or_else(|_| panic!("sim-node printed no address within {START_LIMIT:?}"));
    let addr = line
        .trim()
        .strip_prefix("listening ")
        .unwrap_or_else(|| panic!("sim-node's first line: {line:?}"));
    assert!(addr.starts_with("127.0.0.1:"), "not loopback: {addr}");
    addr.to_owned()
}
