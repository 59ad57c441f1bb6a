//! Which drive protocol a bus speaks: the one definition every binary, session, emulated node
//! and test uses. [`DriveProtocol`] is a protocol for certain (`odrive-0.6`, `odrive-0.5` or
//! its alias `odrive-v3`, `mit`, `damiao`, `moteus`, `robstride`, `cybergear`);
//! [`ProtocolChoice`] is what `--protocol` may also say:
//! `odrive`, an ODrive whose firmware is found out by asking it.

use std::fmt;
use std::str::FromStr;

use crate::error::ProtocolError;
use crate::odrive::Profile;

/// A motor-driver protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum DriveProtocol {
    /// ODrive CANSimple in one of its firmware profiles (`odrive-0.6`, `odrive-0.5`).
    Odrive(Profile),
    /// MIT mode (Mini Cheetah protocol: CubeMars AK, T-Motor, MyActuator); `mit`.
    Mit,
    /// Damiao's MIT mode: MIT commands, replies of its own under the master id; `damiao`.
    Damiao,
    /// mjbots moteus: registers in multiplex subframes over CAN FD; `moteus`.
    Moteus,
    /// RobStride's private protocol (RS00–RS06, EL05), 29-bit ids; `robstride`.
    Robstride,
    /// Xiaomi CyberGear, RobStride's protocol of an earlier generation; `cybergear`.
    Cybergear,
}

impl DriveProtocol {
    /// Every protocol, in the order the command line lists them.
    pub const ALL: [DriveProtocol; 7] = [
        DriveProtocol::Odrive(Profile::Fw06),
        DriveProtocol::Odrive(Profile::Fw05),
        DriveProtocol::Mit,
        DriveProtocol::Damiao,
        DriveProtocol::Moteus,
        DriveProtocol::Robstride,
        DriveProtocol::Cybergear,
    ];

    /// The command-line name: `odrive-0.6`, `odrive-0.5`, `mit`, `damiao`, `moteus`,
    /// `robstride` or `cybergear`.
    pub const fn cli_name(self) -> &'static str {
        match self {
            DriveProtocol::Odrive(profile) => profile.cli_name(),
            DriveProtocol::Mit => "mit",
            DriveProtocol::Damiao => "damiao",
            DriveProtocol::Moteus => "moteus",
            DriveProtocol::Robstride => "robstride",
            DriveProtocol::Cybergear => "cybergear",
        }
    }

    /// Whether the protocol's frames are CAN FD (moteus): such a drive needs an FD bus.
    pub const fn needs_fd(self) -> bool {
        matches!(self, DriveProtocol::Moteus)
    }

    /// Whether the protocol uses 29-bit identifiers (moteus, RobStride, CyberGear).
    pub const fn extended_ids(self) -> bool {
        matches!(
            self,
            DriveProtocol::Moteus | DriveProtocol::Robstride | DriveProtocol::Cybergear
        )
    }

    /// Whether it is MIT mode, Damiao's included.
    pub const fn is_mit_mode(self) -> bool {
        matches!(self, DriveProtocol::Mit | DriveProtocol::Damiao)
    }

    /// The drive a frame the host sends is addressed to: the node id of an ODrive frame
    /// (identifier bits 10..5), the motor id of an MIT command (its identifier), the
    /// destination of a moteus frame (bits 0..6) or a RobStride / CyberGear one (bits 0..7).
    /// `None` for an identifier of the wrong width, or outside the protocol's node range.
    pub fn addressee(self, frame: &crate::Frame) -> Option<u8> {
        let id = frame.id();
        match self {
            DriveProtocol::Odrive(_) => u8::try_from(id.as_standard()? >> 5).ok(),
            DriveProtocol::Mit | DriveProtocol::Damiao => u8::try_from(id.as_standard()?).ok(),
            DriveProtocol::Moteus => Some((id.raw() & 0x7F) as u8),
            DriveProtocol::Robstride | DriveProtocol::Cybergear => {
                id.is_extended().then_some((id.raw() & 0xFF) as u8)
            }
        }
    }

    /// The ODrive profile, `None` for MIT mode.
    pub const fn odrive_profile(self) -> Option<Profile> {
        match self {
            DriveProtocol::Odrive(profile) => Some(profile),
            _ => None,
        }
    }
}

impl Default for DriveProtocol {
    /// ODrive fw 0.6, the command line's default.
    fn default() -> Self {
        DriveProtocol::Odrive(Profile::Fw06)
    }
}

impl fmt::Display for DriveProtocol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.cli_name())
    }
}

impl FromStr for DriveProtocol {
    type Err = ProtocolError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if let Some(profile) = Profile::from_cli_name(s) {
            return Ok(DriveProtocol::Odrive(profile));
        }
        DriveProtocol::ALL
            .into_iter()
            .find(|p| p.cli_name() == s)
            .ok_or_else(|| ProtocolError::UnknownName {
                kind: "protocol",
                value: s.to_owned(),
                expected: "odrive-0.6, odrive-0.5 (alias odrive-v3), mit, damiao, moteus, robstride, cybergear"
                    .to_owned(),
            })
    }
}

