//! `gateway serve` as a child process: JSON command lines go to its stdin, and its stdout (one
//! reply line per command, `{"state":…}` lines at `--state-rate`) is read on a thread of its
//! own, so the child can never block on a full pipe. Every wait is bounded; the child and the
//! sim-node are killed by PID when dropped.
//!
//! [`SimNodes`] starts a `sim-node` with one or several nodes on a free port of 127.0.0.1
//! (a [`SimNode`] over socketcand, `--rt` where [`realtime_permitted`]).
//!
//! ```
//! use canjoint_system_tests::serve::State;
//!
//! let line = r#"{"state":{"seq":7,"t_s":0.5,"phase":"running","fault":null,"joints":[
//!     {"node":3,"q_rad":0.1,"qd_rad_s":0.2,"tau_m_nm":2.5,"torque_out_nm":null,
//!      "reference":{"q_rad":0.1,"qd_rad_s":0.2,"qdd_rad_s2":0.0},
//!      "motion":{"id":4,"kind":"velocity","elapsed_s":0.3,"origin_rad":0.0}}]}}"#;
//! let state = State::parse(line).unwrap();
//! assert_eq!((state.phase(), state.seq()), ("running", 7));
//! let joint = state.joint(3);
//! assert_eq!((joint.motion_id, joint.kind.as_str()), (4, "velocity"));
//! assert!(joint.torque_out_nm.is_nan()); // null: the drive closes the loop
//! ```

use std::collections::VecDeque;
use std::ffi::OsString;
use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::gateway::{TEST_MAX_MISSED_CYCLES, TEST_OVERRUN_MAX_FRACTION};
pub use crate::process::exclusive;
use crate::process::{Scratch, exit_code, realtime_permitted};
pub use crate::sim_node::node_list;
use crate::sim_node::{Options, SimNode, Transport};
use crate::{Child, Protocol, binary};

/// How long a command's reply may take (the server answers within a cycle or two; the margin
/// is for a loaded machine).
pub const REPLY_LIMIT: Duration = Duration::from_secs(5);
/// How long bringing the joints up may take before the first `running` state.
pub const START_LIMIT: Duration = Duration::from_secs(15);
/// A gateway configuration for these tests: `[control]` with the tests' missed-cycle allowance
/// (see [`TEST_MAX_MISSED_CYCLES`]) plus `control` (more `[control]` keys, one per line), then
/// `rest` (other sections).
pub fn test_config(control: &str, rest: &str) -> String {
    format!(
        "[control]\nmax_missed_cycles = {TEST_MAX_MISSED_CYCLES}\noverrun_max_fraction = {TEST_OVERRUN_MAX_FRACTION}\n{control}\n{rest}\n"
    )
}

/// A running `sim-node --listen 127.0.0.1:0` with one or several nodes, killed by PID when
/// dropped.
#[derive(Debug)]
pub struct SimNodes(SimNode);

impl SimNodes {
    /// Starts `sim-node --protocol P --node N,… [--config FILE] [--rt]`; `config` is the TOML
    /// of its `--config` file (`[node]`, `[plant]`), if any. Its stderr goes to
    /// `sim-node.log` in `scratch`.
    pub fn start(
        protocol: Protocol,
        nodes: &[u8],
        config: Option<&str>,
        scratch: &Scratch,
    ) -> Self {
        let options = Options {
            config: config.map(str::to_owned),
            ..Options::default()
        };
        SimNodes(SimNode::start_nodes(
            &Transport::Socketcand,
            protocol,
            nodes,
            &options,
            scratch,
        ))
    }

    /// The gateway's `--bus` value.
    pub fn bus(&self) -> &str {
        self.0.bus()
    }

    /// Whether the sim-node is still running.
    pub fn is_running(&mut self) -> bool {
        self.0.is_running()
    }

    /// Its stderr so far.
    pub fn log(&self) -> String {
        self.0.log()
    }
}

