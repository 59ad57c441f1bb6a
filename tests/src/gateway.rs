//! One run of the real `gateway` binary: its command line, its exit code, its JSON report and
//! its stderr, with every wait bounded.

use std::ffi::OsString;
use std::fs::File;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::process::{
    self, Scratch, Signal, exit_code, interrupt, realtime_permitted, wait_bounded,
};
use crate::{Child, Protocol, binary};

/// Exit code of a run stopped by a fault (lost node, drive error).
pub const EXIT_FAULT: i32 = 2;
/// Exit code of a run stopped by a bus error (e.g. the socketcand server went away).
pub const EXIT_BUS: i32 = 3;
/// Exit code of a run stopped by Ctrl-C.
pub const EXIT_INTERRUPTED: i32 = 130;

/// Oldest feedback sample a command may be computed from in the wall-clock runs of these
/// tests, s (`[limits] max_feedback_age_s`). The gateway's default follows from the control
/// bandwidth (5.55 ms at 10 Hz and 1 kHz) and is right for a joint on a real bus. On this
/// project's 2-core VM even SCHED_FIFO threads wake up late now and then: a FIFO thread
/// sleeping 200 µs at a time woke up to 7.5 ms late while one build ran (2–5 late wake-ups
/// over 5 ms per 10 s), and the sim-node's runner, also under SCHED_FIFO, reported wake-ups
/// 1.6–4.4 ms late; its frames then carry the bus time of the late step, so the gateway sees
/// them that much older. Such a stall stopped about one run in three at the default bound,
/// and beside the two CPU hogs of scripts/test.sh one CI run saw a sample 57.65 ms old. The
/// embedded sim (virtual time) keeps the default.
pub const TEST_MAX_FEEDBACK_AGE_S: f64 = 0.1;

/// Consecutive cycles without feedback before the gateway calls the node silent, in these
/// tests. The gateway's default (20, i.e. 20 ms at 1 kHz) is right for a real joint, but this
/// 2-vCPU VM stalls the sim-node's threads now and then, even under SCHED_FIFO: ≈ 20 ms while
/// other builds ran, and once 106 ms beside the two CPU hogs of scripts/test.sh, which stopped
/// a healthy serve session at the earlier bound of 100.
pub const TEST_MAX_MISSED_CYCLES: u32 = 250;

/// Share of late or lost cycles (of the last 1000) at which a serve session in these tests
/// stops on an overrun. The default (half) stopped the Zenoh test's 1 kHz serve session at 501
/// of 1000 while a Python client started beside the two CPU hogs of scripts/test.sh, the
/// sim-node's SCHED_FIFO runner waking up to 15 ms late dozens of times a second. The tests
/// score the runs themselves; the overrun stop has tests of its own.
pub const TEST_OVERRUN_MAX_FRACTION: f64 = 0.9;

/// A gateway command line against one bus; `--candump` and `--record` go to the scratch
/// directory, stdout and stderr to files there (never a pipe that could fill up).
#[derive(Debug)]
pub struct Gateway {
    args: Vec<OsString>,
    /// `(section, "key = value")` lines of the `--config` file.
    config: Vec<(String, String)>,
    config_path: PathBuf,
    candump: PathBuf,
    record: PathBuf,
    stdout: PathBuf,
    stderr: PathBuf,
}

impl Gateway {
    /// `gateway --config … --bus BUS --protocol P --node N` followed by `experiment`, e.g.
    /// `["step", "--velocity", "0.5", "--duration", "2"]`; `--json`, `--candump` and
    /// `--record` are added, and `--rt` on a wall-clock bus where the machine permits it
    /// ([`realtime_permitted`]). Files are named after `label` in `scratch`.
    pub fn new(
        bus: &str,
        protocol: Protocol,
        node: u8,
        experiment: &[&str],
        scratch: &Scratch,
        label: &str,
    ) -> Self {
        Self::nodes(bus, protocol, &node.to_string(), experiment, scratch, label)
    }

    /// [`Gateway::new`] with `--node` given as text (e.g. `"1,2"`, or a bad value).
    pub fn nodes(
        bus: &str,
        protocol: Protocol,
        nodes: &str,
        experiment: &[&str],
        scratch: &Scratch,
        label: &str,
    ) -> Self {
        let candump = scratch.path(&format!("{label}.log"));
        let record = scratch.path(&format!("{label}.csv"));
        let config_path = scratch.path(&format!("{label}-gateway.toml"));
        let mut args: Vec<OsString> = vec!["--config".into(), config_path.clone().into()];
        for arg in [
            "--bus",
            bus,
            "--protocol",
            protocol.cli_name(),
            "--node",
            nodes,
        ] {
            args.push(arg.into());
        }
        args.extend(experiment.iter().map(OsString::from));
        args.extend(["--json".into(), "--candump".into(), candump.clone().into()]);
        args.extend(["--record".into(), record.clone().into()]);
        let mut config = vec![
            (
                "control".to_owned(),
                format!("max_missed_cycles = {TEST_MAX_MISSED_CYCLES}"),
            ),
            (
                "control".to_owned(),
                format!("overrun_max_fraction = {TEST_OVERRUN_MAX_FRACTION}"),
            ),
        ];
        if bus != "sim" {
            if realtime_permitted() {
                args.push("--rt".into());
            }
            config.push((
                "limits".into(),
                format!("max_feedback_age_s = {TEST_MAX_FEEDBACK_AGE_S}"),
            ));
        }
        Gateway {
            args,
            config,
            config_path,
            candump,
            record,
            stdout: scratch.path(&format!("{label}.stdout")),
            stderr: scratch.path(&format!("{label}.stderr")),
        }
    }

