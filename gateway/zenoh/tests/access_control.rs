//! Zenoh's own access control, configured as the README shows. The `access_control` section
//! is read from the README's `server.json5` example itself, so the documented rule is the one
//! tested; the rest of the example (TLS on the robot's LAN, files under /etc) is replaced by a
//! password file and a loopback endpoint.
//!
//! Two clients on the same loopback interface log in with different user names: the README's
//! `dashboard` and `planner`. `dashboard` sends a command on every input the server takes
//! commands on (the command queries, each ROS 2 command topic, and wildcard keys that
//! intersect them) and none of them moves the joint; it still reads the state. `planner`'s
//! commands work on each of those inputs.

mod support;

use std::time::{Duration, Instant};

use canjoint_zenoh::remote::Remote;
use canjoint_zenoh::ros2::{Float64MultiArray, RosCommand, cdr_encode};
use canjoint_zenoh::{NetOptions, Ros2Options, StateMessage};
use serde_json::{Value, json};
use support::{Served, net_options, wait_state};
use zenoh::Wait;
use zenoh::key_expr::KeyExpr;

const NODE: u8 = 1;
const README: &str = include_str!("../../../docs/network.md");
/// The README's user who may only read, and the one who may command.
const VIEWER: &str = "dashboard";
const OPERATOR: &str = "planner";

/// The fenced `json5` block of the README whose first line starts with `// <name>`, parsed.
fn readme_example(name: &str) -> zenoh::Config {
    let opening = format!("```json5\n// {name}");
    let start = README
        .find(&opening)
        .unwrap_or_else(|| panic!("README has no json5 block starting `// {name}`"))
        + "```json5\n".len();
    let len = README[start..].find("\n```").expect("the block ends");
    zenoh::Config::from_json5(&README[start..start + len])
        .unwrap_or_else(|e| panic!("README's {name}: {e}"))
}

/// The README's `access_control` section, as JSON.
fn readme_acl() -> Value {
    let json = readme_example("server.json5")
        .get_json("access_control")
        .expect("README's server.json5 has access_control");
    serde_json::from_str(&json).unwrap()
}

fn strings(value: &Value) -> Vec<&str> {
    value
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default()
}

/// The rules of `acl` that apply to `user` (through a subject naming it).
fn rules_of<'a>(acl: &'a Value, user: &str) -> Vec<&'a Value> {
    let subjects: Vec<&str> = acl["subjects"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|s| strings(&s["usernames"]).contains(&user))
        .filter_map(|s| s["id"].as_str())
        .collect();
    let rule_ids: Vec<&str> = acl["policies"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|p| strings(&p["subjects"]).iter().any(|s| subjects.contains(s)))
        .flat_map(|p| strings(&p["rules"]))
        .collect();
    acl["rules"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|r| r["id"].as_str().is_some_and(|id| rule_ids.contains(&id)))
        .collect()
}

/// A rule of `rules` that denies `message` coming in on `key_expr` (and everything it
/// includes), if any.
fn denying<'a>(rules: &[&'a Value], message: &str, key_expr: &str) -> Option<&'a Value> {
    let key_expr = KeyExpr::try_from(key_expr.to_owned()).expect("a key expression");
    rules.iter().copied().find(|rule| {
        rule["permission"] == "deny"
            && strings(&rule["messages"]).contains(&message)
            && (rule.get("flows").is_none() || strings(&rule["flows"]).contains(&"ingress"))
            && strings(&rule["key_exprs"]).iter().any(|k| {
                KeyExpr::try_from(k.to_string())
                    .unwrap_or_else(|e| panic!("rule key `{k}`: {e}"))
                    .includes(&key_expr)
            })
    })
}

#[test]
fn the_readme_rule_denies_the_viewer_every_command_input_of_the_server() {
    let acl = readme_acl();
    assert_eq!(acl["enabled"], true, "{acl}");
    let client = readme_example("client.json5");
    let user = client.get_json("transport/auth/usrpwd/user").unwrap();
    assert_eq!(
        user,
        format!("\"{VIEWER}\""),
        "README's client.json5 logs in as"
    );
    let rules = rules_of(&acl, VIEWER);
    assert!(!rules.is_empty(), "no rule of README's applies to {VIEWER}");
    assert!(
        rules_of(&acl, OPERATOR).is_empty(),
        "README's rule applies to {OPERATOR} too"
    );
    // Every gateway name and ROS 2 domain the operator may choose.
    for (gateway, domain) in [(canjoint_zenoh::DEFAULT_GATEWAY, 0), ("arm_2", 42)] {
        let options = NetOptions {
            gateway: gateway.into(),
            ros2: Some(Ros2Options {
                domain,
                ..Ros2Options::default()
            }),
            ..net_options(100.0, 1000.0)
        };
        let inputs = options.command_inputs().unwrap();
        assert!(inputs.len() >= 4, "{inputs:?}");
        for input in inputs {
            assert!(
                denying(&rules, input.message, &input.key_expr).is_some(),
                "README's rule lets {VIEWER} send {} on `{}` ({})",
                input.message,
                input.key_expr,
                input.what
            );
        }
    }
}

