//! Which ODrive firmware a drive runs: fw 0.6 answers `Get_Version` (0x00), fw 0.5 has no
//! such message and never answers. Sans-IO: the requests out, received frames in, the
//! finding at the end.
//!
//! The request goes out as a remote frame where the bus carries them and as an empty data
//! frame otherwise (socketcand), which fw 0.6 takes for `Get_Version` too. A version reply
//! says fw 0.6; [`SILENT_HEARTBEATS`] heartbeats after the request, and [`SILENT_MIN_S`],
//! without one say fw 0.5 (the drive was listening, and did not answer). The request is
//! repeated after each of those heartbeats, so that one lost frame does not make a fw 0.6
//! drive look like fw 0.5. With remote frames, a drive that answered
//! is then asked for its serial number (`Address`, 0x06). Never before: under fw 0.5, 0x06 is
//! `Set_Axis_Node_ID`, which a drive may act on with whatever the frame carries.
//!
//! ```
//! use canjoint_gateway::session::FirmwareDetection;
//! use canjoint_protocol::odrive::{self, AxisState, Heartbeat, Message, Profile};
//!
//! let mut detection = FirmwareDetection::new(4);
//! let request = detection.request(false, 0.0).unwrap();
//! assert_eq!((request.id().raw(), request.dlc()), (4 << 5, 0)); // Get_Version, empty
//! let heartbeat = Message::Heartbeat(Heartbeat::new(AxisState::Idle));
//! for k in 1..=3 {
//!     // At fw 0.5's default 10 Hz.
//!     detection.on_frame(&odrive::encode(Profile::Fw05, 4, &heartbeat).unwrap(), 0.1 * k as f64);
//! }
//! let found = detection.outcome().unwrap();
//! assert_eq!((found.profile(), found.firmware.as_str()), (Profile::Fw05, "0.5"));
//! ```

use canjoint_protocol::odrive::{self, Body, CmdId, Message, Profile, Version};
use canjoint_protocol::{DriveProtocol, Frame, ProtocolError};
use serde::Serialize;

/// Heartbeats after the request without a version reply that make a drive fw 0.5.
pub const SILENT_HEARTBEATS: u32 = 3;

/// …and at least this long since the request, s: a fw 0.6 drive with a fast heartbeat
/// (20 ms) on a busy host can take longer than three of its heartbeats to answer, while the
/// three of a fw 0.5 drive at its default 10 Hz span at least 0.2 s after any request.
pub const SILENT_MIN_S: f64 = 0.15;

/// What a drive turned out to be.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct DetectedDrive {
    /// Node id.
    pub node: u8,
    /// The `--protocol` that speaks its firmware.
    pub protocol: &'static str,
    /// Its firmware: `major.minor.revision` (fw 0.6, from `Get_Version`), or `0.5`.
    pub firmware: String,
    /// Its hardware version `major.minor.variant` (fw 0.6).
    pub hardware_version: Option<String>,
    /// Its 48-bit serial number in hex (fw 0.6 over a bus with remote frames).
    pub serial_number: Option<String>,
}

impl DetectedDrive {
    /// A fw 0.5 drive: it tells nothing more about itself.
    pub fn fw05(node: u8) -> Self {
        DetectedDrive {
            node,
            protocol: DriveProtocol::Odrive(Profile::Fw05).cli_name(),
            firmware: Profile::Fw05.firmware_line().into(),
            hardware_version: None,
            serial_number: None,
        }
    }

    /// The CANSimple profile of its firmware.
    pub fn profile(&self) -> Profile {
        if self.firmware == Profile::Fw05.firmware_line() {
            Profile::Fw05
        } else {
            Profile::Fw06
        }
    }
}

/// One drive's firmware detection.
#[derive(Debug, Clone)]
pub struct FirmwareDetection {
    node_id: u8,
    requested: bool,
    rtr: bool,
    asked_serial: bool,
    want_serial: bool,
    heartbeats_after: u32,
    /// When it was first asked, and when it was last heard, s of bus time.
    asked_s: f64,
    heard_s: f64,
    repeat_due: bool,
    version: Option<Version>,
    serial_number: Option<u64>,
}

impl FirmwareDetection {
    /// A detection of `node_id`'s firmware.
    pub fn new(node_id: u8) -> Self {
        FirmwareDetection {
            node_id,
            requested: false,
            rtr: false,
            asked_serial: false,
            want_serial: true,
            heartbeats_after: 0,
            asked_s: f64::INFINITY,
            heard_s: f64::NEG_INFINITY,
            repeat_due: false,
            version: None,
            serial_number: None,
        }
    }

    /// This detection without the serial number: the firmware is all it finds out, so a
    /// fw 0.6 drive is known at its version reply.
    pub fn firmware_only(mut self) -> Self {
        self.want_serial = false;
        self
    }

    /// Heartbeats heard since the request.
    pub fn heartbeats_after(&self) -> u32 {
        self.heartbeats_after
    }