    /// Adds `key = value` (TOML) to `[section]` of the configuration file.
    pub fn config(mut self, section: &str, line: &str) -> Self {
        self.config.push((section.to_owned(), line.to_owned()));
        self
    }

    /// Adds command-line arguments at the end.
    pub fn args(mut self, extra: &[&str]) -> Self {
        self.args.extend(extra.iter().map(OsString::from));
        self
    }

    /// The configuration file's text.
    fn config_text(&self) -> String {
        let mut sections: Vec<&str> = Vec::new();
        for (section, _) in &self.config {
            if !sections.contains(&section.as_str()) {
                sections.push(section);
            }
        }
        let mut text = String::new();
        for section in sections {
            text.push_str(&format!("[{section}]\n"));
            for (_, line) in self.config.iter().filter(|(s, _)| s == section) {
                text.push_str(line);
                text.push('\n');
            }
        }
        text
    }

    /// Starts the run.
    pub fn spawn(self) -> Running {
        std::fs::write(&self.config_path, self.config_text()).expect("gateway config");
        let child = Child(
            Command::new(binary("canjoint-gateway-cli", "gateway"))
                .args(&self.args)
                .env("RUST_LOG", "warn")
                .stdin(Stdio::null())
                .stdout(File::create(&self.stdout).expect("stdout file"))
                .stderr(File::create(&self.stderr).expect("stderr file"))
                .spawn()
                .expect("start gateway"),
        );
        Running {
            child,
            started: Instant::now(),
            gateway: self,
        }
    }

    /// Runs to the end, at most `limit`.
    pub fn run(self, limit: Duration) -> Finished {
        self.spawn().wait(limit)
    }
}

/// A gateway run in progress.
#[derive(Debug)]
pub struct Running {
    child: Child,
    started: Instant,
    gateway: Gateway,
}

impl Running {
    /// Sends SIGINT, as Ctrl-C does.
    pub fn interrupt(&self) {
        interrupt(&self.child);
    }

    /// Sends `signal` to the gateway.
    pub fn signal(&self, signal: Signal) {
        process::signal(&self.child, signal);
    }

    /// Time since the gateway was started.
    pub fn elapsed(&self) -> Duration {
        self.started.elapsed()
    }

    /// The candump log written so far (complete lines only).
    pub fn candump_so_far(&self) -> String {
        let text = std::fs::read_to_string(&self.gateway.candump).unwrap_or_default();
        match text.rfind('\n') {
            Some(end) => text[..=end].to_owned(),
            None => String::new(),
        }
    }

    /// Waits for the end, at most `limit`.
    pub fn wait(mut self, limit: Duration) -> Finished {
        let (status, waited) = wait_bounded(&mut self.child, limit, "gateway");
        let read = |path: &PathBuf| std::fs::read_to_string(path).unwrap_or_default();
        Finished {
            code: exit_code(status),
            stdout: read(&self.gateway.stdout),
            stderr: read(&self.gateway.stderr),
            waited,
            run_time: self.started.elapsed(),
            candump: self.gateway.candump.clone(),
            record: self.gateway.record.clone(),
        }
    }
}

/// A finished gateway run.
#[derive(Debug)]
pub struct Finished {
    /// Exit code (128 + signal if killed).
    pub code: i32,
    /// Everything printed on stdout (the JSON report).
    pub stdout: String,
    /// Everything printed on stderr.
    pub stderr: String,
    /// How long [`Running::wait`] waited.
    pub waited: Duration,
    /// From spawn to exit.
    pub run_time: Duration,
    /// The `--candump` file.
    pub candump: PathBuf,
    /// The `--record` CSV file.
    pub record: PathBuf,
}

impl Finished {
    /// The JSON report (panics with the run's output when there is none).
    pub fn json(&self) -> Value {
        serde_json::from_str(&self.stdout).unwrap_or_else(|e| {
            panic!(
                "gateway JSON ({e}), exit {}; stdout {:?}; stderr {:?}",
                self.code, self.stdout, self.stderr
            )
        })
    }

    /// `metrics.KEY` as a number.
    pub fn metric(&self, key: &str) -> f64 {
        self.json()["metrics"][key]
            .as_f64()
            .unwrap_or_else(|| panic!("metrics.{key} missing in {}", self.stdout))
    }

    /// `timing.KEY` as a number (e.g. `cycles`, `missed_deadlines`).
    pub fn timing(&self, key: &str) -> f64 {
        self.json()["timing"][key]
            .as_f64()
            .unwrap_or_else(|| panic!("timing.{key} missing in {}", self.stdout))
    }

    /// The gateway's one-line reason on failure: its last stderr line that starts with
    /// `gateway: ` (warnings such as an unarmed watchdog come first, progress and log lines
    /// may follow).
    pub fn reason(&self) -> &str {
        self.stderr
            .lines()
            .rev()
            .find(|line| line.starts_with("gateway: "))
            .unwrap_or("")
    }

    /// Panics with the run's output unless the exit code is `code`.
    pub fn assert_exit(&self, code: i32) {
        assert_eq!(
            self.code, code,
            "exit code; stderr: {}\nstdout: {}",
            self.stderr, self.stdout
        );
    }
}
