//! Bad input to the real binaries ends them quickly with exit 1 and one line naming the value
//! (README: exit codes), never a hang, a clap usage code (2) or a run: a duplicate node,
//! absurd numbers, a FIFO as the configuration, parse errors, and outputs that cannot be
//! written (`/dev/full`). All runs use the embedded sim or no bus at all.

use std::time::Duration;

use canjoint_system_tests::build_binaries;
use canjoint_system_tests::cli::{self, EXIT_BAD_INPUT, Ended};
use canjoint_system_tests::process::Scratch;

/// Bad input is refused before anything runs: well within this, even on a loaded machine.
const QUICK: Duration = Duration::from_secs(5);
/// A hung run is killed after this.
const LIMIT: Duration = Duration::from_secs(30);

/// [`cli::gateway`] or [`cli::sim_node`].
type Program = fn(&[&str], &Scratch, Duration) -> Ended;

/// Runs `program` with `args`: it must be refused quickly, with exit 1.
fn refused(program: Program, args: &[&str], scratch: &Scratch) -> Ended {
    let ended = program(args, scratch, LIMIT);
    ended.assert_exit(EXIT_BAD_INPUT, QUICK);
    ended
}

#[test]
fn a_node_named_twice_is_refused_naming_it() {
    build_binaries();
    let scratch = Scratch::new("dup-node");
    for (nodes, words) in [
        ("0,0", &["--node", "node 0", "twice"][..]),
        ("2,5,2", &["node 2", "twice"]),
    ] {
        let args = ["--node", nodes, "step", "--velocity", "0.1"];
        refused(cli::gateway, &args, &scratch).assert_one_line_naming(words);
    }
}

#[test]
fn an_arm_with_a_negative_mass_is_refused_naming_it() {
    build_binaries();
    let scratch = Scratch::new("negative-mass");
    let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/../gateway/arms/planar2.toml");
    let text = std::fs::read_to_string(shipped).expect("the shipped planar arm");
    assert!(text.contains("m1_kg = 2.0"), "the shipped arm changed");
    let path = scratch.path("negative.toml");
    std::fs::write(&path, text.replace("m1_kg = 2.0", "m1_kg = -2.0")).unwrap();
    let args = ["--arm", path.to_str().unwrap(), "step", "--velocity", "0.1"];
    refused(cli::gateway, &args, &scratch).assert_one_line_naming(&["planar2.m1_kg = -2"]);
}

