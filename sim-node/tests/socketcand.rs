//! The socketcand raw-mode server, in process on 127.0.0.1:0, against a raw TCP client:
//! handshake, frames both ways, malformed input, the connection cap.

use std::io::Read;
use std::os::fd::AsRawFd;
use std::time::{Duration, Instant};

use canjoint_protocol::odrive::{
    self, AxisErrorV06, AxisState, Body, CmdId, Message as OdriveMessage, Profile,
};
use canjoint_protocol::socketcand::Message;
use canjoint_sim::attach::socketcand::{Limits, MAX_CLIENTS};

mod common;
use common::{Client, start, start_limited, start_with};

fn heartbeat_states(profile: Profile, frames: &[canjoint_protocol::Frame]) -> Vec<AxisState> {
    frames
        .iter()
        .filter_map(|f| match odrive::decode(profile, f).ok()?.body {
            Body::Message(OdriveMessage::Heartbeat(hb)) => Some(hb.axis_state),
            _ => None,
        })
        .collect()
}

#[test]
fn handshake_then_frames_flow_both_ways() {
    let server = start(Profile::Fw06);
    let mut client = Client::handshake(&server);
    let (frames, others) = client.collect(Duration::from_millis(300));
    assert!(others.is_empty(), "{others:?}");
    assert!(frames.len() > 200, "cyclic stream: {}", frames.len());
    assert!(frames.iter().all(|f| !f.is_remote()));
    assert!(
        heartbeat_states(Profile::Fw06, &frames)
            .iter()
            .all(|s| *s == AxisState::Idle)
    );
    let request = OdriveMessage::SetAxisState(AxisState::ClosedLoopControl);
    client.send_frame(odrive::encode(Profile::Fw06, 0, &request).unwrap());
    client.collect(Duration::from_millis(120));
    let (frames, _) = client.collect(Duration::from_millis(250));
    let states = heartbeat_states(Profile::Fw06, &frames);
    assert!(
        !states.is_empty() && states.iter().all(|s| *s == AxisState::ClosedLoopControl),
        "{states:?}"
    );
}

#[test]
fn a_second_client_hears_the_first() {
    let server = start(Profile::Fw06);
    let mut a = Client::handshake(&server);
    let mut b = Client::handshake(&server);
    // Both in raw mode (each has heard the nodes) before one sends: a client hears only what
    // is on the bus after its raw mode has started.
    assert!(!a.collect(Duration::from_millis(60)).0.is_empty());
    assert!(!b.collect(Duration::from_millis(60)).0.is_empty());
    let estop = odrive::encode(Profile::Fw06, 0, &OdriveMessage::Estop).unwrap();
    a.send_frame(estop);
    // Generous bound: a loaded CI machine may delay the forwarded frame behind the cyclic stream.
    let deadline = std::time::Instant::now() + Duration::from_secs(3);
    let mut heard = false;
    while !heard && std::time::Instant::now() < deadline {
        heard = b.collect(Duration::from_millis(50)).0.contains(&estop);
    }
    assert!(heard, "the second client hears the first one's frame");
    let (frames_a, _) = a.collect(Duration::from_millis(50));
    assert!(!frames_a.contains(&estop), "a client does not hear itself");
    assert_eq!(server.stats.connections(), 2);
}

#[test]
fn fw05_empty_data_request_is_answered() {
    let server = start(Profile::Fw05);
    let mut client = Client::handshake(&server);
    client.collect(Duration::from_millis(50));
    client.send_frame(odrive::request_empty_data(Profile::Fw05, 0, CmdId::GetError).unwrap());
    let (frames, _) = client.collect(Duration::from_millis(150));
    let id = odrive::frame_id(0, CmdId::GetError).unwrap();
    assert!(
        frames
            .iter()
            .any(|f| f.id() == id && f.payload().len() == 8)
    );
}

#[test]
fn echo_and_malformed_messages() {
    let server = start(Profile::Fw06);
    let mut client = Client::connect(&server);
    assert_eq!(client.recv_raw(), "< hi >");
    client.send("< echo >");
    assert_eq!(client.next(), Message::Echo);
    client.send("< send 001 1 1 >");
    assert!(
        matches!(client.next(), Message::Error(_)),
        "send before open is answered, like the daemon's unknown command"
    );
    client.send("< open can0 >< rawmode >");
    assert_eq!(client.next(), Message::Ok);
    assert_eq!(client.next(), Message::Ok);
    for bad in [
        "< send 001 2 1 >",
        "< send 001 R >",
        "garbage",
        "< frobnicate >",
        "< open again >",
    ] {
        client.send(bad);
    }
    client.send("< echo >");
    let others = client.until_echo();
    assert!(others.is_empty(), "no reply after open: {others:?}");
    assert_eq!(server.stats.malformed(), 6);
}