/// One joint of a state line.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub node: u8,
    pub q_rad: f64,
    pub qd_rad_s: f64,
    /// Measured motor torque at the link, N·m.
    pub tau_m_nm: f64,
    /// Torque sent, N·m (NaN where the line has null).
    pub torque_out_nm: f64,
    /// The reference position and velocity, for motions that track one.
    pub reference: Option<(f64, f64)>,
    /// The motion's id (0: the idle behaviour) and kind.
    pub motion_id: u64,
    pub kind: String,
    /// Seconds since the motion's first cycle.
    pub elapsed_s: f64,
}

/// A `{"state":{…}}` line: the server's snapshot.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// The snapshot object.
    pub value: Value,
    /// When the test read it.
    pub read_at: Instant,
}

fn number(value: &Value, key: &str) -> f64 {
    match &value[key] {
        Value::Null => f64::NAN,
        v => v
            .as_f64()
            .unwrap_or_else(|| panic!("`{key}` is not a number in {value}")),
    }
}

impl State {
    /// Parses a state line (`None` for any other line).
    pub fn parse(line: &str) -> Option<State> {
        let mut value: Value = serde_json::from_str(line).ok()?;
        let state = value.get_mut("state")?.take();
        state.is_object().then(|| State {
            value: state,
            read_at: Instant::now(),
        })
    }

    /// `starting`, `running`, `idle` or `stopped`.
    pub fn phase(&self) -> &str {
        self.value["phase"].as_str().unwrap_or("?")
    }

    /// Cycle number.
    pub fn seq(&self) -> u64 {
        self.value["seq"].as_u64().unwrap_or(0)
    }

    /// The cycle's time, bus clock, s.
    pub fn t_s(&self) -> f64 {
        number(&self.value, "t_s")
    }

    /// Why the server stopped, once it has.
    pub fn fault(&self) -> Option<&str> {
        self.value["fault"].as_str()
    }

    /// Every joint of the snapshot, in configuration order (none before the first cycle).
    pub fn joints(&self) -> Vec<Joint> {
        let Some(joints) = self.value["joints"].as_array() else {
            return Vec::new();
        };
        joints
            .iter()
            .map(|j| Joint {
                node: j["node"]
                    .as_u64()
                    .and_then(|n| u8::try_from(n).ok())
                    .unwrap_or(255),
                q_rad: number(j, "q_rad"),
                qd_rad_s: number(j, "qd_rad_s"),
                tau_m_nm: number(j, "tau_m_nm"),
                torque_out_nm: number(j, "torque_out_nm"),
                reference: j["reference"].is_object().then(|| {
                    (
                        number(&j["reference"], "q_rad"),
                        number(&j["reference"], "qd_rad_s"),
                    )
                }),
                motion_id: j["motion"]["id"].as_u64().unwrap_or(u64::MAX),
                kind: j["motion"]["kind"].as_str().unwrap_or("?").to_owned(),
                elapsed_s: number(&j["motion"], "elapsed_s"),
            })
            .collect()
    }

    /// The joint of `node`, if the snapshot has it (a phase change before the first cycle
    /// has no joints).
    pub fn try_joint(&self, node: u8) -> Option<Joint> {
        self.joints().into_iter().find(|j| j.node == node)
    }

    /// The joint of `node` (panics when the snapshot has none).
    pub fn joint(&self, node: u8) -> Joint {
        self.try_joint(node)
            .unwrap_or_else(|| panic!("no joint {node} in the state {}", self.value))
    }
}

/// Smallest and largest of `values`.
pub fn span(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    values
        .into_iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        })
}

/// Mean of `values` (NaN for none).
pub fn mean(values: impl IntoIterator<Item = f64>) -> f64 {
    let (sum, n) = values
        .into_iter()
        .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    sum / n as f64
}

/// A `gateway … serve` command line; the configuration file and the `--candump` log go to the
/// scratch directory, stderr to a file there.
#[derive(Debug)]
pub struct ServeCommand {
    global: Vec<OsString>,
    serve: Vec<OsString>,
    stderr: PathBuf,
    candump: PathBuf,
}

