//! The real `sim-node` binary on a transport: socketcand raw mode on a free port of
//! 127.0.0.1, or a SocketCAN interface (vcan0, where the kernel has one).

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use crate::process::{Scratch, Signal, realtime_permitted};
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
    log: PathBuf,
}

/// What else a sim-node is started with.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// `--fault` specs.
    pub faults: Vec<String>,
    /// Text of a `--config` TOML file (`[plant]`, `[node]`).
    pub config: Option<String>,
    /// More arguments, e.g. `["--quirk", "reset-on-close"]`.
    pub args: Vec<String>,
    /// Name of the files in the scratch directory (default `sim-node`).
    pub label: Option<String>,
    /// Text of an `--arm` file: the sim serves that arm (its joints' nodes, no `--node`).
    pub arm: Option<String>,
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
        let options = Options {
            faults: faults.iter().map(|f| f.to_string()).collect(),
            ..Options::default()
        };
        Self::start_with(transport, protocol, node, &options, scratch)
    }

    /// Starts a sim-node with `options`, with `--rt` where the machine permits it
    /// ([`realtime_permitted`]).
    pub fn start_with(
        transport: &Transport,
        protocol: Protocol,
        node: u8,
        options: &Options,
        scratch: &Scratch,
    ) -> Self {
        Self::start_nodes(transport, protocol, &[node], options, scratch)
    }

    /// [`SimNode::start_with`] with one or several nodes on the one bus (`--node 1,2,…`).
    pub fn start_nodes(
        transport: &Transport,
        protocol: Protocol,
        nodes: &[u8],
        options: &Options,
        scratch: &Scratch,
    ) -> Self {
        let label = options.label.as_deref().unwrap_or("sim-node");
        let mut command = Command::new(binary("canjoint-sim", "sim-node"));
        match transport {
            Transport::Socketcand => command.args(["--listen", "127.0.0.1:0"]),
            Transport::SocketCan(interface) => command.args(["--bus", interface]),
        };
        command.args(["--protocol", protocol.cli_name()]);
        match &options.arm {
            Some(text) => {
                let path = scratch.path(&format!("{label}-arm.toml"));
                std::fs::write(&path, text).expect("sim-node arm file");
                command.arg("--arm").arg(path);
            }
            None => {
                command.args(["--node", &node_list(nodes)]);
            }
        }
        command.args(["--duration", BACKSTOP_S]);
        for fault in &options.faults {
            command.args(["--fault", fault]);
        }
        if let Some(text) = &options.config {
            let path = scratch.path(&format!("{label}.toml"));
            std::fs::write(&path, text).expect("sim-node config");
            command.arg("--config").arg(path);
        }
        command.args(&options.args);
        if realtime_permitted() {
            command.arg("--rt");
        }
        let log_path = scratch.path(&format!("{label}.log"));
        let log = File::create(&log_path).expect("sim-node log file");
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
                let addr = listening_address(&mut child, &log_path);
                format!("socketcand://{addr}/vcan0")
            }
            Transport::SocketCan(interface) => {
                std::thread::sleep(CAN_SETTLE);
                if let Ok(Some(status)) = child.0.try_wait() {
                    panic!(
                        "sim-node --bus {interface} ended at once ({status}): {}",
                        std::fs::read_to_string(&log_path).unwrap_or_default()
                    );
                }
                interface.clone()
            }
        };
        SimNode {
            child,
            bus,
            log: log_path,
        }
    }

    /// The gateway's `--bus` value for this node.
    pub fn bus(&self) -> &str {
        &self.bus
    }

    /// `HOST:PORT` of a socketcand sim-node.
    pub fn address(&self) -> &str {
        self.bus
            .strip_prefix("socketcand://")
            .and_then(|rest| rest.split('/').next())
            .expect("a socketcand sim-node")
    }

    /// Whether the sim-node is still running.
    pub fn is_running(&mut self) -> bool {
        matches!(self.child.0.try_wait(), Ok(None))
    }

    /// What the sim-node wrote on stderr so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Sends `signal` to the sim-node, by its PID.
    pub fn signal(&self, signal: Signal) {
        crate::process::signal(&self.child, signal);
    }

    /// Kills the sim-node now (SIGKILL by PID) and reaps it.
    pub fn kill(&mut self) {
        self.child.0.kill().expect("kill sim-node");
        self.child.0.wait().expect("reap sim-node");
    }
}

/// `--node` text of `nodes`: `1,2,3`.
pub fn node_list(nodes: &[u8]) -> String {
    nodes
        .iter()
        .map(u8::to_string)
        .collect::<Vec<_>>()
        .join(",")
}

/// Reads `listening 127.0.0.1:PORT` from the first stdout line, bounded by [`START_LIMIT`]
/// (on timeout the panic shows the stderr `log`).
fn listening_address(child: &mut Child, log: &Path) -> String {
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
    let line = rx.recv_timeout(START_LIMIT).unwrap_or_else(|_| {
        panic!(
            "sim-node printed no address within {START_LIMIT:?}: {}",
            std::fs::read_to_string(log).unwrap_or_default()
        )
    });
    let addr = line
        .trim()
        .strip_prefix("listening ")
        .unwrap_or_else(|| panic!("sim-node's first line: {line:?}"));
    assert!(addr.starts_with("127.0.0.1:"), "not loopback: {addr}");
    addr.to_owned()
}