    /// The `Get_Version` request to send now, at `now_s` on the bus clock; heartbeats from
    /// here on count.
    pub fn request(&mut self, bus_carries_rtr: bool, now_s: f64) -> Result<Frame, ProtocolError> {
        self.requested = true;
        self.asked_s = now_s;
        self.rtr = bus_carries_rtr;
        self.get_version()
    }

    fn get_version(&self) -> Result<Frame, ProtocolError> {
        let (profile, node) = (Profile::Fw06, self.node_id);
        if self.rtr {
            odrive::request(profile, node, CmdId::GetVersion)
        } else {
            odrive::request_empty_data(profile, node, CmdId::GetVersion)
        }
    }

    /// The next frame to send, if one is due: `Get_Version` again after a heartbeat that came
    /// without a version reply, or, once a reply has shown fw 0.6, the serial number request
    /// (once, where the bus carries remote frames).
    pub fn follow_up(&mut self) -> Option<Result<Frame, ProtocolError>> {
        if self.version.is_none() {
            if !self.repeat_due || self.outcome().is_some() {
                return None;
            }
            self.repeat_due = false;
            return Some(self.get_version());
        }
        if !self.rtr || !self.want_serial || self.asked_serial {
            return None;
        }
        self.asked_serial = true;
        self.heartbeats_after = 0;
        Some(odrive::request(Profile::Fw06, self.node_id, CmdId::Address))
    }

    /// Takes one frame, received at `rx_s` on the bus clock.
    pub fn on_frame(&mut self, frame: &Frame, rx_s: f64) {
        let Some(raw) = frame.id().as_standard() else {
            return;
        };
        if (raw >> 5) as u8 != self.node_id || frame.is_remote() {
            return;
        }
        self.heard_s = self.heard_s.max(rx_s);
        let cmd = CmdId::from_u8((raw & 0x1F) as u8);
        if cmd == Some(CmdId::Heartbeat) {
            self.heartbeats_after += u32::from(self.requested);
            self.repeat_due = self.requested && self.version.is_none();
            return;
        }
        // Only fw 0.6 sends data under 0x00 and 0x06: decode as fw 0.6.
        let Ok(decoded) = odrive::decode(Profile::Fw06, frame) else {
            return;
        };
        match decoded.body {
            Body::Message(Message::Version(version)) => self.version = Some(version),
            Body::Message(Message::Address { serial_number, .. }) => {
                self.serial_number = Some(serial_number);
            }
            _ => {}
        }
    }

    /// The finding, once the drive answered, or let [`SILENT_HEARTBEATS`] heartbeats and
    /// [`SILENT_MIN_S`] pass without an answer (fw 0.5).
    pub fn outcome(&self) -> Option<DetectedDrive> {
        let waited = self.heartbeats_after >= SILENT_HEARTBEATS;
        let Some(v) = &self.version else {
            let silent = waited && self.heard_s - self.asked_s >= SILENT_MIN_S;
            return silent.then(|| DetectedDrive::fw05(self.node_id));
        };
        let serial_due = self.rtr && self.want_serial && self.serial_number.is_none();
        if serial_due && !(self.asked_serial && waited) {
            return None;
        }
        Some(DetectedDrive {
            node: self.node_id,
            protocol: DriveProtocol::Odrive(Profile::Fw06).cli_name(),
            firmware: v.firmware(),
            hardware_version: Some(v.hardware()),
            serial_number: self.serial_number.map(|s| format!("{s:012X}")),
        })
    }
}

