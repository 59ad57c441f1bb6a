//! `gateway serve --foxglove` on the embedded sim, seen by a Foxglove WebSocket client that
//! shares nothing with the gateway but the wire: `tests/node/foxglove_client.js`, on the npm
//! packages `@foxglove/ws-protocol`, `ws` and `ajv` (installed under `target/`).
//!
//! - The server listens on 127.0.0.1 only (read from /proc/net/tcp and tcp6, as `ss -ltn`
//!   shows it).
//! - The client is advertised every channel of the MCAP recording, with the recording's JSON
//!   Schemas byte for byte; it subscribes to each and checks every message against its schema.
//! - Each channel arrives at `--foxglove-rate` within [`RATE_TOLERANCE`].
//! - K_μ set as a parameter reaches the joint (the server's own state lines say so) and comes
//!   back as a parameter update; an out-of-range K_μ is refused with the server's reason and
//!   not applied.
//! - With `--foxglove-commands` a step published on `/canjoint/command` starts a motion, and a
//!   torque beyond the limit gets the server's refusal; without it both a command and a
//!   parameter change are refused, and nothing moves.
//! - A client frozen by SIGSTOP for [`FREEZE`] costs the loop no late or lost cycle beyond the
//!   spread of windows of the same length without the freeze, and once thawed the client is
//!   current again (a slow client's old messages are dropped, not kept for it).
//!
//! Without `node` the tests say they are skipped.

use std::time::{Duration, Instant};

use canjoint_gateway::record::{cycle_schema, timing_schema};
use canjoint_system_tests::ODRIVE;
use canjoint_system_tests::node::{FoxgloveClient, node, packages};
use canjoint_system_tests::process::{Scratch, Signal, signal};
use canjoint_system_tests::serve::{Serve, ServeCommand, State, exclusive, test_config};
use serde_json::{Value, json};

const NODE: u8 = 1;
/// `--foxglove-rate`, Hz.
const RATE_HZ: f64 = 50.0;
/// A channel's rate as the client counts it over [`COUNT_S`], relative to `--foxglove-rate`:
/// beside the two CPU hogs a stall of the machine delays messages (it may also cost the loop
/// cycles, which publish nothing); more than the rate is a decimation bug.
const RATE_TOLERANCE: (f64, f64) = (0.8, 1.05);
const COUNT_S: f64 = 4.0;
const FREEZE: Duration = Duration::from_secs(5);
/// Windows of [`FREEZE`] without a freeze, for the spread of late and lost cycles.
const BASELINE_WINDOWS: usize = 3;
const LIMIT: Duration = Duration::from_secs(20);
const K_MU_PER_S: f64 = 100.0;

