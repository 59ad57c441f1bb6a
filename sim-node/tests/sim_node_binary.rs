//! The real `sim-node` binary: its exit status for usage errors, and its socketcand server
//! under a flooding client (memory, the other clients' frame rate, the log's size).

use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::net::SocketAddr;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use canjoint_protocol::socketcand::{Message, Splitter};

mod common;
use common::Client;

const SIM_NODE: &str = env!("CARGO_BIN_EXE_sim-node");

/// Flooding time.
const FLOOD: Duration = Duration::from_secs(3);
/// Largest resident set allowed while flooded, kB.
const RSS_LIMIT_KB: u64 = 50 * 1024;

/// A sim-node killed by PID when dropped.
struct SimNode(Child);

impl Drop for SimNode {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn usage_error(args: &[&str]) -> String {
    let out = Command::new(SIM_NODE)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("run sim-node");
    assert_eq!(out.status.code(), Some(1), "{args:?}: {out:?}");
    assert!(out.stdout.is_empty(), "{args:?}: {out:?}");
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(stderr.lines().count(), 1, "{args:?}: one line: {stderr:?}");
    stderr
}

#[test]
fn usage_errors_exit_1_with_a_one_line_reason() {
    let duration = usage_error(&["--duration", "1e300"]);
    assert!(duration.contains("--duration"), "{duration}");
    assert!(duration.contains("(0, 1e7]"), "{duration}");
    usage_error(&["--duration", "0"]);
    usage_error(&["--duration", "NaN"]);
    let unknown = usage_error(&["--frobnicate"]);
    assert!(unknown.contains("--frobnicate"), "{unknown}");
    usage_error(&["--quirk", "nonsense"]);
    let help = Command::new(SIM_NODE).arg("--help").output().unwrap();
    assert_eq!(help.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&help.stdout).contains("--quirk"));
}

fn vm_rss_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status
        .lines()
        .find_map(|line| line.strip_prefix("VmRSS:"))
        .and_then(|rest| rest.trim().strip_suffix("kB"))
        .and_then(|kb| kb.trim().parse().ok())
        .expect("VmRSS in /proc/PID/status")
}

/// Starts `sim-node --listen 127.0.0.1:0` with its log in `log`; the address it listens on.
fn start_sim_node(log: &std::path::Path) -> (SimNode, SocketAddr) {
    let mut child = SimNode(
        Command::new(SIM_NODE)
            .args(["--listen", "127.0.0.1:0", "--duration", "60"])
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .expect("start sim-node"),
    );
    let stdout = child.0.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    thread::spawn(move || {
        let mut line = String::new();
        let _ = BufReader::new(stdout).read_line(&mut line);
        let _ = tx.send(line);
    });
    let line = rx
        .recv_timeout(Duration::from_secs(10))
        .expect("sim-node printed its address");
    let addr = line
        .trim()
        .strip_prefix("listening ")
        .unwrap_or_else(|| panic!("first line: {line:?}"))
        .parse()
        .unwrap();
    (child, addr)
}

/// What the observer saw: node frames (ODrive node 0: ids 0x000..0x01F) per 100 ms window,
/// the longest gap between two of them, their delay from the server's time stamp to their
/// arrival, and the number of other (flood) frames.
struct Reception {
    windows: Vec<usize>,
    longest_gap: Duration,
    delays_ms: Vec<f64>,
    flood_frames: usize,
}

impl Reception {
    fn delay_percentile_ms(&self, p: f64) -> f64 {
        let mut sorted = self.delays_ms.clone();
        sorted.sort_by(f64::total_cmp);
        sorted
            .get(((sorted.len() as f64 - 1.0) * p) as usize)
            .copied()
            .unwrap_or(f64::NAN)
    }
}

fn unix_now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

