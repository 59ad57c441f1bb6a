//! Which drive protocol a bus speaks: the one definition every binary, session, emulated node
//! and test uses (`--protocol odrive|odrive-v3|mit`).

use std::fmt;
use std::str::FromStr;

use crate::error::ProtocolError;
use crate::odrive::Profile;

/// A motor-driver protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum DriveProtocol {
    /// ODrive CANSimple in one of its firmware profiles (`odrive` = fw 0.6, `odrive-v3` = fw 0.5).
    Odrive(Profile),
    /// MIT mode (Mini Cheetah protocol: CubeMars AK, T-Motor, Damiao, MyActuator); `mit`.
    Mit,
}

impl DriveProtocol {
    /// Every protocol, in the order the command line lists them.
    pub const ALL: [DriveProtocol; 3] = [
        DriveProtocol::Odrive(Profile::Odrive),
        DriveProtocol::Odrive(Profile::OdriveV3),
        DriveProtocol::Mit,
    ];

    /// The command-line name: `odrive`, `odrive-v3` or `mit`.
    pub const fn cli_name(self) -> &'static str {
        match self {
            DriveProtocol::Odrive(profile) => profile.cli_name(),
            DriveProtocol::Mit => "mit",
        }
    }

    /// The drive a frame the host sends is addressed to: the node id of an ODrive frame
    /// (identifier bits 10..5), the motor id of an MIT command (its identifier). `None` for an
    /// extended identifier, or one outside the protocol's node range.
    pub fn addressee(self, frame: &crate::Frame) -> Option<u8> {
        let id = frame.id().as_standard()?;
        match self {
            DriveProtocol::Odrive(_) => u8::try_from(id >> 5).ok(),
            DriveProtocol::Mit => u8::try_from(id).ok(),
        }
    }

    /// The ODrive profile, `None` for MIT mode.
    pub const fn odrive_profile(self) -> Option<Profile> {
        match self {
            DriveProtocol::Odrive(profile) => Some(profile),
            DriveProtocol::Mit => None,
        }
    }
}

impl Default for DriveProtocol {
    /// ODrive fw 0.6, the command line's default.
    fn default() -> Self {
        DriveProtocol::Odrive(Profile::Odrive)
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
        DriveProtocol::ALL
            .into_iter()
            .find(|p| p.cli_name() == s)
            .ok_or_else(|| ProtocolError::UnknownName {
                kind: "protocol",
                value: s.to_owned(),
                expected: "odrive, odrive-v3, mit".to_owned(),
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
        let odrive = DriveProtocol::Odrive(Profile::Odrive);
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
        }
        assert_eq!(
            "odrive-v3"
                .parse::<DriveProtocol>()
                .unwrap()
                .odrive_profile(),
            Some(Profile::OdriveV3)
        );
        let err = "can".parse::<DriveProtocol>().unwrap_err().to_string();
        assert!(err.contains("'can'") && err.contains("odrive-v3"), "{err}");
    }
}
