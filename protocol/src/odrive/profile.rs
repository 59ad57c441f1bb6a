//! The two ODrive CANSimple dialects this crate speaks.

use std::fmt;
use std::str::FromStr;

use crate::error::ProtocolError;

/// Which firmware's CANSimple dialect a bus speaks. The two share most command ids but not
/// their meaning: 0x00, 0x03–0x06, 0x15, 0x19 and 0x1C/0x1D differ, and so does the heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum Profile {
    /// ODrive firmware 0.6 (ODrive Pro / S1 / Micro); CLI name `odrive-0.6`. The default.
    #[default]
    #[cfg_attr(feature = "serde", serde(rename = "odrive-0.6"))]
    Fw06,
    /// ODrive firmware 0.5 (ODrive v3.x boards); CLI name `odrive-0.5`, alias `odrive-v3`.
    #[cfg_attr(feature = "serde", serde(rename = "odrive-0.5"))]
    Fw05,
}

impl Profile {
    /// Both profiles, default first.
    pub const ALL: [Profile; 2] = [Profile::Fw06, Profile::Fw05];

    /// The name fw 0.5 also goes by on the command line (its boards are the ODrive v3.x).
    pub const FW05_ALIAS: &'static str = "odrive-v3";

    /// The CLI name: `odrive-0.6` or `odrive-0.5`.
    pub const fn cli_name(self) -> &'static str {
        match self {
            Profile::Fw06 => "odrive-0.6",
            Profile::Fw05 => "odrive-0.5",
        }
    }

    /// The firmware line, `0.6` or `0.5`.
    pub const fn firmware_line(self) -> &'static str {
        match self {
            Profile::Fw06 => "0.6",
            Profile::Fw05 => "0.5",
        }
    }

    /// The profile a CLI name (or the fw 0.5 alias) names.
    pub fn from_cli_name(s: &str) -> Option<Profile> {
        if s == Self::FW05_ALIAS {
            return Some(Profile::Fw05);
        }
        Profile::ALL.into_iter().find(|p| p.cli_name() == s)
    }
}

impl fmt::Display for Profile {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.cli_name())
    }
}

impl FromStr for Profile {
    type Err = ProtocolError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Profile::from_cli_name(s).ok_or_else(|| ProtocolError::UnknownName {
            kind: "ODrive profile",
            value: s.to_owned(),
            expected: "odrive-0.6, odrive-0.5 (alias odrive-v3)".to_owned(),
        })
    }
}
