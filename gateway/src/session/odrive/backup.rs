//! Configuration backups of fw 0.6 drives: which endpoints make up a drive's configuration,
//! the backup file, and restoring it (what to write, and what the read-back says).
//!
//! The configuration is every writable endpoint with a value that fits an SDO frame and a
//! `config` in its path (`axis0.controller.config.vel_limit`, `config.dc_bus_…`). Writable
//! endpoints outside a `config` (`axis0.requested_state`, `axis0.controller.input_vel`) are
//! commands, not settings: restoring them would move the axis, so they are left out.
//!
//! ```
//! use canjoint_gateway::session::{ConfigBackup, Endpoints};
//!
//! let file = r#"{"fw_version": "0.6.10", "endpoints": {
//!     "axis0.controller.config.vel_limit": {"id": 400, "type": "float", "access": "rw"},
//!     "axis0.requested_state": {"id": 214, "type": "uint8", "access": "rw"}}}"#;
//! let endpoints = Endpoints::from_json(file, "flat_endpoints.json").unwrap();
//! let paths: Vec<_> = ConfigBackup::endpoints(&endpoints).map(|(e, _)| e.path.as_str()).collect();
//! assert_eq!(paths, ["axis0.controller.config.vel_limit"]);
//! ```

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::endpoints::{Endpoint, Endpoints};
use super::value::ValueType;

/// A drive's configuration as `gateway config backup` writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfigBackup {
    /// The drive's firmware, `major.minor.revision`.
    pub fw_version: String,
    /// The drive's hardware version, where it reported one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hw_version: Option<String>,
    /// The node it was read from.
    pub node: u8,
    /// Each configuration endpoint's value, by path (a path given twice is refused: which
    /// value was meant?).
    #[serde(deserialize_with = "unique_paths")]
    pub values: BTreeMap<String, Value>,
}

/// The largest backup file read, bytes (a fw 0.6 drive's configuration is a few tens of kB).
pub(crate) const MAX_BACKUP_BYTES: u64 = 4 * 1024 * 1024;

/// Why a backup file cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct BackupFileError {
    /// The file.
    pub path: String,
    /// What is wrong with it.
    pub reason: String,
}

impl ConfigBackup {
    /// Reads a backup file: a regular file of at most 4 MiB, as `gateway
    /// config backup` wrote it.
    pub fn from_file(path: &std::path::Path) -> Result<Self, BackupFileError> {
        let error = |reason: String| BackupFileError {
            path: path.display().to_string(),
            reason,
        };
        let text = canjoint_dynamics::small_file::read_small_file(path, MAX_BACKUP_BYTES)
            .map_err(|e| error(e.to_string()))?;
        serde_json::from_str(&text)
            .map_err(|e| error(format!("not a backup of `gateway config backup`: {e}")))
    }
}

/// A JSON object of endpoint values that refuses a path given twice (serde's map would keep
/// the last one silently).
fn unique_paths<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<BTreeMap<String, Value>, D::Error> {
    struct Unique;
    impl<'de> serde::de::Visitor<'de> for Unique {
        type Value = BTreeMap<String, Value>;
        fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("an object of endpoint values by path")
        }
        fn visit_map<A: serde::de::MapAccess<'de>>(
            self,
            mut map: A,
        ) -> Result<Self::Value, A::Error> {
            let mut values = BTreeMap::new();
            while let Some((path, value)) = map.next_entry::<String, Value>()? {
                if values.contains_key(&path) {
                    return Err(serde::de::Error::custom(format!(
                        "endpoint `{path}` is given twice"
                    )));
                }
                values.insert(path, value);
            }
            Ok(values)
        }
    }
    d.deserialize_map(Unique)
}

/// One write of a restore.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlannedWrite {
    /// The endpoint's path.
    pub path: String,
    /// Its id.
    pub id: u16,
    /// Its type.
    pub value_type: ValueType,
    /// The raw value to write.
    pub raw: u32,
}

/// A value that read back other than it was written.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Mismatch {
    /// The endpoint's path.
    pub path: String,
    /// What was written.
    pub wrote: String,
    /// What was read back (`no answer` where the read went unanswered).
    pub read: String,
}

impl ConfigBackup {
    /// The configuration endpoints of `endpoints`, with their types, by path.
    pub fn endpoints(endpoints: &Endpoints) -> impl Iterator<Item = (&Endpoint, ValueType)> {
        endpoints.iter().filter_map(|e| {
            let value_type = ValueType::of(&e.kind)?;
            let is_config = e.path.split('.').any(|part| part == "config");
            (e.writable && is_config).then_some((e, value_type))
        })
    }

    /// The writes that restore this backup with `endpoints`, or every reason it cannot be
    /// restored (a path the file lacks, a read-only or non-configuration endpoint, a value
    /// its type cannot hold), all named, so that nothing is written from a bad backup.
    pub fn plan(&self, endpoints: &Endpoints) -> Result<Vec<PlannedWrite>, Vec<String>> {
        let config: BTreeMap<&str, (&Endpoint, ValueType)> = Self::endpoints(endpoints)
            .map(|(e, t)| (e.path.as_str(), (e, t)))
            .collect();
        let mut writes = Vec::new();
        let mut problems = Vec::new();
        for (path, value) in &self.values {
            let Some((endpoint, value_type)) = config.get(path.as_str()) else {
                problems.push(match endpoints.get(path) {
                    Ok(_) => format!("{path} is not a writable configuration value"),
                    Err(_) => format!("{path} is not in {}", endpoints.origin()),
                });
                continue;
            };
            match value_type.from_json(value) {
                Ok(raw) => writes.push(PlannedWrite {
                    path: path.clone(),
                    id: endpoint.id,
                    value_type: *value_type,
                    raw,
                }),
                Err(reason) => problems.push(format!("{path}: {reason}")),
            }
        }
        if problems.is_empty() {
            Ok(writes)
        } else {
            Err(problems)
        }
    }

