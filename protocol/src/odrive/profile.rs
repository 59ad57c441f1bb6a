//! The two ODrive CANSimple dialects this crate speaks.

use std::fmt;
use std::str::FromStr;

use crate::error::ProtocolError;

/// Which firmware's CANSimple dialect a bus speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub enum Profile {
    /// ODrive firmware 0.6 (ODrive Pro / S1 / Micro); CLI name `odrive`. The default.
    #[default]
    #[cfg_attr(feature = "serde", serde(rename = "odrive"))]
    Odrive,
    /// ODrive firmware 0.5 (ODrive v3.x boards); CLI name `odrive-v3`.
    #[cfg_attr(feature = "serde", serde(rename = "odrive-v3"))]
    OdriveV3,
}

impl Profile {
    /// Both profiles, default first.
    pub const ALL: [Profile; 2] = [Profile::Odrive, Profile::OdriveV3];

    /// The CLI name: `odrive` or `odrive-v3`.
    pub const fn cli_name(self) -> &'static str {
        match self {
            Profile::Odrive => "odrive",
            Profile::OdriveV3 => "odrive-v3",
        }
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
        Profile::ALL
            .into_iter()
            .find(|p| p.cli_name() == s)
            .ok_or_else(|| ProtocolError::UnknownName {
                kind: "ODrive profile",
                value: s.to_owned(),
                expected: "odrive, odrive-v3".to_owned(),
            })
    }
}
