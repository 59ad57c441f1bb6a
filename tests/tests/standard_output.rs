//! What the real `gateway` prints must reach its standard output, or the command fails. A
//! full disk (`/dev/full`) or a closed output used to panic (exit 101), hang `serve`, or lose
//! the output with exit 0. Now: the safe stop first, then exit 1 naming the failed write; a
//! closed output is refused before anything is sent; two options naming one file are refused.

use std::fs::File;
use std::io::Write;
use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};
use std::time::Duration;

use canjoint_system_tests::cli;
use canjoint_system_tests::process::{Scratch, exit_code, wait_bounded};
use canjoint_system_tests::{Child, binary, build_binaries};

/// Bound on each run (a hang fails the test, not the suite).
const LIMIT: Duration = Duration::from_secs(30);

/// The gateway with `args`, standard output `stdout` (None: closed), standard input `stdin`
/// written then held open for `hold`; its exit code and standard error.
fn gateway(args: &[&str], stdout: Option<File>, stdin: &str, hold: Duration) -> (i32, String) {
    // Each run its own directory: the tests run in parallel.
    static RUNS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let run = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let scratch = Scratch::new(&format!("stdout-{run}"));
    let err_path = scratch.path("stderr");
    let mut command = Command::new(binary("canjoint-gateway-cli", "gateway"));
    command
        .args(args)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::piped())
        .stderr(File::create(&err_path).unwrap());
    match stdout {
        Some(file) => {
            command.stdout(file);
        }
        None => {
            // SAFETY: between fork and exec only close(2), which is async-signal-safe.
            unsafe {
                command.pre_exec(|| {
                    libc::close(1);
                    Ok(())
                });
            }
        }
    }
    let mut child = Child(command.spawn().expect("start gateway"));
    let mut input = child.0.stdin.take().expect("piped stdin");
    let _ = input.write_all(stdin.as_bytes());
    std::thread::sleep(hold);
    drop(input);
    let (status, _) = wait_bounded(&mut child, LIMIT, &args.join(" "));
    (
        exit_code(status),
        std::fs::read_to_string(&err_path).unwrap(),
    )
}

fn full() -> Option<File> {
    Some(
        File::options()
            .write(true)
            .open("/dev/full")
            .expect("/dev/full"),
    )
}

#[test]
fn a_full_standard_output_is_exit_1_after_the_run_not_a_panic() {
    build_binaries();
    let step = ["step", "--velocity", "0.5", "--duration", "1", "--quiet"];
    for extra in [&[][..], &["--json"]] {
        let args: Vec<&str> = step.iter().chain(extra).copied().collect();
        let (code, stderr) = gateway(&args, full(), "", Duration::ZERO);
        assert_eq!(code, 1, "{args:?}: {stderr}");
        assert!(
            stderr.contains("cannot write to standard output") && !stderr.contains("panicked"),
            "{args:?}: {stderr}"
        );
    }
    let (code, stderr) = gateway(
        &["encode", "set-input-torque", "1.0"],
        full(),
        "",
        Duration::ZERO,
    );
    assert_eq!(code, 1, "encode: {stderr}");
    assert!(!stderr.contains("panicked"), "encode: {stderr}");
}

#[test]
fn serve_with_a_failing_output_stops_itself_with_exit_1() {
    build_binaries();
    // Input stays open: before, the server ran on until killed.
    let args = ["serve", "--state-rate", "10"];
    for input in ["{\"cmd\":\"hold\"}\n", ""] {
        let (code, stderr) = gateway(&args, full(), input, Duration::from_secs(3));
        assert_eq!(code, 1, "serve > /dev/full with {input:?}: {stderr}");
        assert!(
            stderr.contains("cannot write to standard output"),
            "{stderr}"
        );
    }
}

#[test]
fn a_candump_that_fails_after_the_run_is_exit_1() {
    build_binaries();
    let (code, stderr) = gateway(
        &["serve", "--candump", "/dev/full"],
        Some(File::create("/dev/null").unwrap()),
        "",
        Duration::ZERO,
    );
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("--candump /dev/full") && stderr.contains("write failed"),
        "{stderr}"
    );
}

#[test]
fn a_closed_standard_output_is_refused_before_anything_is_sent() {
    build_binaries();
    let (code, stderr) = gateway(
        &["step", "--velocity", "0.5", "--duration", "1", "--quiet"],
        None,
        "",
        Duration::ZERO,
    );
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("standard output is closed"), "{stderr}");
}

#[test]
fn two_outputs_naming_one_file_are_refused() {
    build_binaries();
    let scratch = Scratch::new("same-file");
    let path = scratch.path("run.csv");
    let path = path.to_str().unwrap();
    let ended = cli::gateway(
        &[
            "step",
            "--velocity",
            "0.1",
            "--duration",
            "0.5",
            "--record",
            path,
            "--candump",
            path,
        ],
        &scratch,
        LIMIT,
    );
    ended.assert_exit(1, LIMIT).assert_one_line_naming(&[
        "--record",
        "--candump",
        "give each its own file",
    ]);
}
