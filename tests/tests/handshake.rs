//! A socketcand server on 127.0.0.1 that drips its greeting one byte per second: the real
//! `gateway` gives up within a bounded time with a bus error (exit 3), and SIGINT during the
//! handshake ends it with exit 130 at once. Without those bounds a stalled server would hold
//! the gateway (and its user) forever.

use std::io::Write;
use std::net::{TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use canjoint_system_tests::gateway::{EXIT_BUS, EXIT_INTERRUPTED, Gateway};
use canjoint_system_tests::process::Scratch;
use canjoint_system_tests::{ODRIVE, build_binaries};

/// The handshake must be given up within this (the brief's bound; the gateway's own
/// timeout is shorter).
const GIVE_UP_WITHIN: Duration = Duration::from_secs(4);
/// SIGINT during the handshake must end the gateway within this.
const INTERRUPT_WITHIN: Duration = Duration::from_millis(500);
/// The server drips one byte this often.
const DRIP: Duration = Duration::from_secs(1);
/// The server ends by itself after this, whatever happens.
const SERVER_LIFE: Duration = Duration::from_secs(30);

/// A server that accepts connections and writes `< hi >` to each one byte per [`DRIP`].
struct Drip {
    port: u16,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<usize>>,
}

impl Drip {
    fn start() -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind 127.0.0.1:0");
        listener.set_nonblocking(true).expect("non-blocking");
        let port = listener.local_addr().unwrap().port();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let start = Instant::now();
            // Each client gets the greeting from its first byte on: (stream, bytes sent, next).
            let mut clients: Vec<(TcpStream, usize, Instant)> = Vec::new();
            let mut accepted = 0;
            let greeting = b"< hi >";
            while !flag.load(Ordering::Relaxed) && start.elapsed() < SERVER_LIFE {
                if let Ok((stream, _)) = listener.accept() {
                    accepted += 1;
                    clients.push((stream, 0, Instant::now()));
                }
                for (stream, sent, next) in &mut clients {
                    if *sent < greeting.len() && Instant::now() >= *next {
                        let _ = stream.write_all(&greeting[*sent..=*sent]);
                        *sent += 1;
                        *next += DRIP;
                    }
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            accepted
        });
        Drip {
            port,
            stop,
            thread: Some(thread),
        }
    }

    fn bus(&self) -> String {
        format!("socketcand://127.0.0.1:{}/vcan0", self.port)
    }

    /// Stops the server; returns how many connections it accepted.
    fn stop(mut self) -> usize {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().unwrap().join().expect("drip server")
    }
}

impl Drop for Drip {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

fn step(bus: &str, scratch: &Scratch, label: &str) -> Gateway {
    Gateway::new(
        bus,
        ODRIVE,
        3,
        &["step", "--velocity", "0.1", "--duration", "1"],
        scratch,
        label,
    )
}

#[test]
fn a_dripping_greeting_is_given_up_in_bounded_time_with_a_bus_error() {
    build_binaries();
    let scratch = Scratch::new("drip");
    let server = Drip::start();
    let run = step(&server.bus(), &scratch, "drip").run(Duration::from_secs(20));
    let accepted = server.stop();
    eprintln!(
        "drip: exit {} after {:?}: {}",
        run.code,
        run.run_time,
        run.reason()
    );
    assert!(accepted >= 1, "the gateway never connected");
    run.assert_exit(EXIT_BUS);
    assert!(
        run.run_time <= GIVE_UP_WITHIN,
        "the gateway waited {:?} for the greeting",
        run.run_time
    );
    assert!(
        run.reason().contains("socketcand://127.0.0.1:"),
        "the reason should name the server: {:?}",
        run.reason()
    );
}

#[test]
fn sigint_during_the_handshake_exits_130_at_once() {
    build_binaries();
    let scratch = Scratch::new("drip-sigint");
    let server = Drip::start();
    let running = step(&server.bus(), &scratch, "drip-sigint").spawn();
    // Well into the handshake (connected, a byte or two of the greeting in), before its
    // timeout.
    std::thread::sleep(Duration::from_millis(1500));
    running.interrupt();
    let run = running.wait(Duration::from_secs(10));
    let accepted = server.stop();
    eprintln!(
        "drip + SIGINT: exit {} {:?} after the signal",
        run.code, run.waited
    );
    assert!(accepted >= 1, "the gateway never connected");
    run.assert_exit(EXIT_INTERRUPTED);
    assert!(
        run.waited <= INTERRUPT_WITHIN,
        "the gateway took {:?} to end after SIGINT",
        run.waited
    );
}

/// A server that answers the connection with `greeting`, reads for a while, then closes.
fn one_answer(greeting: Vec<u8>) -> (u16, JoinHandle<()>) {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind 127.0.0.1:0");
    let port = listener.local_addr().unwrap().port();
    let thread = std::thread::spawn(move || {
        let Ok((mut stream, _)) = listener.accept() else {
            return;
        };
        let _ = stream.write_all(&greeting);
        let _ = stream.set_read_timeout(Some(Duration::from_secs(3)));
        let mut sink = [0u8; 256];
        let _ = std::io::Read::read(&mut stream, &mut sink);
        // Answer the `< open >` with yet another greeting.
        let _ = stream.write_all(&greeting);
        let _ = std::io::Read::read(&mut stream, &mut sink);
    });
    (port, thread)
}

#[test]
fn a_server_that_answers_garbage_is_a_bus_error() {
    build_binaries();
    let scratch = Scratch::new("garbage-greeting");
    let cases: [(&str, Vec<u8>); 4] = [
        ("garbage", b"HTTP/1.1 400 Bad Request\r\n\r\n".to_vec()),
        ("nul", b"< hi \0\0\0 >".to_vec()),
        ("long", [b"< ".as_slice(), &[b'x'; 4096]].concat()),
        ("hi-twice", b"< hi >".to_vec()),
    ];
    for (label, greeting) in cases {
        let (port, server) = one_answer(greeting);
        let bus = format!("socketcand://127.0.0.1:{port}/vcan0");
        let run = step(&bus, &scratch, label).run(Duration::from_secs(20));
        server.join().expect("the server thread");
        eprintln!("{label}: exit {}: {}", run.code, run.reason());
        run.assert_exit(EXIT_BUS);
        assert!(
            run.reason().contains("handshake") || run.reason().contains("socketcand"),
            "{label}: the reason should say the handshake failed: {:?}",
            run.reason()
        );
    }
}