#[test]
fn absurd_numbers_are_refused_naming_the_value() {
    build_binaries();
    let scratch = Scratch::new("absurd");
    let step = |extra: &[&'static str]| -> Vec<&'static str> {
        ["step", "--velocity", "0.1"]
            .iter()
            .chain(extra)
            .copied()
            .collect()
    };
    let cases: [(Program, Vec<&str>, &[&str]); 13] = [
        (
            cli::gateway,
            step(&["--duration", "1e9"]),
            &["--duration", "1000000000"],
        ),
        (
            cli::gateway,
            step(&["--duration", "1e300"]),
            &["--duration"],
        ),
        (
            cli::gateway,
            step(&["--duration=-1"]),
            &["--duration", "-1"],
        ),
        (cli::gateway, step(&["--duration", "NaN"]), &["--duration"]),
        (
            cli::gateway,
            step(&["--rate", "1e9"]),
            &["rate", "1000000000"],
        ),
        (
            cli::gateway,
            vec!["identify", "--dwell", "1e9"],
            &["--dwell", "1000000000"],
        ),
        (
            cli::gateway,
            vec!["status", "--timeout", "1e300"],
            &["--timeout"],
        ),
        (
            cli::sim_node,
            vec!["--duration", "1e300"],
            &["--duration", "1e300"],
        ),
        (
            cli::gateway,
            vec!["impedance", "--stiffness=-5", "--damping", "1"],
            &["--stiffness", "stiffness_nm_per_rad -5"],
        ),
        // Gains beyond what the loop renders stably on this joint (they chattered at the
        // torque limit): refused before motion, naming the limits.
        (
            cli::gateway,
            vec!["impedance", "--stiffness", "1000000", "--damping", "0"],
            &[
                "stiffness 1000000",
                "renders at most 50 Hz",
                "stiffness up to",
            ],
        ),
        (
            cli::gateway,
            vec![
                "--protocol",
                "mit",
                "impedance",
                "--stiffness",
                "100000",
                "--damping",
                "0",
            ],
            &["stiffness 100000", "renders at most"],
        ),
        (
            cli::gateway,
            vec!["impedance", "--stiffness", "10", "--damping", "1000"],
            &["damping 1000", "damping up to"],
        ),
        (
            cli::gateway,
            vec![
                "impedance",
                "--stiffness",
                "20",
                "--damping",
                "1",
                "--compensation",
                "model+observer",
            ],
            &["model+observer", "push"],
        ),
    ];
    for (program, args, words) in cases {
        refused(program, &args, &scratch).assert_one_line_naming(words);
    }
}

#[test]
fn absurd_limits_in_the_config_are_refused_naming_the_key() {
    build_binaries();
    let scratch = Scratch::new("absurd-config");
    for (protocol, text, key) in [
        (
            "odrive",
            "[drive]\ncurrent_limit_a = 1e40\n",
            "drive.current_limit_a",
        ),
        (
            "mit",
            "[mit]\ntorque_limit_nm = 1e40\n",
            "mit.torque_limit_nm",
        ),
    ] {
        let path = scratch.path(&format!("{protocol}.toml"));
        std::fs::write(&path, text).unwrap();
        let path = path.to_str().unwrap();
        let args = [
            "--config",
            path,
            "--protocol",
            protocol,
            "step",
            "--velocity",
            "0.1",
        ];
        refused(cli::gateway, &args, &scratch).assert_one_line_naming(&[key, path]);
    }
}

#[test]
fn a_fifo_as_the_config_is_refused_without_waiting_for_a_writer() {
    build_binaries();
    let scratch = Scratch::new("fifo-config");
    let fifo = scratch.path("config.toml");
    let c_path = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo with a valid NUL-terminated path in our scratch directory.
    assert_eq!(unsafe { libc::mkfifo(c_path.as_ptr(), 0o600) }, 0, "mkfifo");
    let fifo = fifo.to_str().unwrap();
    refused(
        cli::gateway,
        &["--config", fifo, "step", "--velocity", "0.1"],
        &scratch,
    )
    .assert_one_line_naming(&[fifo, "not a regular file"]);
}

#[test]
fn parse_errors_exit_1_not_clap_2() {
    build_binaries();
    let scratch = Scratch::new("parse-errors");
    let gateway: &[&[&str]] = &[
        &["--no-such-flag", "step", "--velocity", "0.1"],
        &["step", "--velocity", "0.1", "--no-such-flag"],
        &["--bus", "what://x", "step", "--velocity", "0.1"],
        &[
            "--bus",
            "socketcand://127.0.0.1/vcan0",
            "step",
            "--velocity",
            "0.1",
        ],
        &["--node", "64", "step", "--velocity", "0.1"],
        &["--node", "x", "step", "--velocity", "0.1"],
        &["--protocol", "canopen", "step", "--velocity", "0.1"],
        &["step"],
        &["step", "--velocity"],
        &["no-such-command"],
        &[],
    ];
    let sim_node: &[&[&str]] = &[
        &["--no-such-flag"],
        &["--listen", "not-an-address"],
        &["--node", "64"],
        &["--protocol", "canopen"],
        &["--duration"],
    ];
    for (program, cases) in [
        (cli::gateway as Program, gateway),
        (cli::sim_node, sim_node),
    ] {
        for args in cases {
            let ended = refused(program, args, &scratch);
            assert!(
                !ended.message_lines().is_empty(),
                "`{}` said nothing",
                ended.shown
            );
        }
    }
}

/// `/dev/full` takes no byte: the record cannot be written, and the run says so (exit 1, an
/// output that could not be written, for both).
#[test]
fn an_unwritable_record_or_candump_fails_the_run_with_the_reason() {
    build_binaries();
    let scratch = Scratch::new("dev-full");
    for flag in ["--record", "--candump"] {
        let args = [&cli::SHORT_STEP[..], &[flag, "/dev/full"]].concat();
        let ended = cli::gateway(&args, &scratch, LIMIT);
        assert!(
            ended.code == 1 && ended.took <= QUICK,
            "`{}`: exit {} after {:?}; stderr: {}",
            ended.shown,
            ended.code,
            ended.took,
            ended.stderr
        );
        let reason = ended
            .message_lines()
            .into_iter()
            .rev()
            .find(|line| line.starts_with("gateway: "))
            .unwrap_or_default();
        assert!(
            reason.contains(&format!("{flag} /dev/full")) && reason.contains("No space left"),
            "`{}`: the reason should name the file and the error: {:?}",
            ended.shown,
            ended.stderr
        );
    }
}

#[test]
fn decode_reads_an_endless_line_in_bounded_memory_and_goes_on() {
    use std::io::Write;
    use std::process::{Command, Stdio};
    build_binaries();
    let mut child = canjoint_system_tests::Child(
        Command::new(canjoint_system_tests::binary(
            "canjoint-gateway-cli",
            "gateway",
        ))
        .arg("decode")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start gateway decode"),
    );
    let mut input = child.0.stdin.take().expect("stdin");
    let writer = std::thread::spawn(move || {
        // 64 MB without a newline, then a good line.
        let chunk = vec![b'x'; 1 << 20];
        for _ in 0..64 {
            input.write_all(&chunk).expect("decode reads on");
        }
        input
            .write_all(b"\n(1436509052.249713) can0 029#0000A03F000060C0\n")
            .unwrap();
    });
    let pid = child.0.id();
    let mut peak_kb = 0u64;
    while !writer.is_finished() {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
        if let Some(kb) = status
            .lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        {
            peak_kb = peak_kb.max(kb);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    writer.join().unwrap();
    let mut stdout = child.0.stdout.take().expect("stdout");
    let (status, _) = canjoint_system_tests::process::wait_bounded(&mut child, LIMIT, "decode");
    let mut out = String::new();
    std::io::Read::read_to_string(&mut stdout, &mut out).unwrap();
    assert!(status.success(), "decode: {status:?}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 2, "{out}");
    assert!(
        lines[0].contains("\"line\":1") && lines[0].contains("longer than"),
        "{out}"
    );
    assert!(lines[1].contains("Get_Encoder_Estimates"), "{out}");
    assert!(
        peak_kb < 32 * 1024,
        "decode held {peak_kb} kB of a 64 MB line"
    );
}

#[test]
fn huge_and_tiny_values_are_echoed_short() {
    build_binaries();
    let scratch = Scratch::new("short-numbers");
    for (args, shown) in [
        (
            vec!["step", "--velocity", "0.1", "--duration", "1e300"],
            "1e300",
        ),
        (
            vec!["sine", "--amplitude=-1e-300", "--frequency", "1"],
            "-1e-300",
        ),
    ] {
        let ended = refused(cli::gateway, &args, &scratch);
        ended.assert_one_line_naming(&[shown]);
        assert!(
            ended.stderr.len() < 200,
            "{args:?}: the value echoed at length: {}",
            ended.stderr
        );
    }
}