impl ServeCommand {
    /// `gateway --config FILE --bus BUS --protocol P --node N,… serve --state-rate HZ
    /// --candump LOG [--rt]`, with `config` (see [`test_config`]) as the file. Files are named
    /// after `label`.
    pub fn new(
        bus: &str,
        protocol: Protocol,
        nodes: &[u8],
        config: &str,
        state_rate_hz: f64,
        scratch: &Scratch,
        label: &str,
    ) -> Self {
        let config_path = scratch.path(&format!("{label}-gateway.toml"));
        std::fs::write(&config_path, config).expect("gateway config");
        let candump = scratch.path(&format!("{label}.log"));
        let mut global: Vec<OsString> = vec!["--config".into(), config_path.into()];
        for arg in ["--bus", bus, "--protocol", protocol.cli_name()] {
            global.push(arg.into());
        }
        global.extend(["--node".into(), node_list(nodes).into()]);
        let mut serve: Vec<OsString> = vec![
            "serve".into(),
            "--state-rate".into(),
            state_rate_hz.to_string().into(),
            "--candump".into(),
            candump.clone().into(),
        ];
        if realtime_permitted() {
            serve.push("--rt".into());
        }
        ServeCommand {
            global,
            serve,
            stderr: scratch.path(&format!("{label}.stderr")),
            candump,
        }
    }

    /// Adds an option of `serve` (e.g. `--idle idle`).
    pub fn arg(mut self, arg: &str) -> Self {
        self.serve.push(arg.into());
        self
    }

    /// Starts the server.
    pub fn spawn(self) -> Serve {
        let mut child = Child(
            Command::new(binary("canjoint-gateway-cli", "gateway"))
                .args(&self.global)
                .args(&self.serve)
                .env("RUST_LOG", "warn")
                .stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .stderr(File::create(&self.stderr).expect("stderr file"))
                .spawn()
                .expect("start gateway serve"),
        );
        let stdin = child.0.stdin.take();
        let stdout = child.0.stdout.take().expect("piped stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::Builder::new()
            .name("serve-stdout-reader".into())
            .spawn(move || {
                let mut reader = BufReader::new(stdout);
                let mut raw = Vec::new();
                loop {
                    raw.clear();
                    match reader.read_until(b'\n', &mut raw) {
                        Ok(0) | Err(_) => return,
                        Ok(_) => {
                            let text = String::from_utf8_lossy(&raw).trim_end().to_owned();
                            if tx.send(text).is_err() {
                                return;
                            }
                        }
                    }
                }
            })
            .expect("reader thread");
        Serve {
            child,
            stdin,
            lines,
            states: Vec::new(),
            replies: VecDeque::new(),
            others: Vec::new(),
            stderr: self.stderr,
            candump: self.candump,
            sent: 0,
            started: Instant::now(),
        }
    }
}

/// A running `gateway serve`.
#[derive(Debug)]
pub struct Serve {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<String>,
    /// Every state line read so far, in order.
    pub states: Vec<State>,
    /// Replies read but not yet claimed by a request.
    replies: VecDeque<Value>,
    /// Lines that are neither a reply nor a state.
    pub others: Vec<String>,
    stderr: PathBuf,
    candump: PathBuf,
    /// Lines written to stdin.
    sent: usize,
    started: Instant,
}

/// How a `gateway serve` ended.
#[derive(Debug)]
pub struct Ended {
    /// Exit code (128 + signal if killed).
    pub code: i32,
    /// Everything it printed on stderr.
    pub stderr: String,
    /// Every state line of the session.
    pub states: Vec<State>,
    /// Replies that no request claimed (a line that got more than one reply leaves some here).
    pub unclaimed_replies: Vec<Value>,
    /// Lines that are neither a reply nor a state.
    pub others: Vec<String>,
    /// The `--candump` log.
    pub candump: PathBuf,
    /// From the end of input (or the signal) to the exit.
    pub stop_time: Duration,
}

impl Serve {
    fn take(&mut self, line: String) {
        if let Some(state) = State::parse(&line) {
            self.states.push(state);
            return;
        }
        match serde_json::from_str::<Value>(&line) {
            Ok(value) if value.get("ok").is_some() => self.replies.push_back(value),
            _ => self.others.push(line),
        }
    }

