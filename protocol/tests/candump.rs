//! candump -L lines: golden lines of every kind, and format(parse(x)) == x.

use canjoint_protocol::candump::{self, Entry, LogLine, Timestamp, frame_text, parse_frame_text};
use canjoint_protocol::{CanId, FdFlags, Frame, ProtocolError};
use proptest::prelude::*;

fn round_trip(line: &str) -> LogLine<'_> {
    let parsed = candump::parse_line(line).unwrap_or_else(|e| panic!("{line}: {e}"));
    assert_eq!(parsed.to_string(), line);
    parsed
}

#[test]
fn standard_data_frame() {
    let line = round_trip("(1436509052.249713) can0 029#0000A03F000060C0");
    assert_eq!(
        line.timestamp,
        Timestamp {
            secs: 1_436_509_052,
            micros: 249_713
        }
    );
    assert_eq!(line.interface, "can0");
    let frame = line.entry.frame().unwrap();
    assert_eq!(frame.id(), CanId::standard(0x029).unwrap());
    assert_eq!(frame.payload(), [0, 0, 0xA0, 0x3F, 0, 0, 0x60, 0xC0]);
}

#[test]
fn extended_empty_and_remote_frames() {
    let line = round_trip("(0000000001.000010) vcan0 12345678#DEADBEEF");
    assert_eq!(
        line.entry.frame().unwrap().id(),
        CanId::extended(0x1234_5678).unwrap()
    );
    assert_eq!(
        round_trip("(0000000000.000000) can1 7FF#")
            .entry
            .frame()
            .unwrap()
            .dlc(),
        0
    );
    let remote = round_trip("(1700000000.123456) can0 029#R")
        .entry
        .frame()
        .unwrap();
    assert!(remote.is_remote() && remote.dlc() == 0);
    let remote8 = round_trip("(1700000000.123456) can0 029#R8")
        .entry
        .frame()
        .unwrap();
    assert!(remote8.is_remote() && remote8.dlc() == 8);
    let zero = round_trip("(1700000000.123456) can0 029#R0");
    assert_eq!(
        zero.entry,
        Entry::RemoteExplicitZero(CanId::standard(0x029).unwrap())
    );
    assert_eq!(
        zero.entry.frame(),
        Some(Frame::remote(CanId::standard(0x029).unwrap(), 0).unwrap())
    );
    round_trip("(1700000000.123456) can0 00000029#R4");
}

#[test]
fn error_frames() {
    let line = round_trip("(1700000000.000001) can0 20000004#0000000000000000");
    assert_eq!(
        line.entry,
        Entry::Error {
            class: 0x4,
            data: [0; 8],
            len: 8
        }
    );
    assert_eq!(line.entry.frame(), None);
    let bus_off = round_trip("(1700000000.000001) can0 20000040#0000000000000000");
    assert!(matches!(bus_off.entry, Entry::Error { class: 0x40, .. }));
}

#[test]
fn lenient_input_canonical_output() {
    let line = candump::parse_line("(12.5) can0 029#00").unwrap_err();
    assert!(matches!(line, ProtocolError::BadLogLine { .. }));
    let short = candump::parse_line("(12.000500) can0 02e#0000803f").unwrap();
    assert_eq!(short.to_string(), "(0000000012.000500) can0 02E#0000803F");
}

#[test]
fn bad_lines_say_where() {
    let cases = [
        ("1436509052.249713 can0 029#00", 1),
        ("(1436509052.249713) can0 029#0", 30),
        ("(1436509052.249713) can0 029#GG", 30),
        ("(1436509052.249713) can0 0290#00", 26),
        ("(1436509052.249713) can0 800#00", 26),
        ("(1436509052.249713) can0 029##", 31),
        ("(1436509052.249713) can0 029##1G0", 32),
        ("(1436509052.249713) can0 029##10", 32),
        ("(1436509052.249713) can0 029#R9", 31),
        ("(1436509052.249713) can0 029#001122334455667788", 46),
        ("(1436509052.249713) can0", 25),
        ("(1436509052.249713)  can0 029#00", 21),
        ("(1436509052.2497) can0 029#00", 13),
    ];
    for (line, column) in cases {
        match candump::parse_line(line) {
            Err(ProtocolError::BadLogLine { column: got, .. }) => assert_eq!(got, column, "{line}"),
            other => panic!("{line}: {other:?}"),
        }
    }
}

#[test]
fn cansend_frame_text() {
    let frame = parse_frame_text("02E#0000803F").unwrap();
    assert_eq!(
        frame,
        Frame::data(CanId::standard(0x02E).unwrap(), &[0, 0, 0x80, 0x3F]).unwrap()
    );
    assert_eq!(frame_text(&frame).to_string(), "02E#0000803F");
    assert_eq!(
        frame_text(&Frame::remote(CanId::extended(0x29).unwrap(), 8).unwrap()).to_string(),
        "00000029#R8"
    );
    assert!(parse_frame_text("20000004#00").is_err());
}

fn frame() -> impl Strategy<Value = Frame> {
    let id = prop_oneof![
        (0u16..=0x7FF).prop_map(|id| CanId::standard(id).unwrap()),
        (0u32..=0x1FFF_FFFF).prop_map(|id| CanId::extended(id).unwrap()),
    ];
    (id, any::<bool>(), 0u8..=8, any::<[u8; 8]>()).prop_map(|(id, remote, dlc, bytes)| {
        if remote {
            Frame::remote(id, dlc).unwrap()
        } else {
            Frame::data(id, &bytes[..usize::from(dlc)]).unwrap()
        }
    })
}

