//! What a client's last frames become when it closes, with and without the reset-on-close
//! quirk (the socketcand daemon's behaviour): a client that closes straight after writing
//! can lose them under the quirk; a client that shuts down its write side and reads until
//! the server closes never does.

use std::collections::BTreeSet;
use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr};
use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant};

use canjoint_protocol::odrive::Profile;
use canjoint_protocol::socketcand::Message;
use canjoint_protocol::{CanId, Frame};
use canjoint_sim::attach::Quirk;

mod common;
use common::{Client, READ_LIMIT, start_with};

/// Trials per kind of client.
const TRIALS: u8 = 20;
/// Identifier of the test frames (no node uses it).
const TEST_ID: u16 = 0x7F0;
const CLOSER: u8 = 1;
const DRAINER: u8 = 2;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Close {
    /// Write the frame and close at once, with bus frames still unread.
    Abrupt,
    /// Write the frame, shut down the write side, read until the server closes, close.
    Drain,
}

/// One client's life: raw mode, its first bus frame, a little more unread traffic, then its
/// frame `[kind, trial]` and the close.
fn one_client(addr: SocketAddr, close: Close, trial: u8) {
    let mut client = Client::handshake_to(addr);
    let mut seen = Vec::new();
    let mut buf = [0u8; 4096];
    while !String::from_utf8_lossy(&seen).contains("< frame ") {
        let n = client.stream.read(&mut buf).expect("the first bus frame");
        assert!(n > 0, "server closed");
        seen.extend_from_slice(&buf[..n]);
    }
    thread::sleep(Duration::from_millis(5));
    let kind = if close == Close::Abrupt {
        CLOSER
    } else {
        DRAINER
    };
    let frame = Frame::data(CanId::standard(TEST_ID).unwrap(), &[kind, trial]).unwrap();
    client
        .stream
        .write_all(Message::Send(frame).to_string().as_bytes())
        .unwrap();
    if close == Close::Drain {
        client.stream.shutdown(Shutdown::Write).unwrap();
        let end = Instant::now() + READ_LIMIT;
        loop {
            assert!(
                Instant::now() < end,
                "the server did not close after our FIN"
            );
            match client.stream.read(&mut buf) {
                Ok(0) => break,
                Ok(_) => {}
                Err(err) => panic!("draining: {err}"),
            }
        }
    }
}

/// Runs [`TRIALS`] abrupt and [`TRIALS`] draining clients (two at a time) while an observer
/// listens; the trials whose frame the observer heard, per kind.
fn run_trials(quirk: Option<Quirk>) -> (BTreeSet<u8>, BTreeSet<u8>) {
    let server = start_with(Profile::Fw06, &[0], quirk);
    let mut observer = Client::handshake(&server);
    assert!(!observer.collect(Duration::from_millis(60)).0.is_empty());
    let (done_tx, done_rx) = mpsc::channel();
    let workers: Vec<_> = [Close::Abrupt, Close::Drain]
        .into_iter()
        .map(|close| {
            let (addr, done) = (server.addr, done_tx.clone());
            thread::spawn(move || {
                for trial in 0..TRIALS {
                    one_client(addr, close, trial);
                }
                let _ = done.send(());
            })
        })
        .collect();
    drop(done_tx);
    let (mut closers, mut drainers) = (BTreeSet::new(), BTreeSet::new());
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut finished_at = None;
    loop {
        for frame in observer.collect(Duration::from_millis(20)).0 {
            if frame.id() == CanId::standard(TEST_ID).unwrap() {
                match frame.payload() {
                    [CLOSER, trial] => closers.insert(*trial),
                    [DRAINER, trial] => drainers.insert(*trial),
                    other => panic!("unexpected test frame {other:?}"),
                };
            }
        }
        if finished_at.is_none() && done_rx.try_recv() == Err(mpsc::TryRecvError::Disconnected) {
            finished_at = Some(Instant::now());
        }
        // Frames still in flight when the last client finished have 200 ms to arrive.
        if finished_at.is_some_and(|t| t.elapsed() > Duration::from_millis(200)) {
            break;
        }
        assert!(Instant::now() < deadline, "trials did not finish");
    }
    for worker in workers {
        worker.join().expect("a trial failed");
    }
    (closers, drainers)
}

#[test]
fn with_the_quirk_an_abrupt_close_can_lose_the_last_frame_and_draining_never_does() {
    let (closers, drainers) = run_trials(Some(Quirk::ResetOnClose));
    eprintln!(
        "reset-on-close: {}/{TRIALS} abrupt closers heard, {}/{TRIALS} drainers heard",
        closers.len(),
        drainers.len()
    );
    assert_eq!(
        drainers.len(),
        usize::from(TRIALS),
        "a draining client never loses: {drainers:?}"
    );
    assert!(
        closers.len() < usize::from(TRIALS),
        "an abrupt close loses its last frame at least sometimes"
    );
}

#[test]
fn without_the_quirk_no_last_frame_is_lost() {
    let (closers, drainers) = run_trials(None);
    assert_eq!(drainers.len(), usize::from(TRIALS), "{drainers:?}");
    assert_eq!(closers.len(), usize::from(TRIALS), "{closers:?}");
}