    /// Reads one line, waiting until `deadline` at most; `false` when none came (the time is
    /// up, or stdout has closed).
    fn read_one(&mut self, deadline: Instant) -> bool {
        match self
            .lines
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
        {
            Ok(line) => {
                self.take(line);
                true
            }
            Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => false,
        }
    }

    /// Reads whatever has arrived, without waiting.
    pub fn drain(&mut self) {
        while let Ok(line) = self.lines.try_recv() {
            self.take(line);
        }
    }

    /// The stderr so far.
    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    fn context(&self) -> String {
        format!(
            "after {:.1} s; last state {}; other lines {:?}; stderr:\n{}",
            self.started.elapsed().as_secs_f64(),
            self.states
                .last()
                .map_or_else(|| "none".to_owned(), |s| s.value.to_string()),
            self.others,
            self.stderr()
        )
    }

    /// Writes one line (a newline is added) to the server's stdin.
    pub fn write_line(&mut self, text: &str) {
        let stdin = self.stdin.as_mut().expect("stdin is open");
        if let Err(e) = stdin
            .write_all(format!("{text}\n").as_bytes())
            .and_then(|()| stdin.flush())
        {
            let context = self.context();
            panic!("writing {text:?} to gateway serve: {e}; {context}");
        }
        self.sent += 1;
    }

    /// Writes `text` as one line and returns the next reply (panics after [`REPLY_LIMIT`]).
    pub fn request(&mut self, text: &str) -> Value {
        self.drain();
        assert!(
            self.replies.is_empty(),
            "replies nobody asked for before {text:?}: {:?}",
            self.replies
        );
        self.write_line(text);
        self.next_reply(text)
    }

    fn next_reply(&mut self, text: &str) -> Value {
        let deadline = Instant::now() + REPLY_LIMIT;
        loop {
            if let Some(reply) = self.replies.pop_front() {
                return reply;
            }
            if !self.read_one(deadline) {
                let context = self.context();
                panic!("no reply to {text:?} within {REPLY_LIMIT:?}; {context}");
            }
        }
    }

    /// Sends `command`, asserts an `ok` reply for it and returns the motion id, if any.
    pub fn ok(&mut self, command: &Value) -> Option<u64> {
        let text = command.to_string();
        let reply = self.request(&text);
        assert_eq!(
            (reply["ok"].as_bool(), reply["cmd"].as_str()),
            (Some(true), command["cmd"].as_str()),
            "reply to {text}: {reply}; {}",
            self.context()
        );
        reply["motion"].as_u64()
    }

    /// [`Serve::ok`] for a command that starts a motion: returns its id.
    pub fn motion(&mut self, command: &Value) -> u64 {
        self.ok(command)
            .unwrap_or_else(|| panic!("no motion id in the reply to {command}"))
    }

    /// Sends `text`, asserts an error reply and returns its message.
    pub fn refused(&mut self, text: &str) -> String {
        let reply = self.request(text);
        assert_eq!(
            reply["ok"].as_bool(),
            Some(false),
            "reply to {text:?}: {reply}; {}",
            self.context()
        );
        let error = reply["error"].as_str().unwrap_or_default().to_owned();
        assert!(
            !error.is_empty(),
            "an error reply without a reason: {reply}"
        );
        error
    }

