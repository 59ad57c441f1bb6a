//! ODrive fw 0.6 endpoint files (`flat_endpoints.json`): the numeric ids that the firmware's
//! SDO messages (RxSdo 0x004 / TxSdo 0x005) use for its configuration values. Each firmware
//! release has its own file and the ids change between releases, so the user names the file
//! that belongs to the drive's firmware (`[drive] endpoints_file`).
//!
//! The file is JSON: `fw_version`, `hw_version` and an `endpoints` object mapping each path
//! (e.g. `axis0.config.enable_watchdog`) to `{"id": N, "type": "bool", "access": "rw"}`.
//! [`Endpoints::check_drive`] refuses a file that belongs to other firmware than the drive
//! runs: its ids would name other values.
//!
//! ```
//! use canjoint_gateway::session::Endpoints;
//!
//! let file = r#"{"fw_version": "0.6.11-1", "hw_version": "5.2.0", "endpoints": {
//!     "axis0.config.watchdog_timeout": {"id": 233, "type": "float", "access": "rw"},
//!     "axis0.config.enable_watchdog": {"id": 234, "type": "bool", "access": "rw"}}}"#;
//! let endpoints = Endpoints::from_json(file, "flat_endpoints.json").unwrap();
//! assert_eq!(endpoints.watchdog().unwrap().enable_id, 234);
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use canjoint_dynamics::small_file::read_small_file;

use serde::Deserialize;

/// Largest endpoint file read, bytes (the real files are a few hundred kB).
const MAX_FILE_BYTES: u64 = 16 << 20;

/// The endpoint path of the axis watchdog's timeout (float, s).
pub const WATCHDOG_TIMEOUT: &str = "axis0.config.watchdog_timeout";
/// The endpoint path that enables the axis watchdog (bool).
pub const ENABLE_WATCHDOG: &str = "axis0.config.enable_watchdog";
/// The endpoint path of the torque constant the drive converts with (float, N·m/A).
pub const TORQUE_CONSTANT: &str = "axis0.config.motor.torque_constant";
/// The bandwidth of the drive's position and velocity estimate, rad/s (float, fw 0.6).
pub const ENCODER_BANDWIDTH: &str = "axis0.config.encoder_bandwidth";
/// The position controller's gain, (turn/s)/turn (float).
pub const POS_GAIN: &str = "axis0.controller.config.pos_gain";
/// The velocity controller's proportional gain, N·m/(turn/s) (float).
pub const VEL_GAIN: &str = "axis0.controller.config.vel_gain";
/// The velocity controller's integrator gain, N·m/turn (float).
pub const VEL_INTEGRATOR_GAIN: &str = "axis0.controller.config.vel_integrator_gain";

/// Why an endpoint file cannot be used; the message names the file.
#[derive(Debug, thiserror::Error)]
pub enum EndpointError {
    /// The file cannot be read.
    #[error("endpoint file {path}: {reason}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// The JSON is not an endpoint file.
    #[error("endpoint file {path}: {reason}")]
    Format {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// The file belongs to other firmware or hardware than the drive's.
    #[error(
        "endpoint file {path} is for {what} {file_version}, but node {node} runs {drive_version}: its endpoint ids would name other values; use the flat_endpoints.json of the drive's release"
    )]
    WrongFirmware {
        /// The file.
        path: String,
        /// "firmware" or "hardware".
        what: &'static str,
        /// What the file says.
        file_version: String,
        /// The node.
        node: u8,
        /// What the drive says.
        drive_version: String,
    },
    /// No such endpoint, or one that cannot be used so.
    #[error("endpoint file {path}: {reason}")]
    Endpoint {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
}

#[derive(Debug, Clone, Deserialize)]
struct File {
    fw_version: String,
    #[serde(default)]
    hw_version: Option<String>,
    endpoints: BTreeMap<String, Entry>,
}

#[derive(Debug, Clone, Deserialize)]
struct Entry {
    id: u16,
    #[serde(rename = "type")]
    kind: String,
    #[serde(default)]
    access: Option<String>,
}

/// One endpoint of the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    /// Its path, e.g. `axis0.controller.config.vel_limit`.
    pub path: String,
    /// Its id in RxSdo/TxSdo.
    pub id: u16,
    /// Its type as the file names it (`float`, `uint32`, `bool`, `function`, …).
    pub kind: String,
    /// Whether it can be written (`"access": "rw"`).
    pub writable: bool,
}