/// What `--protocol` (or a configuration's `protocol`) asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ProtocolChoice {
    /// `odrive`: an ODrive, its firmware to be found out from the drive itself.
    DetectOdrive,
    /// A protocol named in full; for an ODrive still checked against the drive.
    Known(DriveProtocol),
}

impl ProtocolChoice {
    /// The name for an ODrive of either firmware.
    pub const DETECT_NAME: &'static str = "odrive";

    /// Every name `--protocol` takes: [`Self::DETECT_NAME`], each protocol's own, and fw 0.5's
    /// alias.
    pub fn names() -> Vec<&'static str> {
        let mut names = vec![Self::DETECT_NAME];
        names.extend(DriveProtocol::ALL.iter().map(|p| p.cli_name()));
        names.push(Profile::FW05_ALIAS);
        names
    }

    /// The protocol to assume where there is no drive to ask (encoding and decoding frames,
    /// emulating a drive): fw 0.6 for `odrive`.
    pub const fn assumed(self) -> DriveProtocol {
        match self {
            ProtocolChoice::DetectOdrive => DriveProtocol::Odrive(Profile::Fw06),
            ProtocolChoice::Known(protocol) => protocol,
        }
    }

    /// Whether the drive is an ODrive (of a known firmware or not).
    pub const fn is_odrive(self) -> bool {
        matches!(
            self,
            ProtocolChoice::DetectOdrive | ProtocolChoice::Known(DriveProtocol::Odrive(_))
        )
    }
}

impl Default for ProtocolChoice {
    /// `odrive`, the command line's default.
    fn default() -> Self {
        ProtocolChoice::DetectOdrive
    }
}

impl From<DriveProtocol> for ProtocolChoice {
    fn from(protocol: DriveProtocol) -> Self {
        ProtocolChoice::Known(protocol)
    }
}

impl fmt::Display for ProtocolChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ProtocolChoice::DetectOdrive => f.write_str(Self::DETECT_NAME),
            ProtocolChoice::Known(protocol) => protocol.fmt(f),
        }
    }
}

impl FromStr for ProtocolChoice {
    type Err = ProtocolError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == Self::DETECT_NAME {
            return Ok(ProtocolChoice::DetectOdrive);
        }
        s.parse()
            .map(ProtocolChoice::Known)
            .map_err(|_| ProtocolError::UnknownName {
                kind: "protocol",
                value: s.to_owned(),
                expected:
                    "odrive (firmware detected), odrive-0.6, odrive-0.5 (alias odrive-v3), mit, damiao"
                        .to_owned(),
            })
    }
}

#[cfg(feature = "serde")]
impl serde::Serialize for DriveProtocol {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.cli_name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_addressed_to_their_drive() {
        let odrive = DriveProtocol::Odrive(Profile::Fw06);
        let set_torque = crate::odrive::frame_id(5, crate::odrive::CmdId::SetInputTorque).unwrap();
        let frame = crate::Frame::data(set_torque, &[0; 4]).unwrap();
        assert_eq!(odrive.addressee(&frame), Some(5));
        let mit = crate::Frame::data(crate::CanId::standard(0x03).unwrap(), &[0; 8]).unwrap();
        assert_eq!(DriveProtocol::Mit.addressee(&mit), Some(3));
    }

    #[test]
    fn names_round_trip_and_unknown_names_are_named() {
        for p in DriveProtocol::ALL {
            assert_eq!(p.to_string().parse::<DriveProtocol>().unwrap(), p);
            let choice = ProtocolChoice::Known(p);
            assert_eq!(
                choice.to_string().parse::<ProtocolChoice>().unwrap(),
                choice
            );
        }
        assert_eq!(
            "odrive-v3"
                .parse::<DriveProtocol>()
                .unwrap()
                .odrive_profile(),
            Some(Profile::Fw05)
        );
        let err = "can".parse::<DriveProtocol>().unwrap_err().to_string();
        assert!(err.contains("'can'") && err.contains("odrive-v3"), "{err}");
    }

    #[test]
    fn odrive_alone_is_a_choice_to_detect_and_no_protocol_by_itself() {
        let choice: ProtocolChoice = "odrive".parse().unwrap();
        assert_eq!(choice, ProtocolChoice::DetectOdrive);
        assert!(choice.is_odrive() && !ProtocolChoice::Known(DriveProtocol::Mit).is_odrive());
        assert_eq!(choice.assumed(), DriveProtocol::Odrive(Profile::Fw06));
        assert!("odrive".parse::<DriveProtocol>().is_err());
        let err = "odrive-0.4"
            .parse::<ProtocolChoice>()
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("'odrive-0.4'") && err.contains("detected"),
            "{err}"
        );
    }
}