/// The states of joint `NODE` published from now on.
struct Watch {
    states: canjoint_zenoh::remote::StateStream,
    before: StateMessage,
}

impl Watch {
    fn start(remote: &Remote) -> Self {
        let states = remote.states(NODE).unwrap();
        let before = loop {
            if let Ok(Some(state)) = states.next(Duration::from_secs(5)) {
                break state;
            }
        };
        Watch { states, before }
    }

    /// Every state up to now and for `settle` more: `Some(what happened)` if the joint left
    /// the motion it was in or moved. Payloads that are not states (a wildcard put reaches
    /// the state subscriber too) are skipped.
    fn moved(&self, settle: Duration) -> Option<String> {
        let until = Instant::now() + settle;
        let (mut first, mut dq_max, mut qd_max) = (None, 0.0_f64, 0.0_f64);
        while Instant::now() < until {
            let Ok(Some(state)) = self.states.next(Duration::from_millis(20)) else {
                continue;
            };
            let dq = state.position_rad - self.before.position_rad;
            if state.motion_id != self.before.motion_id || dq.abs() > 1e-3 {
                first.get_or_insert(format!(
                    "motion {} `{}` ({:?})",
                    state.motion_id, state.motion, state.phase
                ));
                dq_max = dq_max.max(dq.abs());
                qd_max = qd_max.max(state.row.qd_rad_s.abs());
            }
        }
        first.map(|first| format!("{first}, moved {dq_max:.3} rad, up to {qd_max:.2} rad/s"))
    }

    /// The first state from now on that satisfies `wanted`, within `limit`.
    fn until(&self, limit: Duration, wanted: impl Fn(&StateMessage) -> bool) -> Option<u64> {
        let give_up = Instant::now() + limit;
        while Instant::now() < give_up {
            if let Ok(Some(state)) = self.states.next(Duration::from_millis(20))
                && wanted(&state)
            {
                return Some(state.motion_id);
            }
        }
        None
    }
}

/// Waits until the joint holds in a motion other than `not`, after a fall-back.
fn holding_again(remote: &Remote, not: u64) {
    wait_state(
        remote,
        NODE,
        Duration::from_secs(10),
        "the fall-back to hold",
        |s| s.motion == "hold" && s.motion_id != not,
    );
}