/// The endpoint ids of one firmware release.
#[derive(Debug, Clone, PartialEq)]
pub struct Endpoints {
    origin: String,
    fw_version: String,
    hw_version: Option<String>,
    entries: BTreeMap<String, Endpoint>,
}

/// The three gains of the drive's position/velocity cascade: read before the bring-up sets
/// its own, written back after the stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GainEndpoints {
    /// `axis0.controller.config.pos_gain` (float).
    pub pos_gain_id: u16,
    /// `axis0.controller.config.vel_gain` (float).
    pub vel_gain_id: u16,
    /// `axis0.controller.config.vel_integrator_gain` (float).
    pub vel_integrator_gain_id: u16,
}

impl GainEndpoints {
    /// The three ids, in the order pos_gain, vel_gain, vel_integrator_gain.
    pub fn ids(&self) -> [u16; 3] {
        [
            self.pos_gain_id,
            self.vel_gain_id,
            self.vel_integrator_gain_id,
        ]
    }
}

/// The two endpoints that arm the axis watchdog.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WatchdogEndpoints {
    /// `axis0.config.watchdog_timeout` (float).
    pub timeout_id: u16,
    /// `axis0.config.enable_watchdog` (bool).
    pub enable_id: u16,
}

impl Endpoints {
    /// Reads `path`, which must be a regular file of at most 16 MiB.
    pub fn load(path: &Path) -> Result<Self, EndpointError> {
        let shown = path.display().to_string();
        let text = read_small_file(path, MAX_FILE_BYTES).map_err(|e| EndpointError::Read {
            path: shown.clone(),
            reason: e.to_string(),
        })?;
        Self::from_json(&text, &shown)
    }

    /// Parses the file's text; `origin` names it in errors.
    pub fn from_json(text: &str, origin: &str) -> Result<Self, EndpointError> {
        let file: File = serde_json::from_str(text).map_err(|e| EndpointError::Format {
            path: origin.to_owned(),
            reason: format!("not an ODrive endpoint file ({e})"),
        })?;
        Ok(Endpoints {
            origin: origin.to_owned(),
            fw_version: file.fw_version,
            hw_version: file.hw_version,
            entries: file
                .endpoints
                .into_iter()
                .map(|(path, e)| {
                    let endpoint = Endpoint {
                        path: path.clone(),
                        id: e.id,
                        writable: e.access.as_deref().is_some_and(|a| a.contains('w')),
                        kind: e.kind,
                    };
                    (path, endpoint)
                })
                .collect(),
        })
    }

    /// The firmware version the file belongs to, as it says.
    pub fn fw_version(&self) -> &str {
        &self.fw_version
    }

    /// The hardware version the file belongs to, where it says.
    pub fn hw_version(&self) -> Option<&str> {
        self.hw_version.as_deref()
    }

    /// Where the file came from, as errors name it.
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// Refuses the file unless it belongs to the firmware (`major.minor.revision`) and, where
    /// both say, the hardware that node `node` reports in `Get_Version`. A suffix of the
    /// file's version after `-` (a build number) is not compared.
    pub fn check_drive(
        &self,
        node: u8,
        firmware: &str,
        hardware: Option<&str>,
    ) -> Result<(), EndpointError> {
        let release = self.fw_version.split('-').next().unwrap_or_default();
        let release = release.strip_prefix('v').unwrap_or(release);
        let wrong = |what, file_version: &str, drive_version: &str| EndpointError::WrongFirmware {
            path: self.origin.clone(),
            what,
            file_version: file_version.to_owned(),
            node,
            drive_version: drive_version.to_owned(),
        };
        if release != firmware {
            return Err(wrong("firmware", &self.fw_version, firmware));
        }
        if let (Some(file_hw), Some(drive_hw)) = (self.hw_version.as_deref(), hardware)
            && file_hw != drive_hw
        {
            return Err(wrong("hardware", file_hw, drive_hw));
        }
        Ok(())
    }

    /// The endpoint at `path`, or an error naming the path and the file.
    pub fn get(&self, path: &str) -> Result<&Endpoint, EndpointError> {
        self.entries
            .get(path)
            .ok_or_else(|| EndpointError::Endpoint {
                path: self.origin.clone(),
                reason: format!("no endpoint {path}"),
            })
    }