#[test]
fn a_malformed_send_is_dropped_and_counted_and_the_connection_keeps_working() {
    let server = start(Profile::Fw06);
    let mut a = Client::handshake(&server);
    let mut b = Client::handshake(&server);
    assert!(!b.collect(Duration::from_millis(60)).0.is_empty());
    a.send("< send 12g 1 ff >");
    a.send("< echo >");
    assert!(a.until_echo().is_empty(), "no error reply");
    assert_eq!(server.stats.malformed(), 1);

    // The connection still carries frames both ways.
    let estop = odrive::encode(Profile::Fw06, 0, &OdriveMessage::Estop).unwrap();
    a.send_frame(estop);
    let deadline = Instant::now() + Duration::from_secs(3);
    let mut heard = false;
    while !heard && Instant::now() < deadline {
        heard = b.collect(Duration::from_millis(50)).0.contains(&estop);
    }
    assert!(
        heard,
        "the valid frame after the malformed one reaches the other client"
    );
    let (frames, others) = a.collect(Duration::from_millis(300));
    assert!(others.is_empty(), "{others:?}");
    let estopped = frames.iter().any(|f| {
        matches!(
            odrive::decode(Profile::Fw06, f).map(|d| d.body),
            Ok(Body::Message(OdriveMessage::Heartbeat(hb)))
                if hb.errors_v06().contains(AxisErrorV06::ESTOP_REQUESTED)
        )
    });
    assert!(estopped, "the node took the Estop");
    assert_eq!(server.stats.malformed(), 1);
}

#[test]
fn connections_beyond_the_cap_are_refused() {
    let server = start(Profile::Fw06);
    let mut open: Vec<Client> = (0..MAX_CLIENTS).map(|_| Client::connect(&server)).collect();
    for client in &mut open {
        assert_eq!(client.recv_raw(), "< hi >");
    }
    let mut extra = Client::connect(&server);
    let mut buf = [0u8; 64];
    // Closed without a greeting (a reset is as good as an end of file here).
    let n = extra.stream.read(&mut buf).unwrap_or(0);
    assert_eq!(n, 0, "no greeting beyond the cap");
    assert_eq!(server.stats.refused(), 1);
    drop(open.pop());
    let deadline = Instant::now() + Duration::from_secs(2);
    while server.stats.open() >= MAX_CLIENTS && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut again = Client::connect(&server);
    assert_eq!(again.recv_raw(), "< hi >", "a place was given back");
}

#[test]
fn a_client_that_stops_reading_loses_whole_frames_and_the_others_nothing() {
    let server = start_with(Profile::Fw06, &[0, 1, 2, 3], None);
    let mut stalled = Client::handshake(&server);
    let size: libc::c_int = 4096;
    // SAFETY: a valid socket descriptor and a c_int option value of the size given.
    let rc = unsafe {
        libc::setsockopt(
            stalled.stream.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            (&size as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    assert_eq!(rc, 0);
    let mut reader = Client::handshake(&server);
    let deadline = Instant::now() + Duration::from_secs(10);
    while server.stats.dropped_full() == 0 {
        assert!(
            Instant::now() < deadline,
            "no frame dropped for the stalled client"
        );
        reader.collect(Duration::from_millis(50));
    }
    // The reader still gets the whole stream: four nodes, about 2 frames per ms each.
    let (frames, others) = reader.collect(Duration::from_millis(200));
    assert!(others.is_empty(), "{others:?}");
    assert!(
        frames.len() > 800,
        "reader: {} frames in 200 ms",
        frames.len()
    );
    // The stalled client's stream holds whole messages only.
    stalled
        .stream
        .set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let (end, mut buf, mut messages) =
        (Instant::now() + Duration::from_millis(300), [0u8; 8192], 0);
    while Instant::now() < end {
        let n = match stalled.stream.read(&mut buf) {
            Ok(n) => n,
            // A tiny receive window makes TCP send in dribs and drabs.
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => continue,
            Err(e) => panic!("{e}"),
        };
        assert!(n > 0, "server closed");
        stalled.splitter.push(&buf[..n]);
        while let Some(text) = stalled.splitter.next_message() {
            let text = text.expect("a whole message");
            assert!(
                matches!(Message::parse(&text), Ok(Message::Frame(..))),
                "{text}"
            );
            messages += 1;
        }
    }
    assert!(messages > 50, "{messages} messages");
}

#[test]
fn a_connection_that_never_finishes_the_handshake_is_closed() {
    let limits = Limits {
        handshake: Duration::from_millis(200),
        ..Limits::default()
    };
    let server = start_limited(Profile::Fw06, &[0], None, limits);
    let mut idle = Client::connect(&server);
    assert_eq!(idle.recv_raw(), "< hi >");
    idle.send("< open vcan0 >");
    assert_eq!(idle.recv_raw(), "< ok >");
    let start = Instant::now();
    let mut buf = [0u8; 64];
    assert_eq!(
        idle.stream.read(&mut buf).unwrap_or(0),
        0,
        "closed by the server"
    );
    let waited = start.elapsed();
    assert!(waited < Duration::from_secs(1), "closed after {waited:?}");
    assert_eq!(server.stats.handshake_timeouts(), 1);
    // A prompt client is not affected.
    let mut client = Client::handshake(&server);
    assert!(!client.collect(Duration::from_millis(300)).0.is_empty());
}