    /// The writes whose read-back (`read`, raw, one per write; `None` unanswered) differs.
    pub fn mismatches(writes: &[PlannedWrite], read: &[Option<u32>]) -> Vec<Mismatch> {
        writes
            .iter()
            .zip(read)
            .filter(|(w, r)| r.is_none_or(|raw| !w.value_type.same(w.raw, raw)))
            .map(|(w, r)| Mismatch {
                path: w.path.clone(),
                wrote: w.value_type.show(w.raw),
                read: r.map_or_else(|| "no answer".to_owned(), |raw| w.value_type.show(raw)),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn a_backup_file_is_a_small_regular_file_with_each_path_once() {
        let dir = std::env::temp_dir().join(format!("canjoint-backup-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let twice = dir.join("twice.json");
        std::fs::write(
            &twice,
            r#"{"fw_version":"0.6.10","node":0,"values":{"a.config.x":1,"a.config.x":2}}"#,
        )
        .unwrap();
        let e = ConfigBackup::from_file(&twice).unwrap_err().to_string();
        assert!(e.contains("`a.config.x` is given twice"), "{e}");
        let once = dir.join("once.json");
        std::fs::write(
            &once,
            r#"{"fw_version":"0.6.10","node":0,"values":{"a.config.x":1,"a.config.y":2}}"#,
        )
        .unwrap();
        assert_eq!(ConfigBackup::from_file(&once).unwrap().values.len(), 2);
        let e = ConfigBackup::from_file(std::path::Path::new("/dev/zero"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a regular file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn endpoints() -> Endpoints {
        Endpoints::from_json(
            r#"{"fw_version": "0.6.10", "endpoints": {
            "axis0.controller.config.vel_limit": {"id": 400, "type": "float", "access": "rw"},
            "axis0.config.can.heartbeat_msg_rate_ms": {"id": 401, "type": "uint32", "access": "rw"},
            "axis0.config.startup_closed_loop_control": {"id": 402, "type": "bool", "access": "rw"},
            "vbus_voltage": {"id": 1, "type": "float", "access": "r"},
            "axis0.requested_state": {"id": 214, "type": "uint8", "access": "rw"},
            "serial_number": {"id": 2, "type": "uint64", "access": "r"},
            "save_configuration": {"id": 3, "type": "function"}}}"#,
            "f.json",
        )
        .unwrap()
    }

    /// A fw 0.6.10 backup of node 1 with these values.
    fn backup_of<const N: usize>(values: [(&str, serde_json::Value); N]) -> ConfigBackup {
        ConfigBackup {
            fw_version: "0.6.10".into(),
            hw_version: None,
            node: 1,
            values: values.map(|(path, v)| (path.to_owned(), v)).into(),
        }
    }

    #[test]
    fn the_configuration_is_the_writable_config_values() {
        let e = endpoints();
        let paths: Vec<_> = ConfigBackup::endpoints(&e).map(|(e, _)| e.id).collect();
        assert_eq!(paths, [401, 402, 400]);
    }

    #[test]
    fn a_bad_backup_is_refused_with_every_reason_before_anything_is_written() {
        let backup = backup_of([
            ("axis0.controller.config.vel_limit", json!(2.5)),
            ("axis0.config.can.heartbeat_msg_rate_ms", json!(-1)),
            ("vbus_voltage", json!(24.0)),
            ("axis0.config.gone", json!(1)),
        ]);
        let problems = backup.plan(&endpoints()).unwrap_err();
        assert_eq!(problems.len(), 3, "{problems:?}");
        let all = problems.join("\n");
        assert!(
            all.contains("heartbeat_msg_rate_ms: -1 is out of range"),
            "{all}"
        );
        assert!(
            all.contains("vbus_voltage is not a writable configuration value"),
            "{all}"
        );
        assert!(all.contains("axis0.config.gone is not in f.json"), "{all}");
    }

    #[test]
    fn the_read_back_is_compared_value_by_value() {
        let backup = backup_of([
            ("axis0.controller.config.vel_limit", json!(2.5)),
            ("axis0.config.can.heartbeat_msg_rate_ms", json!(50)),
            ("axis0.config.startup_closed_loop_control", json!(false)),
        ]);
        let writes = backup.plan(&endpoints()).unwrap();
        let read = [Some(60), Some(0), None];
        let m = ConfigBackup::mismatches(&writes, &read);
        assert_eq!(
            m,
            [
                Mismatch {
                    path: "axis0.config.can.heartbeat_msg_rate_ms".into(),
                    wrote: "50".into(),
                    read: "60".into()
                },
                Mismatch {
                    path: "axis0.controller.config.vel_limit".into(),
                    wrote: "2.5".into(),
                    read: "no answer".into()
                },
            ]
        );
    }
}