fn entry() -> impl Strategy<Value = Entry> {
    prop_oneof![
        frame().prop_map(Entry::Frame),
        (0u16..=0x7FF).prop_map(|id| Entry::RemoteExplicitZero(CanId::standard(id).unwrap())),
        (0u32..=0x1FFF_FFFF, any::<[u8; 8]>(), 0u8..=8).prop_map(|(class, data, len)| {
            let mut data = data;
            data[usize::from(len)..].fill(0);
            Entry::Error { class, data, len }
        }),
    ]
}

proptest! {
    #[test]
    fn format_parse_round_trip(
        secs in 0u64..=99_999_999_999,
        micros in 0u32..1_000_000,
        interface in "[a-z][a-z0-9_.-]{0,14}",
        entry in entry(),
    ) {
        let line = LogLine { timestamp: Timestamp { secs, micros }, interface: &interface, entry };
        let text = line.to_string();
        let parsed = candump::parse_line(&text).unwrap();
        prop_assert_eq!(parsed, line);
        prop_assert_eq!(parsed.to_string(), text);
    }
}

#[test]
fn fd_lines_round_trip() {
    // A moteus position command with a query: extended id 0x8001, BRS, 32 bytes.
    let line = round_trip(
        "(1436509052.249713) can0 00008001##101000A0C05200000C07F0000003FCDCCCC3D000000000000803F11001F01130D",
    );
    let frame = line.entry.frame().expect("a frame");
    assert_eq!(frame.id(), CanId::extended(0x8001).unwrap());
    assert_eq!(frame.fd_flags(), Some(FdFlags::BRS));
    assert_eq!(frame.dlc(), 32);
    assert_eq!(&frame.payload()[..3], [0x01, 0x00, 0x0A]);

    let empty = round_trip("(0000000001.000000) can0 123##0");
    assert_eq!(
        empty.entry,
        Entry::Frame(Frame::fd(CanId::standard(0x123).unwrap(), &[], FdFlags::empty()).unwrap())
    );
    let text = format!("(0000000001.000000) vcan0 123##3{}", "AB".repeat(64));
    let esi = round_trip(&text);
    let frame = esi.entry.frame().unwrap();
    assert_eq!(frame.fd_flags(), Some(FdFlags::BRS | FdFlags::ESI));
    assert_eq!(frame.payload(), [0xAB; 64]);
}

#[test]
fn fd_flags_digit_with_fdf_reads_and_writes_without_it() {
    let line = candump::parse_line("(0000000001.000000) can0 123##5aabb").unwrap();
    assert_eq!(line.to_string(), "(0000000001.000000) can0 123##1AABB");
}

#[test]
fn fd_errors_name_the_bad_value() {
    let flags = candump::parse_line("(0000000001.000000) can0 123##8AA").unwrap_err();
    match &flags {
        ProtocolError::BadLogField { value, column, .. } => {
            assert_eq!((value.as_str(), *column), ("8", 31));
        }
        other => panic!("{other:?}"),
    }
    assert!(flags.to_string().contains("'8'"), "{flags}");
    let length = candump::parse_line(&format!(
        "(0000000001.000000) can0 123##1{}",
        "00".repeat(9)
    ))
    .unwrap_err();
    match &length {
        ProtocolError::BadLogField { value, .. } => assert_eq!(value, "9 bytes"),
        other => panic!("{other:?}"),
    }
    assert!(length.to_string().contains("9 bytes"), "{length}");
    let long = candump::parse_line(&format!(
        "(0000000001.000000) can0 123##1{}",
        "00".repeat(65)
    ))
    .unwrap_err();
    assert!(matches!(long, ProtocolError::BadLogLine { .. }), "{long:?}");
    assert!(candump::parse_line("(0000000001.000000) can0 20000004##100").is_err());
}

#[test]
fn fd_frame_text_for_cansend() {
    let fd = parse_frame_text("00008001##1010000").unwrap();
    assert!(fd.is_fd());
    assert_eq!(frame_text(&fd).to_string(), "00008001##1010000");
    let classic = parse_frame_text("02E#0000803F").unwrap();
    assert!(!classic.is_fd());
    assert_eq!(frame_text(&classic).to_string(), "02E#0000803F");
}

fn fd_frame() -> impl Strategy<Value = Frame> {
    let id = prop_oneof![
        (0u16..=0x7FF).prop_map(|id| CanId::standard(id).unwrap()),
        (0u32..=0x1FFF_FFFF).prop_map(|id| CanId::extended(id).unwrap()),
    ];
    (
        id,
        0usize..16,
        proptest::collection::vec(any::<u8>(), 64),
        0u8..4,
    )
        .prop_map(|(id, dlc, data, flags)| {
            let len = usize::from(canjoint_protocol::fd::FD_LENGTHS[dlc]);
            Frame::fd(id, &data[..len], FdFlags::from_bits_truncate(flags)).unwrap()
        })
}

proptest! {
    #[test]
    fn every_fd_frame_round_trips(frame in fd_frame(), secs in 0u64..10_000_000_000, micros in 0u32..1_000_000) {
        let line = LogLine { timestamp: Timestamp { secs, micros }, interface: "can1", entry: Entry::Frame(frame) };
        let text = line.to_string();
        prop_assert_eq!(candump::parse_line(&text).unwrap(), line);
    }
}