    /// Waits for a state line that satisfies `wanted`, at most `limit`; panics naming `what`.
    pub fn until(&mut self, limit: Duration, what: &str, wanted: impl Fn(&State) -> bool) -> State {
        let deadline = Instant::now() + limit;
        // States already read came before the call; the ones still in the pipe may match.
        let mut seen = self.states.len();
        loop {
            if let Some(state) = self.states[seen..].iter().find(|s| wanted(s)) {
                return state.clone();
            }
            if let Some(end) = self.states[seen..].iter().find(|s| s.phase() == "stopped") {
                // The server has ended: nothing else will come.
                let (end, context) = (end.value.to_string(), self.context());
                panic!("the server stopped while waiting for {what}: {end}; {context}");
            }
            seen = self.states.len();
            if !self.read_one(deadline) {
                let context = self.context();
                panic!("no state with {what} within {limit:?}; {context}");
            }
        }
    }

    /// Waits for the first `running` state with every joint of `nodes`.
    pub fn until_running(&mut self, nodes: &[u8]) -> State {
        self.until(START_LIMIT, "phase running and every joint", |s| {
            s.phase() == "running"
                && nodes
                    .iter()
                    .all(|n| s.joints().iter().any(|j| j.node == *n))
        })
    }

    /// The state lines that arrive during the next `duration`.
    pub fn watch(&mut self, duration: Duration) -> Vec<State> {
        self.drain();
        let from = self.states.len();
        let deadline = Instant::now() + duration;
        while Instant::now() < deadline {
            if !self.read_one(deadline) {
                // Closed: nothing more will come.
                std::thread::sleep(deadline.saturating_duration_since(Instant::now()));
            }
        }
        self.states[from..].to_vec()
    }

    /// Ends the input: the server's cue for the safe stop and exit 0.
    pub fn close_stdin(&mut self) {
        self.stdin = None;
    }

    /// Sends `signal` to the server, by its PID.
    pub fn signal(&self, signal: libc::c_int) {
        let pid = libc::pid_t::try_from(self.child.0.id()).expect("PID fits pid_t");
        // SAFETY: kill(2) with a PID this test started and has not reaped yet (so it is not
        // reused) and a valid signal number; it touches no memory of ours.
        let rc = unsafe { libc::kill(pid, signal) };
        assert_eq!(
            rc,
            0,
            "kill -{signal} {pid}: {}",
            std::io::Error::last_os_error()
        );
    }

    /// Waits for the exit, at most `limit` from now (then kills it and panics), and reads the
    /// rest of its output.
    pub fn finish(mut self, limit: Duration) -> Ended {
        let start = Instant::now();
        let status = loop {
            self.drain();
            match self.child.0.try_wait() {
                Ok(Some(status)) => break status,
                Ok(None) if start.elapsed() < limit => std::thread::sleep(Duration::from_millis(5)),
                Ok(None) => {
                    let _ = self.child.0.kill();
                    let _ = self.child.0.wait();
                    let context = self.context();
                    panic!(
                        "gateway serve still running {limit:?} after its stop cue: killed; {context}"
                    );
                }
                Err(e) => panic!("cannot wait for gateway serve: {e}"),
            }
        };
        let stop_time = start.elapsed();
        // The reader ends at the end of stdout, which closes with the process.
        while start.elapsed() < limit + Duration::from_secs(5)
            && self.read_one(Instant::now() + Duration::from_millis(500))
        {}
        Ended {
            code: exit_code(status),
            stderr: self.stderr(),
            states: std::mem::take(&mut self.states),
            unclaimed_replies: self.replies.drain(..).collect(),
            others: std::mem::take(&mut self.others),
            candump: self.candump.clone(),
            stop_time,
        }
    }

    /// Lines written to stdin so far.
    pub fn lines_sent(&self) -> usize {
        self.sent
    }
}

impl Ended {
    /// Panics with the session's output unless the exit code is `code`.
    pub fn assert_exit(&self, code: i32) {
        assert_eq!(
            self.code,
            code,
            "exit code; stderr:\n{}\nlast state: {:?}\nother lines: {:?}",
            self.stderr,
            self.states.last().map(|s| &s.value),
            self.others
        );
    }

    /// The last state line (panics when there is none).
    pub fn last_state(&self) -> &State {
        self.states.last().expect("no state line at all")
    }
}