    /// Every endpoint, by path.
    pub fn iter(&self) -> impl Iterator<Item = &Endpoint> {
        self.entries.values()
    }

    fn id_of(&self, path: &str, kind: &str) -> Result<u16, EndpointError> {
        match self.entries.get(path) {
            Some(e) if e.kind == kind => Ok(e.id),
            Some(e) => Err(EndpointError::Format {
                path: self.origin.clone(),
                reason: format!("{path} has type {}, expected {kind}", e.kind),
            }),
            None => Err(EndpointError::Format {
                path: self.origin.clone(),
                reason: format!("no endpoint {path} (is this the file of fw 0.6?)"),
            }),
        }
    }

    /// The id of the drive's torque constant, if the file has it as a float.
    pub fn torque_constant_id(&self) -> Option<u16> {
        self.id_of(TORQUE_CONSTANT, "float").ok()
    }

    /// The id of the velocity estimate's bandwidth.
    pub fn encoder_bandwidth_id(&self) -> Result<u16, EndpointError> {
        self.id_of(ENCODER_BANDWIDTH, "float")
    }

    /// The ids of the cascade's gains, if the file has all three as floats.
    pub fn gains(&self) -> Result<GainEndpoints, EndpointError> {
        Ok(GainEndpoints {
            pos_gain_id: self.id_of(POS_GAIN, "float")?,
            vel_gain_id: self.id_of(VEL_GAIN, "float")?,
            vel_integrator_gain_id: self.id_of(VEL_INTEGRATOR_GAIN, "float")?,
        })
    }

    /// The watchdog's endpoints.
    pub fn watchdog(&self) -> Result<WatchdogEndpoints, EndpointError> {
        Ok(WatchdogEndpoints {
            timeout_id: self.id_of(WATCHDOG_TIMEOUT, "float")?,
            enable_id: self.id_of(ENABLE_WATCHDOG, "bool")?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_or_mistyped_endpoints_are_named() {
        let text = r#"{"fw_version": "0.6.10", "endpoints": {
            "axis0.config.watchdog_timeout": {"id": 200, "type": "uint32"}}}"#;
        let e = Endpoints::from_json(text, "f.json").unwrap();
        let err = e.watchdog().unwrap_err().to_string();
        assert!(err.contains("f.json") && err.contains("uint32"), "{err}");
        let text = r#"{"fw_version": "0.6.10", "endpoints": {}}"#;
        let err = Endpoints::from_json(text, "f.json")
            .unwrap()
            .watchdog()
            .unwrap_err()
            .to_string();
        assert!(err.contains(WATCHDOG_TIMEOUT), "{err}");
        assert!(Endpoints::from_json("[1]", "f.json").is_err());
    }

    #[test]
    fn a_file_of_other_firmware_or_hardware_is_refused_naming_both() {
        let text = r#"{"fw_version": "0.6.11-1", "hw_version": "4.4.58", "endpoints": {
            "axis0.config.watchdog_timeout": {"id": 233, "type": "float", "access": "rw"},
            "vbus_voltage": {"id": 1, "type": "float", "access": "r"}}}"#;
        let e = Endpoints::from_json(text, "f.json").unwrap();
        e.check_drive(3, "0.6.11", Some("4.4.58")).unwrap();
        e.check_drive(3, "0.6.11", None).unwrap();
        let err = e
            .check_drive(3, "0.6.10", Some("4.4.58"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("0.6.11-1") && err.contains("0.6.10") && err.contains("node 3"),
            "{err}"
        );
        let err = e
            .check_drive(3, "0.6.11", Some("5.2.0"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("hardware 4.4.58") && err.contains("5.2.0"),
            "{err}"
        );
        assert!(e.get("axis0.config.watchdog_timeout").unwrap().writable);
        assert!(!e.get("vbus_voltage").unwrap().writable);
        assert!(
            e.get("axis9")
                .unwrap_err()
                .to_string()
                .contains("no endpoint axis9")
        );
    }

    #[test]
    fn only_regular_files_are_read() {
        let err = Endpoints::load(Path::new("/")).unwrap_err().to_string();
        assert!(err.contains("not a regular file"), "{err}");
    }
}
