//! The MIT safe stop is confirmed by the motor's reply to the motor-mode exit (README; the
//! gateway's bring-up docs), not by any reply that happens to arrive after the exit was sent.
//! A scripted MIT motor on a socketcand server of this test (127.0.0.1) answers every
//! command with its state; in one case it also answers the exit, in the other it ignores
//! exit frames, as a motor that never received them would. Only the first may end in exit 0.

use std::io::{Read, Write};
use std::net::TcpListener;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use canjoint_gateway::config::MitHostConfig;
use canjoint_protocol::mit::{self, MitFrame, MitRanges, MitReply, ReplyId, ReplyVariant};
use canjoint_protocol::socketcand::{Message as Sc, Splitter, Timestamp};
use canjoint_system_tests::gateway::{EXIT_FAULT, Gateway};
use canjoint_system_tests::observer::unix_now_s;
use canjoint_system_tests::process::Scratch;
use canjoint_system_tests::{MIT, build_binaries};

const MOTOR: u8 = 3;
/// The scripted motor ends by itself after this.
const LIFE: Duration = Duration::from_secs(30);

fn ranges() -> MitRanges {
    let config = MitHostConfig::default();
    let preset = MitRanges::preset(&config.preset).unwrap();
    match config.torque_limit_nm {
        Some(t_nm) => preset.with_torque_max(t_nm as f32).unwrap(),
        None => preset,
    }
}

/// A one-client socketcand server with a MIT motor behind it.
struct Motor {
    port: u16,
    exits: Arc<AtomicUsize>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Motor {
    fn start(answers_exit: bool) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let (exits, stop) = (
            Arc::new(AtomicUsize::new(0)),
            Arc::new(AtomicBool::new(false)),
        );
        let (count, flag) = (exits.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            listener.set_nonblocking(true).unwrap();
            let start = Instant::now();
            // One connection after the other, as socketcand serves each client: the gateway
            // listens for another master on one before it runs on the next.
            while start.elapsed() < LIFE && !flag.load(Ordering::Relaxed) {
                match listener.accept() {
                    Ok((mut stream, _)) => {
                        stream.set_nonblocking(false).unwrap();
                        stream
                            .set_read_timeout(Some(Duration::from_millis(20)))
                            .unwrap();
                        serve(&mut stream, answers_exit, &count, &flag, start);
                    }
                    Err(_) => std::thread::sleep(Duration::from_millis(5)),
                }
            }
        });
        Motor {
            port,
            exits,
            stop,
            thread: Some(thread),
        }
    }

    fn bus(&self) -> String {
        format!("socketcand://127.0.0.1:{}/vcan0", self.port)
    }
}

impl Drop for Motor {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

fn serve(
    stream: &mut std::net::TcpStream,
    answers_exit: bool,
    exits: &AtomicUsize,
    stop: &AtomicBool,
    start: Instant,
) {
    let ranges = ranges();
    let mut splitter = Splitter::new();
    let mut buf = [0u8; 4096];
    if stream.write_all(b"< hi >").is_err() {
        return;
    }
    while !stop.load(Ordering::Relaxed) && start.elapsed() < LIFE {
        match stream.read(&mut buf) {
            Ok(0) => return,
            Ok(n) => splitter.push(&buf[..n]),
            Err(_) => continue,
        }
        while let Some(text) = splitter.next_message() {
            let Ok(Ok(message)) = text.map(|t| Sc::parse(&t)) else {
                continue;
            };
            let answer = match message {
                Sc::Open(_) | Sc::RawMode => Some(Sc::Ok.to_string()),
                Sc::Send(frame) if frame.id().raw() == u32::from(MOTOR) => {
                    let torque_nm = match mit::decode_host_frame(&frame, &ranges) {
                        Ok(MitFrame::Exit) => {
                            exits.fetch_add(1, Ordering::Relaxed);
                            if !answers_exit {
                                continue;
                            }
                            0.0
                        }
                        Ok(MitFrame::Command(command)) => command.torque_ff_nm,
                        Ok(_) => 0.0,
                        Err(_) => continue,
                    };
                    let reply = MitReply {
                        motor_id: MOTOR,
                        pos_rad: 0.0,
                        vel_rad_s: 0.0,
                        torque_nm,
                        temperature_c: None,
                        error: None,
                    };
                    let frame = mit::encode_reply(
                        &reply,
                        &ranges,
                        ReplyVariant::CubeMars,
                        ReplyId::default(),
                    )
                    .unwrap();
                    Some(Sc::Frame(frame, Timestamp::from_secs_f64(unix_now_s())).to_string())
                }
                _ => None,
            };
            if let Some(answer) = answer {
                if stream.write_all(answer.as_bytes()).is_err() {
                    return;
                }
            }
        }
    }
}

fn run_against(motor: &Motor, label: &str) -> canjoint_system_tests::gateway::Finished {
    build_binaries();
    let scratch = Scratch::new(label);
    // A tiny step: the scripted motor does not move, and a tiny reference stays within the
    // following-error bounds.
    let args = ["step", "--velocity", "0.001", "--duration", "0.3"];
    let run =
        Gateway::new(&motor.bus(), MIT, MOTOR, &args, &scratch, label).run(Duration::from_secs(20));
    eprintln!(
        "{label}: exit {}, {} exit frames received: {}",
        run.code,
        motor.exits.load(Ordering::Relaxed),
        run.reason()
    );
    run
}

#[test]
fn a_mit_motor_that_answers_the_exit_confirms_the_stop() {
    let motor = Motor::start(true);
    let run = run_against(&motor, "mit-answers-exit");
    run.assert_exit(0);
    assert_eq!(
        motor.exits.load(Ordering::Relaxed),
        2,
        "the exit goes out twice"
    );
}

#[test]
fn a_mit_motor_that_ignores_the_exit_leaves_the_stop_unconfirmed() {
    let motor = Motor::start(false);
    let run = run_against(&motor, "mit-ignores-exit");
    run.assert_exit(EXIT_FAULT);
    assert!(
        run.reason().contains("not confirmed"),
        "the reason should be the unconfirmed stop: {:?}",
        run.reason()
    );
}