/// Reads for `duration` (from the first frame on) and sorts what arrives.
fn observe(mut client: Client, duration: Duration) -> Reception {
    let mut windows = vec![0; (duration.as_millis() / 100) as usize];
    let (mut longest_gap, mut flood_frames, mut delays_ms) = (Duration::ZERO, 0, Vec::new());
    let mut splitter = Splitter::new();
    let mut buf = vec![0u8; 64 * 1024];
    let mut first: Option<(Instant, Instant)> = None;
    loop {
        let n = client.stream.read(&mut buf).expect("observer read");
        assert!(n > 0, "sim-node closed the observer");
        splitter.push(&buf[..n]);
        let (now, unix_s) = (Instant::now(), unix_now_s());
        let (start, last) = first.get_or_insert((now, now));
        if now - *start >= duration {
            break;
        }
        while let Some(text) = splitter.next_message() {
            let Ok(Message::Frame(frame, stamp)) = Message::parse(&text.unwrap()) else {
                continue;
            };
            if frame.id().raw() < 0x20 {
                windows[(now - *start).as_millis() as usize / 100] += 1;
                longest_gap = longest_gap.max(now - *last);
                *last = now;
                delays_ms.push((unix_s - stamp.as_secs_f64()) * 1e3);
            } else {
                flood_frames += 1;
            }
        }
    }
    Reception {
        windows,
        longest_gap,
        delays_ms,
        flood_frames,
    }
}

/// Writes `< send >`s as fast as the socket takes them for [`FLOOD`], reading nothing.
fn flood(addr: SocketAddr) -> usize {
    let mut client = Client::handshake_to(addr);
    client
        .stream
        .set_write_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    let burst: String = (0..2000u32)
        .map(|i| format!("< send 7F0 4 {:x} {:x} 0 1 >", i & 0xFF, i >> 8))
        .collect();
    let (start, mut written) = (Instant::now(), 0);
    while start.elapsed() < FLOOD {
        match client.stream.write(burst.as_bytes()) {
            Ok(n) => written += n,
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) => panic!("flooding: {e}"),
        }
    }
    written
}

/// The flood tests run one after the other: each measures a sim-node that has the machine's
/// two cores to itself.
fn flood_slot() -> std::sync::MutexGuard<'static, ()> {
    static SLOT: std::sync::Mutex<()> = std::sync::Mutex::new(());
    SLOT.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

#[test]
fn a_flooding_client_neither_bloats_the_server_nor_starves_the_others() {
    let _slot = flood_slot();
    let log = std::env::temp_dir().join(format!("sim-node-flood-{}.log", std::process::id()));
    let (mut sim, addr) = start_sim_node(&log);
    let pid = sim.0.id();
    let observer = Client::handshake_to(addr);
    let watcher = thread::spawn(move || observe(observer, FLOOD + Duration::from_millis(300)));
    thread::sleep(Duration::from_millis(150));
    let flooder = thread::spawn(move || flood(addr));
    let mut max_rss_kb = 0;
    while !flooder.is_finished() {
        max_rss_kb = max_rss_kb.max(vm_rss_kb(pid));
        thread::sleep(Duration::from_millis(50));
    }
    let written = flooder.join().expect("flooder");
    let seen = watcher.join().expect("observer");
    max_rss_kb = max_rss_kb.max(vm_rss_kb(pid));

    // SIGTERM, then the summary line.
    // SAFETY: kill takes a PID and a signal number; the child is ours and not yet reaped.
    assert_eq!(unsafe { libc::kill(pid as i32, libc::SIGTERM) }, 0);
    let end = Instant::now() + Duration::from_secs(5);
    while sim.0.try_wait().unwrap().is_none() {
        assert!(Instant::now() < end, "sim-node did not end on SIGTERM");
        thread::sleep(Duration::from_millis(20));
    }
    let text = std::fs::read_to_string(&log).unwrap();
    let _ = std::fs::remove_file(&log);
    let summary = text
        .lines()
        .find(|line| line.contains("summary:") && line.contains("connections"))
        .unwrap_or_else(|| panic!("no summary in the log:\n{text}"));
    eprintln!(
        "flood: {written} bytes written; sim-node max RSS {max_rss_kb} kB; observer: node \
         frames per 100 ms {:?}, longest gap {:?}, delay p50 {:.2} ms p99 {:.2} ms max {:.2} \
         ms, {} flood frames; {} log lines\n{summary}",
        seen.windows,
        seen.longest_gap,
        seen.delay_percentile_ms(0.5),
        seen.delay_percentile_ms(0.99),
        seen.delay_percentile_ms(1.0),
        seen.flood_frames,
        text.lines().count()
    );

    assert!(max_rss_kb < RSS_LIMIT_KB, "RSS {max_rss_kb} kB under flood");
    // One node streams about 2 frames per ms: 200 per window. Allow for a loaded machine.
    // The last window is cut short by the end of the observation.
    let full = &seen.windows[..seen.windows.len().saturating_sub(1)];
    assert!(
        full.len() >= 20 && full.iter().all(|n| *n >= 100),
        "node frames per 100 ms: {:?}",
        seen.windows
    );
    assert!(
        seen.longest_gap < Duration::from_millis(50),
        "gap {:?}",
        seen.longest_gap
    );
    // The flood's frames reach the observer at no more than the bus's pace (9 per ms).
    assert!(seen.flood_frames > 0);
    assert!(
        seen.flood_frames as f64 <= 9.0 * FLOOD.as_millis() as f64 + 64.0 + 500.0,
        "{} flood frames forwarded",
        seen.flood_frames
    );
    assert!(
        text.lines().count() < 60,
        "rate-limited log: {} lines",
        text.lines().count()
    );
    let number_before = |key: &str| -> u64 {
        let head = &summary[..summary.find(key).unwrap_or_else(|| panic!("{key}"))];
        head.split_whitespace().last().unwrap().parse().unwrap()
    };
    assert!(
        number_before(" host frames dropped for flooding") > 0,
        "{summary}"
    );
    assert!(written > 1_000_000, "the flood wrote {written} bytes");
}