/// `gateway --bus sim serve --foxglove 127.0.0.1:0 --foxglove-rate 50 [extra…]`, state lines
/// at 10 Hz; with the port it listens on, from its stderr.
fn serve(scratch: &Scratch, label: &str, extra: &[&str]) -> (Serve, u16) {
    let config = test_config(&format!("k_mu_per_s = {K_MU_PER_S}"), "");
    let mut command = ServeCommand::new("sim", ODRIVE, &[NODE], &config, 10.0, scratch, label)
        .arg("--foxglove")
        .arg("127.0.0.1:0")
        .arg("--foxglove-rate")
        .arg(&RATE_HZ.to_string());
    for arg in extra {
        command = command.arg(arg);
    }
    let mut serve = command.spawn();
    serve.until_running(&[NODE]);
    let give_up = Instant::now() + LIMIT;
    let port = loop {
        let stderr = serve.stderr();
        if let Some(at) = stderr.split("live in Foxglove at ws://127.0.0.1:").nth(1) {
            let digits: String = at.chars().take_while(char::is_ascii_digit).collect();
            break digits.parse::<u16>().expect("a port");
        }
        assert!(
            Instant::now() < give_up,
            "serve said no foxglove address: {stderr}"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    (serve, port)
}

/// Every listening TCP socket on `port`, as (address in hex, file): /proc/net/tcp and tcp6
/// list what `ss -ltn` shows.
fn listeners(port: u16) -> Vec<(String, &'static str)> {
    let mut found = Vec::new();
    for file in ["/proc/net/tcp", "/proc/net/tcp6"] {
        let Ok(table) = std::fs::read_to_string(file) else {
            continue;
        };
        for line in table.lines().skip(1) {
            let fields: Vec<&str> = line.split_whitespace().collect();
            let (Some(local), Some(state)) = (fields.get(1), fields.get(3)) else {
                continue;
            };
            let Some((addr, hex_port)) = local.rsplit_once(':') else {
                continue;
            };
            if *state == "0A" && u16::from_str_radix(hex_port, 16) == Ok(port) {
                found.push((addr.to_owned(), file));
            }
        }
    }
    found
}

fn client(scratch: &Scratch, port: u16, label: &str) -> Option<(FoxgloveClient, Vec<Value>)> {
    let node = node()?;
    let packages = packages(&std::env::temp_dir().join("canjoint-foxglove-npm"));
    let client = FoxgloveClient::connect(
        &node,
        &packages,
        &format!("ws://127.0.0.1:{port}"),
        &scratch.path(&format!("{label}.stderr")),
    );
    // The server's info, then one advertisement per channel.
    let mut events = Vec::new();
    while events
        .iter()
        .filter(|e: &&Value| e["event"] == "advertise")
        .count()
        < 2
    {
        events.push(client.line(LIMIT));
    }
    Some((client, events))
}

fn request(client: &mut FoxgloveClient, request: Value) -> Value {
    let mut events = Vec::new();
    let answer = client.request(&request, LIMIT, &mut events);
    assert!(
        events.iter().all(|e| e["event"] != "error"),
        "client errors: {events:?}"
    );
    answer
}

fn k_mu(state: &State) -> f64 {
    state.value["joints"][0]["k_mu_per_s"]
        .as_f64()
        .unwrap_or(f64::NAN)
}

/// Late plus lost cycles so far, from a state line's timing.
fn missed_cycles(state: &State) -> u64 {
    let timing = &state.value["timing"];
    timing["late_cycles"].as_u64().unwrap_or(0) + timing["lost_cycles"].as_u64().unwrap_or(0)
}

/// The late and lost cycles of the next `window`, from the server's state lines.
fn missed_during(serve: &mut Serve, window: Duration, during: impl FnOnce()) -> u64 {
    serve.drain();
    let before = missed_cycles(serve.states.last().expect("a state"));
    during();
    let states = serve.watch(window);
    missed_cycles(states.last().expect("states during the window")) - before
}

fn assert_schemas(events: &[Value]) {
    let info = events
        .iter()
        .find(|e| e["event"] == "serverInfo")
        .expect("serverInfo");
    let capabilities = info["capabilities"].to_string();
    assert!(
        capabilities.contains("clientPublish") && capabilities.contains("parameters"),
        "{info}"
    );
    let expected = [
        ("/canjoint/node1/cycle", "canjoint.CycleRow", cycle_schema()),
        ("/canjoint/timing", "canjoint.TimingRow", timing_schema()),
    ];
    for (topic, name, schema) in expected {
        let advertised = events
            .iter()
            .find(|e| e["event"] == "advertise" && e["topic"] == topic)
            .unwrap_or_else(|| panic!("{topic} not advertised: {events:?}"));
        assert_eq!(advertised["schemaName"], name, "{advertised}");
        assert_eq!(advertised["encoding"], "json", "{advertised}");
        assert_eq!(advertised["schemaEncoding"], "jsonschema", "{advertised}");
        assert_eq!(
            advertised["schemaError"],
            Value::Null,
            "ajv compiles {topic}'s schema"
        );
        assert_eq!(
            advertised["schema"].as_str().map(str::as_bytes),
            Some(schema.as_slice()),
            "{topic}: the recording's schema"
        );
    }
}

#[test]
fn a_foxglove_client_sees_the_recordings_channels_at_the_rate_sets_k_mu_and_commands() {
    let _slot = exclusive();
    let scratch = Scratch::new("foxglove");
    if node().is_none() {
        return;
    }
    let (mut serve, port) = serve(&scratch, "serve", &["--foxglove-commands"]);
    let sockets = listeners(port);
    eprintln!("listening on port {port}: {sockets:?}");
    assert!(
        !sockets.is_empty() && sockets.iter().all(|(addr, _)| addr == "0100007F"),
        "the server listens on 127.0.0.1 only: {sockets:?}"
    );
    let (mut client, events) = client(&scratch, port, "client").expect("node");
    assert_schemas(&events);

    let count = request(&mut client, json!({"op": "count", "seconds": COUNT_S}));
    assert_eq!(
        count["invalid"], 0,
        "messages against their schemas: {count}"
    );
    for topic in ["/canjoint/node1/cycle", "/canjoint/timing"] {
        let seen = &count["topics"][topic];
        let rate_hz = seen["n"].as_f64().unwrap_or(0.0) / count["seconds"].as_f64().unwrap();
        eprintln!(
            "{topic}: {rate_hz:.1} Hz (configured {RATE_HZ}), longest gap {} ms",
            seen["arrival_gap_max_ms"]
        );
        assert!(
            (RATE_TOLERANCE.0 * RATE_HZ..=RATE_TOLERANCE.1 * RATE_HZ).contains(&rate_hz),
            "{topic} at {rate_hz:.1} Hz, configured {RATE_HZ}: {seen}"
        );
    }
    assert_eq!(
        count["topics"]["/canjoint/node1/cycle"]["last"]["node"],
        NODE
    );

    // K_μ through a parameter: applied by the server, seen in its state and as an update.
    let name = "node1/k_mu_per_s";
    let got = request(&mut client, json!({"op": "get", "names": [name]}));
    // The client's JSON writes 100.0 as 100: compare the number, not its spelling.
    let value = &got["values"][0];
    assert_eq!(
        (&value["name"], &value["type"], value["value"].as_f64()),
        (&json!(name), &json!("float64"), Some(K_MU_PER_S)),
        "{got}"
    );
    request(
        &mut client,
        json!({"op": "subscribe_params", "names": [name]}),
    );
    let set = request(
        &mut client,
        json!({"op": "set", "parameters": [{"name": name, "value": 150.0, "type": "float64"}]}),
    );
    assert_eq!(set["values"][0]["value"], 150.0, "{set}");
    assert!(
        set["statuses"].to_string().contains(r#"\"ok\":true"#),
        "{set}"
    );
    serve.until(LIMIT, "K_μ 150", |s| k_mu(s) == 150.0);
    std::thread::sleep(Duration::from_millis(300));
    let updates = request(&mut client, json!({"op": "updates"}));
    assert!(
        updates["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .any(|p| p["name"] == name && p["value"] == 150.0),
        "the snapshot's new K_μ as a parameter update: {updates}"
    );
    let set = request(
        &mut client,
        json!({"op": "set", "parameters": [{"name": name, "value": -5.0, "type": "float64"}]}),
    );
    assert_eq!(
        set["values"][0]["value"], 150.0,
        "a refused value keeps the old one: {set}"
    );
    let statuses = set["statuses"].to_string();
    assert!(
        statuses.contains("k_mu_per_s -5: must be in (0, 1e6]"),
        "{set}"
    );
    assert!(
        serve
            .watch(Duration::from_millis(300))
            .iter()
            .all(|s| k_mu(s) == 150.0)
    );

    // Commands: the server's replies and refusals.
    let step = json!({"cmd": "step", "vel_rad_s": 0.2, "duration_s": 1.0});
    let answer = request(&mut client, json!({"op": "command", "json": step}));
    let status = &answer["status"];
    assert_eq!(status["level"], 0, "{answer}");
    let reply: Value = serde_json::from_str(status["message"].as_str().unwrap()).unwrap();
    assert_eq!(
        (reply["ok"].as_bool(), reply["cmd"].as_str()),
        (Some(true), Some("step"))
    );
    let motion = reply["motion"].as_u64().expect("motion id");
    serve.until(LIMIT, "the step's motion", |s| {
        s.joint(NODE).motion_id == motion
    });
    let torque = json!({"cmd": "torque", "torque_nm": 1000.0});
    let answer = request(&mut client, json!({"op": "command", "json": torque}));
    assert_eq!(answer["status"]["level"], 2, "{answer}");
    assert!(
        answer["status"]["message"]
            .as_str()
            .unwrap()
            .contains("must be within"),
        "{answer}"
    );

    frozen_client(&mut serve, &mut client);

    serve.write_line(r#"{"cmd":"shutdown"}"#);
    let ended = serve.finish(LIMIT);
    assert_eq!(ended.code, 0, "serve: {}", ended.stderr);
}

/// SIGSTOP of the client for [`FREEZE`]: the loop's late and lost cycles in that window are
/// within those of the windows without it, and the thawed client is current again.
fn frozen_client(serve: &mut Serve, client: &mut FoxgloveClient) {
    request(client, json!({"op": "count", "seconds": 1.0}));
    let baseline: Vec<u64> = (0..BASELINE_WINDOWS)
        .map(|_| missed_during(serve, FREEZE, || ()))
        .collect();
    let pid = &client.process.child;
    let frozen = missed_during(serve, FREEZE, || signal(pid, Signal::Stop));
    signal(pid, Signal::Cont);
    let after = request(client, json!({"op": "count", "seconds": 2.0}));
    let (lo, hi) = (
        *baseline.iter().min().unwrap(),
        *baseline.iter().max().unwrap(),
    );
    eprintln!(
        "late + lost cycles per {FREEZE:?}: {baseline:?} without a freeze, {frozen} with the client frozen; thawed: {}",
        after["topics"]["/canjoint/timing"]
    );
    assert!(
        frozen <= hi + (hi - lo).max(1),
        "a frozen client cost the loop {frozen} late or lost cycles in {FREEZE:?}, {baseline:?} without it"
    );
    let lag_ms = after["topics"]["/canjoint/timing"]["lag_ms"]
        .as_f64()
        .unwrap_or(f64::INFINITY);
    assert!(
        lag_ms < 1000.0,
        "the thawed client is {lag_ms} ms behind: {after}"
    );
    assert_eq!(after["invalid"], 0, "{after}");
}

#[test]
fn without_foxglove_commands_a_command_and_a_parameter_change_are_refused() {
    let _slot = exclusive();
    let scratch = Scratch::new("foxglove-off");
    if node().is_none() {
        return;
    }
    let (mut serve, port) = serve(&scratch, "serve", &[]);
    let (mut client, _) = client(&scratch, port, "client").expect("node");
    let step = json!({"cmd": "step", "vel_rad_s": 0.2, "duration_s": 1.0});
    let answer = request(&mut client, json!({"op": "command", "json": step}));
    assert_eq!(answer["status"]["level"], 2, "{answer}");
    let reply: Value = serde_json::from_str(answer["status"]["message"].as_str().unwrap()).unwrap();
    assert_eq!(reply["ok"], false);
    assert!(
        reply["error"]
            .as_str()
            .unwrap()
            .contains("--foxglove-commands"),
        "{reply}"
    );
    let name = "node1/k_mu_per_s";
    let set = request(
        &mut client,
        json!({"op": "set", "parameters": [{"name": name, "value": 150.0, "type": "float64"}]}),
    );
    assert_eq!(set["values"][0]["value"], K_MU_PER_S, "not applied: {set}");
    assert!(
        set["statuses"].to_string().contains("--foxglove-commands"),
        "{set}"
    );
    let states = serve.watch(Duration::from_millis(500));
    assert!(
        states
            .iter()
            .all(|s| k_mu(s) == K_MU_PER_S && s.joint(NODE).kind == "hold"),
        "nothing changed: {:?}",
        states.last()
    );
    serve.write_line(r#"{"cmd":"shutdown"}"#);
    assert_eq!(serve.finish(LIMIT).code, 0);
}

/// An address other machines reach needs `--foxglove-bind-any`, checked before any drive is
/// brought up.
#[test]
fn a_non_loopback_foxglove_address_needs_bind_any() {
    let gateway = canjoint_system_tests::binary("canjoint-gateway-cli", "gateway");
    let out = std::process::Command::new(gateway)
        .args(["--bus", "sim", "serve", "--foxglove", "0.0.0.0:0"])
        .stdin(std::process::Stdio::null())
        .output()
        .expect("run gateway");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("--foxglove-bind-any") && !stderr.contains("serving node"),
        "{stderr}"
    );
}
