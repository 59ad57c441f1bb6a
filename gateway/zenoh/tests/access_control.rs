//! Zenoh's own access control, configured in a file as the README shows: two clients on the
//! same loopback interface log in with different user names; a rule denies `cmd` queries to
//! one of them. Its commands go nowhere (no reply, no motion) while it still reads the state;
//! the other client's commands work.

mod support;

use std::time::Duration;

use serde_json::json;
use support::{Served, wait_state};

const NODE: u8 = 1;

#[test]
fn a_rule_denying_cmd_to_a_client_stops_its_commands_and_only_its() {
    let dir = std::env::temp_dir().join(format!("canjoint-acl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let credentials = dir.join("credentials.txt");
    std::fs::write(
        &credentials,
        "viewer:viewer-secret\noperator:operator-secret\n",
    )
    .unwrap();
    let server_config = dir.join("server.json5");
    std::fs::write(
        &server_config,
        format!(
            r#"{{
  transport: {{ auth: {{ usrpwd: {{ dictionary_file: "{}" }} }} }},
  access_control: {{
    enabled: true,
    default_permission: "allow",
    rules: [{{ id: "no_commands", permission: "deny", flows: ["ingress"],
               messages: ["query", "put"], key_exprs: ["canjoint/**/cmd"] }}],
    subjects: [{{ id: "viewers", usernames: ["viewer"] }}],
    policies: [{{ rules: ["no_commands"], subjects: ["viewers"] }}],
  }},
}}"#,
            credentials.display()
        ),
    )
    .unwrap();
    let login = |user: &str| {
        let path = dir.join(format!("{user}.json5"));
        std::fs::write(
            &path,
            format!(r#"{{ transport: {{ auth: {{ usrpwd: {{ user: "{user}", password: "{user}-secret" }} }} }} }}"#),
        )
        .unwrap();
        path
    };
    let served = Served::start(&[NODE], 100.0, Some(&server_config));
    let viewer = served.client_with(Some(&login("viewer")));
    let operator = served.client_with(Some(&login("operator")));

    let holding = wait_state(
        &viewer,
        NODE,
        Duration::from_secs(15),
        "the viewer reads state",
        |s| s.motion == "hold",
    );
    let denied = viewer
        .command(Some(NODE), &json!({"cmd": "velocity", "vel_rad_s": 0.5}))
        .unwrap_err()
        .to_string();
    assert!(
        denied.contains("no reply") && denied.contains("access control"),
        "{denied}"
    );
    let still = wait_state(
        &viewer,
        NODE,
        Duration::from_secs(5),
        "still holding",
        |_| true,
    );
    assert_eq!(
        still.motion_id, holding.motion_id,
        "the denied command moved the joint"
    );

    let reply = operator
        .command(Some(NODE), &json!({"cmd": "velocity", "vel_rad_s": 0.1}))
        .unwrap();
    assert_eq!(reply["ok"], true, "{reply}");
    let motion = reply["motion"].as_u64().unwrap();
    wait_state(
        &viewer,
        NODE,
        Duration::from_secs(5),
        "the operator's motion",
        |s| s.motion_id == motion,
    );
    let _ = std::fs::remove_dir_all(&dir);
}
