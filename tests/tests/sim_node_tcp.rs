//! The real `sim-node` binary on a free loopback port, driven over TCP as a socketcand client
//! through a full ODrive session: closed loop, torque both ways, watchdog expiry, Estop,
//! Clear_Errors. Feedback comes only from the cyclic messages (raw mode has no remote frames).

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use canjoint_protocol::Frame;
use canjoint_protocol::odrive::{
    self, AxisErrorV06, AxisState, Body, ControlMode, Heartbeat, InputMode, Message, Profile,
};
use canjoint_protocol::socketcand::{Message as Sc, Splitter};
use canjoint_system_tests::{Child, binary};

const NODE: u8 = 3;

struct Session {
    stream: TcpStream,
    splitter: Splitter,
}

impl Session {
    fn recv_raw(&mut self) -> String {
        let mut buf = [0u8; 256];
        let n = self.stream.read(&mut buf).unwrap();
        String::from_utf8_lossy(&buf[..n]).into_owned()
    }

    fn send(&mut self, message: Message) {
        let frame = odrive::encode(Profile::Fw06, NODE, &message).unwrap();
        self.stream
            .write_all(Sc::Send(frame).to_string().as_bytes())
            .unwrap();
    }

    /// Decoded frames of our node for `duration`.
    fn listen(&mut self, duration: Duration) -> Vec<Message> {
        let end = Instant::now() + duration;
        let mut out = Vec::new();
        let mut buf = [0u8; 8192];
        while Instant::now() < end {
            let n = self.stream.read(&mut buf).unwrap();
            assert!(n > 0, "sim-node closed the connection");
            self.splitter.push(&buf[..n]);
            while let Some(text) = self.splitter.next_message() {
                let Sc::Frame(frame, _) = Sc::parse(&text.unwrap()).unwrap() else {
                    continue;
                };
                out.extend(decode(&frame));
            }
        }
        out
    }
}

fn decode(frame: &Frame) -> Option<Message> {
    let decoded = odrive::decode(Profile::Fw06, frame).ok()?;
    match decoded.body {
        Body::Message(m) if decoded.node_id == NODE => Some(m),
        _ => None,
    }
}

fn last_heartbeat(messages: &[Message]) -> Heartbeat {
    messages
        .iter()
        .rev()
        .find_map(|m| {
            if let Message::Heartbeat(hb) = m {
                Some(*hb)
            } else {
                None
            }
        })
        .expect("a heartbeat")
}

fn mean_velocity(messages: &[Message]) -> f32 {
    let v: Vec<f32> = messages
        .iter()
        .filter_map(|m| {
            if let Message::EncoderEstimates { vel_turn_s, .. } = m {
                Some(*vel_turn_s)
            } else {
                None
            }
        })
        .collect();
    assert!(v.len() > 50, "encoder stream: {} messages", v.len());
    let tail = &v[v.len() / 2..];
    tail.iter().sum::<f32>() / tail.len() as f32
}

#[test]
fn full_session_over_socketcand() {
    let config = std::env::temp_dir().join(format!("sim-node-tcp-{}.toml", std::process::id()));
    std::fs::write(&config, "[node]\nwatchdog_timeout_s = 0.3\n").unwrap();
    let mut child = Child(
        Command::new(binary("canjoint-sim", "sim-node"))
            .args([
                "--listen",
                "127.0.0.1:0",
                "--node",
                "3",
                "--duration",
                "60",
                "--config",
            ])
            .arg(&config)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .spawn()
            .expect("start sim-node"),
    );
    let mut line = String::new();
    BufReader::new(child.0.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line
        .trim()
        .strip_prefix("listening ")
        .unwrap_or_else(|| panic!("first line: {line:?}"))
        .to_owned();
    assert!(addr.starts_with("127.0.0.1:"), "{addr}");

    let stream = TcpStream::connect(&addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(3)))
        .unwrap();
    let mut s = Session {
        stream,
        splitter: Splitter::new(),
    };
    assert_eq!(s.recv_raw(), "< hi >");
    s.stream.write_all(b"< open vcan0 >").unwrap();
    assert_eq!(s.recv_raw(), "< ok >");
    s.stream.write_all(b"< rawmode >").unwrap();
    assert_eq!(s.recv_raw(), "< ok >");
    assert_eq!(
        last_heartbeat(&s.listen(Duration::from_millis(250))).axis_state,
        AxisState::Idle
    );

    // Closed loop in torque mode.
    s.send(Message::SetControllerMode {
        control_mode: ControlMode::TorqueControl,
        input_mode: InputMode::Passthrough,
    });
    s.send(Message::SetAxisState(AxisState::ClosedLoopControl));
    let hb = last_heartbeat(&s.listen(Duration::from_millis(250)));
    assert_eq!(
        (hb.axis_state, hb.axis_error),
        (AxisState::ClosedLoopControl, 0)
    );

    // Torque both ways, feeding the watchdog every 50 ms.
    for (torque_nm, sign) in [(0.3f32, 1.0f32), (-0.3, -1.0)] {
        let mut seen = Vec::new();
        for _ in 0..12 {
            s.send(Message::SetInputTorque { torque_nm });
            seen.extend(s.listen(Duration::from_millis(50)));
        }
        let v = mean_velocity(&seen);
        assert!(
            v * sign > 2.0,
            "torque {torque_nm}: mean velocity {v} turn/s"
        );
    }

    // Watchdog: stop sending.
    let hb = last_heartbeat(&s.listen(Duration::from_millis(600)));
    assert_eq!(
        (hb.axis_state, hb.errors_v06()),
        (AxisState::Idle, AxisErrorV06::WATCHDOG_TIMER_EXPIRED)
    );

    // Clear_Errors, closed loop again, then Estop.
    s.send(Message::ClearErrors { identify: false });
    s.send(Message::SetAxisState(AxisState::ClosedLoopControl));
    let hb = last_heartbeat(&s.listen(Duration::from_millis(150)));
    assert_eq!(
        (hb.axis_state, hb.axis_error),
        (AxisState::ClosedLoopControl, 0)
    );
    s.send(Message::Estop);
    let hb = last_heartbeat(&s.listen(Duration::from_millis(150)));
    assert_eq!(
        (hb.axis_state, hb.errors_v06()),
        (AxisState::Idle, AxisErrorV06::ESTOP_REQUESTED)
    );
    s.send(Message::ClearErrors { identify: false });
    let hb = last_heartbeat(&s.listen(Duration::from_millis(150)));
    assert_eq!((hb.axis_state, hb.axis_error), (AxisState::Idle, 0));

    drop(child);
    let _ = std::fs::remove_file(config);
}