/// Clients flooding at once, together far beyond the bus's capacity.
const FLOODERS: usize = 20;
/// Largest growth of the resident set under their flood, kB.
const FLOOD_GROWTH_LIMIT_KB: u64 = 8 * 1024;
/// Longest time from a command to the heartbeat that shows it, once the flood has ended.
const COMMAND_LIMIT: Duration = Duration::from_secs(1);

#[test]
fn many_flooding_clients_neither_bloat_the_server_nor_delay_the_next_client() {
    use canjoint_protocol::odrive::{self, AxisState, Body, Message as OdriveMessage, Profile};

    let _slot = flood_slot();

    let log = std::env::temp_dir().join(format!("sim-node-floods-{}.log", std::process::id()));
    let (sim, addr) = start_sim_node(&log);
    let pid = sim.0.id();
    thread::sleep(Duration::from_millis(200));
    let start_rss_kb = vm_rss_kb(pid);
    let flooders: Vec<_> = (0..FLOODERS)
        .map(|_| thread::spawn(move || flood(addr)))
        .collect();
    let mut max_rss_kb = start_rss_kb;
    while !flooders.iter().all(|f| f.is_finished()) {
        max_rss_kb = max_rss_kb.max(vm_rss_kb(pid));
        thread::sleep(Duration::from_millis(50));
    }
    let written: usize = flooders
        .into_iter()
        .map(|f| f.join().expect("flooder"))
        .sum();
    max_rss_kb = max_rss_kb.max(vm_rss_kb(pid));

    // Right after the flood, a new client is heard and served at once.
    let mut client = Client::handshake_to(addr);
    let request = odrive::encode(
        Profile::Fw06,
        0,
        &OdriveMessage::SetAxisState(AxisState::ClosedLoopControl),
    )
    .unwrap();
    client.send_frame(request);
    let sent = Instant::now();
    let served = loop {
        let elapsed = sent.elapsed();
        if elapsed > COMMAND_LIMIT {
            break None;
        }
        let Message::Frame(frame, _) = client.next() else {
            continue;
        };
        if let Ok(Body::Message(OdriveMessage::Heartbeat(hb))) =
            odrive::decode(Profile::Fw06, &frame).map(|d| d.body)
        {
            if hb.axis_state == AxisState::ClosedLoopControl {
                break Some(elapsed);
            }
        }
    };
    drop(client);
    drop(sim);
    let text = std::fs::read_to_string(&log).unwrap();
    let _ = std::fs::remove_file(&log);
    eprintln!(
        "{FLOODERS} flooders wrote {written} bytes; sim-node RSS {start_rss_kb} kB before, \
         {max_rss_kb} kB at most; the next client's command served after {served:?}"
    );
    assert!(
        max_rss_kb < start_rss_kb + FLOOD_GROWTH_LIMIT_KB,
        "RSS {start_rss_kb} kB before, {max_rss_kb} kB under the flood"
    );
    assert!(
        served.is_some(),
        "the command was not served within {COMMAND_LIMIT:?}\n{text}"
    );
    let warnings = text.lines().filter(|line| line.contains("WARN")).count();
    assert!(warnings < 40, "rate-limited warnings: {warnings}\n{text}");
}

/// Longest time sim-node may take to refuse a file at start-up.
const REFUSAL_LIMIT: Duration = Duration::from_secs(5);
/// Address space a sim-node that refuses its input may take, bytes: should it read a device
/// without end instead, it fails here rather than exhausting the machine.
const REFUSAL_ADDRESS_SPACE_BYTES: u64 = 2 << 30;