/// `values` on the ROS 2 key `key` from `session`, every 20 ms for `for_s`.
fn stream(session: &zenoh::Session, key: &str, values: &[f64], for_s: f64) {
    let payload = cdr_encode(&Float64MultiArray {
        data: values.to_vec(),
        ..Float64MultiArray::default()
    })
    .unwrap();
    let until = Instant::now() + Duration::from_secs_f64(for_s);
    while Instant::now() < until {
        session.put(key, payload.clone()).wait().unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn the_readme_rule_stops_the_viewers_commands_on_every_input_and_only_its() {
    let dir = std::env::temp_dir().join(format!("canjoint-acl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let credentials = dir.join("credentials.txt");
    std::fs::write(
        &credentials,
        format!("{VIEWER}:{VIEWER}-secret\n{OPERATOR}:{OPERATOR}-secret\n"),
    )
    .unwrap();
    let server_config = dir.join("server.json5");
    let server = json!({
        "transport": {"auth": {"usrpwd": {"dictionary_file": credentials}}},
        "access_control": readme_acl(),
    });
    std::fs::write(&server_config, server.to_string()).unwrap();
    let login = |user: &str| {
        let path = dir.join(format!("{user}.json5"));
        let config = json!({"transport": {"auth": {"usrpwd": {
            "user": user, "password": format!("{user}-secret")}}}});
        std::fs::write(&path, config.to_string()).unwrap();
        path
    };
    let served = Served::start(&[NODE], 100.0, Some(&server_config));
    let viewer = served.client_with(Some(&login(VIEWER)));
    let operator = served.client_with(Some(&login(OPERATOR)));
    wait_state(
        &viewer,
        NODE,
        Duration::from_secs(15),
        "the viewer reads state",
        |s| s.motion == "hold",
    );

    let options = net_options(100.0, 1000.0);
    let ros = options.ros2.clone().unwrap().command_topics().unwrap();
    let joint_cmd = viewer.keys().cmd(NODE);
    let gateway_cmd = viewer.keys().gateway_cmd();
    let base = viewer.keys().base().to_owned();
    // Every command input is exercised below.
    let mut covered = vec![format!("{base}/*/cmd"), gateway_cmd.clone()];
    covered.extend(ros.iter().map(|(topic, _)| topic.key.clone()));
    let inputs: Vec<String> = options
        .command_inputs()
        .unwrap()
        .into_iter()
        .map(|i| i.key_expr)
        .collect();
    assert_eq!(
        covered, inputs,
        "a command input this test does not send on"
    );

    // The viewer, on every input and on wildcards over them: nothing moves.
    let velocity = json!({"cmd": "velocity", "vel_rad_s": 0.5});
    let velocity_1 = json!({"cmd": "velocity", "vel_rad_s": 0.5, "joint": NODE});
    let mut got_through = Vec::new();
    let mut stuck = false;
    let mut attempt = |what: String, send: &dyn Fn(&StateMessage) -> Result<(), String>| {
        if stuck {
            return;
        }
        let watch = Watch::start(&viewer);
        let sent = send(&watch.before);
        if let Some(moved) = watch.moved(Duration::from_millis(400)) {
            got_through.push(format!("{what}: {moved}"));
            if watch
                .until(Duration::from_secs(10), |s| s.motion == "hold")
                .is_none()
            {
                let now = wait_state(&viewer, NODE, Duration::from_secs(5), "any", |_| true);
                got_through.push(format!(
                    "(and the joint did not hold again within 10 s: motion {} `{}` ({:?}); the \
                     test stopped there)",
                    now.motion_id, now.motion, now.phase
                ));
                stuck = true;
            }
        }
        if let Err(reply) = sent {
            got_through.push(format!("{what}: {reply}"));
        }
    };
    attempt(
        format!("query {joint_cmd}"),
        &|_| match viewer.command(Some(NODE), &velocity) {
            Err(e) if e.to_string().contains("no reply") => Ok(()),
            other => Err(format!("answered {other:?}")),
        },
    );
    attempt(
        format!("query {gateway_cmd}"),
        &|_| match viewer.command(None, &velocity_1) {
            Err(e) if e.to_string().contains("no reply") => Ok(()),
            other => Err(format!("answered {other:?}")),
        },
    );
    attempt(format!("query {base}/**"), &|_| {
        // The server answers queries on `<base>/**` but only runs a command from a key that
        // is exactly a command key: a refusal, or no reply.
        let payload = Some(velocity_1.to_string().into_bytes());
        match viewer.query(&format!("{base}/**"), payload) {
            Ok(reply) if reply["ok"] == true => Err(format!("accepted {reply}")),
            _ => Ok(()),
        }
    });
    for (topic, kind) in &ros {
        // The issue's values: 5 N·m drove the joint to 2.45 rad/s; +0.04 rad moved it.
        attempt(format!("put {}", topic.key), &|before| {
            let values = match kind {
                RosCommand::Effort => [5.0],
                RosCommand::Position => [before.position_rad + 0.04],
            };
            stream(viewer.session(), &topic.key, &values, 0.5);
            Ok(())
        });
    }
    let domain = ros[0].0.key.split('/').next().unwrap().to_owned();
    for wildcard in [
        "**".to_owned(),
        format!("{domain}/**"),
        "*/canjoint/*/**".into(),
    ] {
        attempt(format!("put {wildcard}"), &|_| {
            stream(viewer.session(), &wildcard, &[5.0], 0.5);
            Ok(())
        });
    }
    assert!(
        got_through.is_empty(),
        "{VIEWER}'s commands got through README's rule:\n{}",
        got_through.join("\n")
    );

    // The operator, on every input: each moves the joint.
    let operator_velocity = json!({"cmd": "velocity", "vel_rad_s": 0.1});
    let operator_velocity_1 = json!({"cmd": "velocity", "vel_rad_s": 0.1, "joint": NODE});
    for (key, command) in [
        (Some(NODE), &operator_velocity),
        (None, &operator_velocity_1),
    ] {
        let watch = Watch::start(&viewer);
        let reply = operator.command(key, command).unwrap();
        assert_eq!(reply["ok"], true, "{key:?}: {reply}");
        let motion = reply["motion"].as_u64().unwrap();
        watch
            .until(Duration::from_secs(5), |s| {
                s.motion_id == motion && s.motion == "velocity"
            })
            .unwrap_or_else(|| panic!("{OPERATOR}'s query on {key:?}: no motion {motion}"));
        holding_again(&viewer, motion);
    }
    for (topic, kind) in &ros {
        let watch = Watch::start(&viewer);
        let (values, motion) = match kind {
            RosCommand::Effort => ([0.5], "torque"),
            RosCommand::Position => ([watch.before.position_rad + 0.02], "position"),
        };
        let give_up = Instant::now() + Duration::from_secs(5);
        let mut seen = None;
        while seen.is_none() && Instant::now() < give_up {
            stream(operator.session(), &topic.key, &values, 0.1);
            seen = watch.until(Duration::from_millis(20), |s| {
                s.motion == motion && s.motion_id != watch.before.motion_id
            });
        }
        let seen = seen.unwrap_or_else(|| panic!("{OPERATOR}'s {kind:?} command on {}", topic.key));
        holding_again(&viewer, seen);
    }
    drop((viewer, operator));
    assert!(served.stop().fault.is_none());
    let _ = std::fs::remove_dir_all(&dir);
}