/// The node whose heartbeat (CANSimple 0x01, 8 bytes, either firmware) `frame` is, if it is one.
pub fn heartbeat_node(frame: &Frame) -> Option<u8> {
    let raw = frame.id().as_standard()?;
    let is_heartbeat = raw & 0x1F == CmdId::Heartbeat as u16 && !frame.is_remote();
    (is_heartbeat && frame.dlc() == 8).then_some((raw >> 5) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;
    use canjoint_protocol::odrive::{AxisState, Heartbeat};

    fn version() -> Version {
        Version::released([0, 6, 11], [4, 4, 58])
    }

    fn heartbeat(node: u8) -> Frame {
        let hb = Message::Heartbeat(Heartbeat::new(AxisState::Idle));
        odrive::encode(Profile::Fw06, node, &hb).unwrap()
    }

    #[test]
    fn a_version_reply_is_fw_0_6_with_its_serial_where_asked() {
        let mut d = FirmwareDetection::new(2);
        assert!(d.request(true, 0.0).unwrap().is_remote());
        assert!(
            d.follow_up().is_none(),
            "no Address request before fw 0.6 is known"
        );
        let reply = odrive::encode(Profile::Fw06, 2, &Message::Version(version())).unwrap();
        d.on_frame(&reply, 1.0);
        assert!(d.outcome().is_none(), "the serial is still to come");
        let address = d.follow_up().unwrap().unwrap();
        assert_eq!(
            (address.id().raw(), address.is_remote()),
            (2 << 5 | 0x06, true)
        );
        assert!(d.follow_up().is_none(), "asked once");
        let address = Message::Address {
            node_id: 2,
            serial_number: 0x3861_3435_3137,
        };
        d.on_frame(&odrive::encode(Profile::Fw06, 2, &address).unwrap(), 1.0);
        let found = d.outcome().unwrap();
        assert_eq!(found.protocol, "odrive-0.6");
        assert_eq!(found.firmware, "0.6.11");
        assert_eq!(found.hardware_version.as_deref(), Some("4.4.58"));
        assert_eq!(found.serial_number.as_deref(), Some("386134353137"));
        assert_eq!(found.profile(), Profile::Fw06);
    }

    #[test]
    fn heartbeats_before_the_request_or_from_others_do_not_make_fw_0_5() {
        let mut d = FirmwareDetection::new(2);
        for _ in 0..5 {
            d.on_frame(&heartbeat(2), 1.0);
        }
        d.request(false, 0.0).unwrap();
        for _ in 0..5 {
            d.on_frame(&heartbeat(3), 1.0);
        }
        assert!(d.follow_up().is_none(), "no heartbeat of its own yet");
        for _ in 1..SILENT_HEARTBEATS {
            d.on_frame(&heartbeat(2), 1.0);
            let again = d.follow_up().expect("asked again").unwrap();
            assert_eq!((again.id().raw(), again.dlc()), (2 << 5, 0), "Get_Version");
            assert!(d.follow_up().is_none(), "once per heartbeat");
        }
        assert!(d.outcome().is_none());
        d.on_frame(&heartbeat(2), 1.0);
        assert_eq!(d.outcome().unwrap().firmware, "0.5");
        assert!(
            d.follow_up().is_none(),
            "never an Address request to fw 0.5"
        );
    }

    #[test]
    fn firmware_only_is_done_at_the_version_reply() {
        let mut d = FirmwareDetection::new(2).firmware_only();
        d.request(true, 0.0).unwrap();
        d.on_frame(
            &odrive::encode(Profile::Fw06, 2, &Message::Version(version())).unwrap(),
            1.0,
        );
        assert!(d.follow_up().is_none(), "no serial asked");
        assert_eq!(d.outcome().unwrap().serial_number, None);
    }

    #[test]
    fn a_lost_request_is_made_good_by_the_next_one() {
        let mut d = FirmwareDetection::new(2);
        d.request(true, 0.0).unwrap(); // lost
        d.on_frame(&heartbeat(2), 1.0);
        assert!(d.follow_up().unwrap().unwrap().is_remote());
        d.on_frame(
            &odrive::encode(Profile::Fw06, 2, &Message::Version(version())).unwrap(),
            1.0,
        );
        d.on_frame(&heartbeat(2), 1.0);
        d.on_frame(&heartbeat(2), 1.0);
        let address = d.follow_up().unwrap().unwrap();
        assert_eq!(
            address.id().raw() & 0x1F,
            0x06,
            "now the serial, not fw 0.5"
        );
    }

    #[test]
    fn a_fw_0_6_drive_that_keeps_its_serial_is_reported_without_it() {
        let mut d = FirmwareDetection::new(2);
        d.request(true, 0.0).unwrap();
        d.on_frame(
            &odrive::encode(Profile::Fw06, 2, &Message::Version(version())).unwrap(),
            1.0,
        );
        d.follow_up().unwrap().unwrap();
        for _ in 0..SILENT_HEARTBEATS {
            assert!(d.outcome().is_none());
            d.on_frame(&heartbeat(2), 1.0);
        }
        let found = d.outcome().unwrap();
        assert_eq!(
            (found.firmware.as_str(), found.serial_number),
            ("0.6.11", None)
        );
    }

    #[test]
    fn a_fast_heartbeat_does_not_outrun_a_slow_answer() {
        // A fw 0.6 drive at a 20 ms heartbeat on a busy host: three heartbeats come before
        // its answer, which is not taken for silence.
        let mut d = FirmwareDetection::new(2).firmware_only();
        d.request(true, 10.0).unwrap();
        for k in 1..=SILENT_HEARTBEATS {
            d.on_frame(&heartbeat(2), 10.0 + 0.02 * f64::from(k));
            assert!(d.follow_up().is_some(), "asked again");
        }
        assert!(d.outcome().is_none(), "0.06 s is not silence");
        d.on_frame(
            &odrive::encode(Profile::Fw06, 2, &Message::Version(version())).unwrap(),
            10.1,
        );
        assert_eq!(d.outcome().unwrap().profile(), Profile::Fw06);
        // A drive that stays silent that long is fw 0.5.
        let mut d = FirmwareDetection::new(2).firmware_only();
        d.request(true, 10.0).unwrap();
        for k in 1..=20 {
            d.on_frame(&heartbeat(2), 10.0 + 0.02 * f64::from(k));
        }
        assert_eq!(d.outcome().unwrap().profile(), Profile::Fw05);
    }

    #[test]
    fn heartbeats_name_their_node() {
        assert_eq!(heartbeat_node(&heartbeat(9)), Some(9));
        let estop = odrive::encode(Profile::Fw06, 9, &Message::Estop).unwrap();
        assert_eq!(heartbeat_node(&estop), None);
    }
}