/// Runs sim-node with `args`, which must end it within [`REFUSAL_LIMIT`] with exit status 1
/// and one line on stderr; that line.
fn refused(args: &[&std::ffi::OsStr]) -> String {
    use std::os::unix::process::CommandExt;

    let mut command = Command::new(SIM_NODE);
    command
        .args(args)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    // SAFETY: setrlimit is async-signal-safe and touches only the limit struct passed to it.
    unsafe {
        command.pre_exec(|| {
            let limit = libc::rlimit {
                rlim_cur: REFUSAL_ADDRESS_SPACE_BYTES,
                rlim_max: REFUSAL_ADDRESS_SPACE_BYTES,
            };
            if libc::setrlimit(libc::RLIMIT_AS, &limit) == 0 {
                Ok(())
            } else {
                Err(std::io::Error::last_os_error())
            }
        });
    }
    let mut child = SimNode(command.spawn().expect("start sim-node"));
    let end = Instant::now() + REFUSAL_LIMIT;
    let status = loop {
        if let Some(status) = child.0.try_wait().unwrap() {
            break status;
        }
        assert!(
            Instant::now() < end,
            "sim-node {args:?} still running after {REFUSAL_LIMIT:?}"
        );
        thread::sleep(Duration::from_millis(10));
    };
    let mut stderr = String::new();
    child
        .0
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    assert_eq!(status.code(), Some(1), "{args:?}: {status}, {stderr}");
    assert_eq!(stderr.lines().count(), 1, "{args:?}: one line: {stderr:?}");
    stderr
}

/// A scratch directory of this test process, removed when dropped.
struct Scratch(std::path::PathBuf);

