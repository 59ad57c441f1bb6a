//! Zenoh configuration: loopback only unless the operator says otherwise.
//!
//! With no configuration file the server is a Zenoh router that listens on
//! `tcp/127.0.0.1:7447` and connects nowhere, and a remote client is a Zenoh client that
//! connects to it, with multicast and gossip scouting off: nothing leaves the machine. (A
//! router accepts clients and peers, and is what ROS 2 nodes on `rmw_zenoh` look for.) A
//! JSON5 file (`--zenoh-config`) opens it to other machines, adds TLS or access control.
//! Multicast scouting stays off whatever the file says (peers are named by endpoint); gossip
//! (discovery over the sessions already open, which a ROS 2 router needs) stays off unless
//! the file sets it.
//!
//! ```
//! use canjoint_zenoh::config::{Mode, session_config};
//!
//! let config = session_config(Mode::Router, None, &["tcp/127.0.0.1:7450".into()], &[]).unwrap();
//! let text = format!("{config}");
//! assert!(text.contains("tcp/127.0.0.1:7450"));
//! ```

use std::path::{Path, PathBuf};

use zenoh::Config;

/// Where a server listens when nothing is configured.
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

/// The lease a client announces, ms: a server gives up on a client that has not been heard
/// from for this long (a killed process's connection closes at once).
pub const CLIENT_LEASE_MS: u32 = 2000;

/// The session's role, unless the configuration file sets `mode` itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// A server: routes for its clients (and for ROS 2 nodes).
    Router,
    /// A remote client: everything it does goes through the server it connects to (and its
    /// access control).
    Client,
}

/// Why a configuration could not be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The configuration file could not be read.
    #[error("--zenoh-config {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The configuration file is no Zenoh configuration.
    #[error("--zenoh-config {}: {source}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// Zenoh's error.
        #[source]
        source: zenoh::Error,
    },
    /// Zenoh refused a setting.
    #[error("zenoh setting {key} = {value}: {source}")]
    Setting {
        /// The setting's key.
        key: String,
        /// The value, JSON5.
        value: String,
        /// Zenoh's error.
        #[source]
        source: zenoh::Error,
    },
    /// The endpoints could not be written as JSON.
    #[error("endpoints: {0}")]
    Endpoints(#[source] serde_json::Error),
}

/// The session's configuration: the file `file` (or the defaults), in `mode` unless the file
/// sets it, multicast scouting off, gossip off unless the file sets it, then `listen` and
/// `connect` endpoints where given.
pub fn session_config(
    mode: Mode,
    file: Option<&Path>,
    listen: &[String],
    connect: &[String],
) -> Result<Config, ConfigError> {
    let (mut config, text) = match file {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
                path: path.to_owned(),
                source,
            })?;
            let config = Config::from_json5(&text).map_err(|source| ConfigError::Parse {
                path: path.to_owned(),
                source,
            })?;
            (config, text)
        }
        None => (Config::default(), String::new()),
    };
    let set = |config: &mut Config, key: &str, value: &str| {
        config
            .insert_json5(key, value)
            .map_err(|source| ConfigError::Setting {
                key: key.to_owned(),
                value: value.to_owned(),
                source,
            })
    };
    if !text.contains("mode") {
        let mode = match mode {
            Mode::Router => "\"router\"",
            Mode::Client => "\"client\"",
        };
        set(&mut config, "mode", mode)?;
    }
    if mode == Mode::Client && !text.contains("lease") {
        // A server sees a frozen client's session end after the lease the client announces.
        set(
            &mut config,
            "transport/link/tx/lease",
            &CLIENT_LEASE_MS.to_string(),
        )?;
    }
    set(&mut config, "scouting/multicast/enabled", "false")?;
    if !text.contains("gossip") {
        set(&mut config, "scouting/gossip/enabled", "false")?;
    }
    let endpoints = |list: &[String]| serde_json::to_string(list).map_err(ConfigError::Endpoints);
    if !listen.is_empty() {
        set(&mut config, "listen/endpoints", &endpoints(listen)?)?;
    }
    if !connect.is_empty() {
        set(&mut config, "connect/endpoints", &endpoints(connect)?)?;
    }
    Ok(config)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_scout_nowhere() {
        let config = session_config(Mode::Router, None, &[DEFAULT_LISTEN.into()], &[]).unwrap();
        let json = config.get_json("scouting").unwrap();
        let scouting: serde_json::Value = serde_json::from_str(&json).unwrap();
        assert_eq!(scouting["multicast"]["enabled"], false, "{json}");
        assert_eq!(scouting["gossip"]["enabled"], false, "{json}");
        let listen = config.get_json("listen/endpoints").unwrap();
        assert!(listen.contains(DEFAULT_LISTEN), "{listen}");
    }

    #[test]
    fn a_bad_endpoint_or_file_is_named() {
        let e = session_config(Mode::Client, None, &[], &["nonsense".into()]).unwrap_err();
        assert!(e.to_string().contains("nonsense"), "{e}");
        let e = session_config(
            Mode::Client,
            Some(Path::new("/nonexistent.json5")),
            &[],
            &[],
        )
        .unwrap_err();
        assert!(e.to_string().contains("/nonexistent.json5"), "{e}");
    }
}