impl Scratch {
    fn new(label: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("sim-node-{label}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }

    fn fifo(&self, name: &str) -> std::path::PathBuf {
        let path = self.0.join(name);
        let c_path = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: mkfifo reads the NUL-terminated path and nothing else.
        assert_eq!(unsafe { libc::mkfifo(c_path.as_ptr(), 0o600) }, 0, "mkfifo");
        path
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn a_config_or_arm_file_that_is_no_small_regular_file_is_refused_at_once() {
    let dir = Scratch::new("files");
    let zero = std::ffi::OsStr::new("/dev/zero");
    let e = refused(&["--config".as_ref(), zero]);
    assert!(
        e.contains("cannot read sim-node configuration /dev/zero: not a regular file"),
        "{e}"
    );
    let fifo = dir.fifo("config.fifo");
    let e = refused(&["--config".as_ref(), fifo.as_os_str()]);
    assert!(
        e.contains(&format!("{}: not a regular file", fifo.display())),
        "{e}"
    );
    let big = dir.0.join("big.toml");
    let limit = canjoint_sim::config_file::MAX_CONFIG_FILE_BYTES;
    std::fs::write(&big, vec![b'\n'; limit as usize + 1]).unwrap();
    let e = refused(&["--config".as_ref(), big.as_os_str()]);
    assert!(
        e.contains(&format!("{} bytes, more than the {limit}", limit + 1)),
        "{e}"
    );

    let e = refused(&["--arm".as_ref(), zero]);
    assert!(e.contains("--arm /dev/zero: not a regular file"), "{e}");
    // The arm file names a URDF that is a FIFO.
    let urdf_fifo = dir.fifo("arm.urdf");
    let arm = dir.0.join("arm.toml");
    std::fs::write(
        &arm,
        "[arm]\nurdf = \"arm.urdf\"\n[[arm.joints]]\nname = \"j\"\nnode = 1\nrotor_inertia_kg_m2 = 0.1\n",
    )
    .unwrap();
    let e = refused(&["--arm".as_ref(), arm.as_os_str()]);
    assert!(
        e.contains(&format!(
            "cannot read URDF {}: not a regular file",
            urdf_fifo.display()
        )),
        "{e}"
    );
}

#[test]
fn an_arm_of_a_5000_link_chain_is_refused_not_a_stack_overflow() {
    let dir = Scratch::new("chain");
    let mut urdf = String::from("<robot name=\"chain\"><link name=\"l0\"/>\n");
    for k in 1..5000 {
        urdf += &format!(
            "<link name=\"l{k}\"/><joint name=\"j{k}\" type=\"continuous\"><origin xyz=\"0.01 0 0\"/>\
             <parent link=\"l{}\"/><child link=\"l{k}\"/><axis xyz=\"0 0 1\"/></joint>\n",
            k - 1
        );
    }
    urdf += "</robot>\n";
    std::fs::write(dir.0.join("chain.urdf"), urdf).unwrap();
    let arm = dir.0.join("chain.toml");
    std::fs::write(
        &arm,
        "[arm]\nurdf = \"chain.urdf\"\n[[arm.joints]]\nname = \"j4999\"\nnode = 1\nrotor_inertia_kg_m2 = 0.1\n",
    )
    .unwrap();
    let e = refused(&["--arm".as_ref(), arm.as_os_str()]);
    assert!(
        e.contains("the URDF has 4999 joints, more than the 1000"),
        "{e}"
    );
}

#[test]
fn plant_values_out_of_range_are_refused_naming_the_key_and_value() {
    let dir = Scratch::new("ranges");
    let arm = dir.0.join("planar.toml");
    std::fs::write(
        &arm,
        "[arm]\nplanar2 = { m1_kg = -2.0 }\n\
         [[arm.joints]]\nname = \"shoulder\"\nnode = 1\nrotor_inertia_kg_m2 = 0.25\n\
         [[arm.joints]]\nname = \"elbow\"\nnode = 2\nrotor_inertia_kg_m2 = 0.25\n",
    )
    .unwrap();
    let e = refused(&["--arm".as_ref(), arm.as_os_str()]);
    assert!(
        e.contains("planar2.m1_kg = -2: must be a finite number ≥ 0"),
        "{e}"
    );

    let config = dir.0.join("fast.toml");
    std::fs::write(&config, "[plant.integration]\nrate_hz = 1e9\n").unwrap();
    let e = refused(&["--config".as_ref(), config.as_os_str()]);
    assert!(
        e.contains("integration.rate_hz = 1000000000: must be 1000 to 100000 Hz"),
        "{e}"
    );

    let e = refused(&["--disturbance".as_ref(), "step:1:1e300".as_ref()]);
    assert!(
        e.contains("the torque 1e300 N·m is beyond ±10000.0 N·m"),
        "{e}"
    );
    let e = refused(&["--disturbance".as_ref(), "step:1e300:1".as_ref()]);
    assert!(e.contains("the start time 1e300 s"), "{e}");
}

#[test]
fn a_push_is_refused_for_an_arm_and_a_bad_push_or_bus_latency_names_its_value() {
    let dir = Scratch::new("push");
    let arm = dir.0.join("planar.toml");
    std::fs::write(
        &arm,
        "[arm]\nplanar2 = {}\n\
         [[arm.joints]]\nname = \"shoulder\"\nnode = 1\nrotor_inertia_kg_m2 = 0.25\n\
         [[arm.joints]]\nname = \"elbow\"\nnode = 2\nrotor_inertia_kg_m2 = 0.25\n",
    )
    .unwrap();
    let e = refused(&[
        "--arm".as_ref(),
        arm.as_os_str(),
        "--fault".as_ref(),
        "push=1:2".as_ref(),
    ]);
    assert!(
        e.contains("--fault push acts on the single-joint plant"),
        "{e}"
    );
    let e = usage_error(&["--fault", "push=1:2:-3"]);
    assert!(
        e.contains("push=1:2:-3") && e.contains("the duration -3.0 s"),
        "{e}"
    );
    let config = dir.0.join("slow-bus.toml");
    std::fs::write(&config, "[bus]\nlatency_s = 0.5\n").unwrap();
    let e = refused(&["--config".as_ref(), config.as_os_str()]);
    assert!(e.contains("bus.latency_s = 0.5"), "{e}");
}

#[test]
fn a_can_fd_drive_is_refused_on_socketcand_before_anything_is_served() {
    let reason = refused(&["--protocol".as_ref(), "moteus".as_ref()]);
    assert!(
        reason.contains("moteus speaks CAN FD") && reason.contains("socketcand"),
        "{reason}"
    );
    assert!(!reason.contains("listening"), "{reason}");
    // A classic 29-bit drive is served there; an id the drive cannot have is refused.
    let reason = refused(&[
        "--protocol".as_ref(),
        "robstride".as_ref(),
        "--node".as_ref(),
        "0".as_ref(),
    ]);
    assert!(reason.contains("1 to 127"), "{reason}");
}
