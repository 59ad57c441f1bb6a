//! Parsing of the `--bus` value.

use std::fmt;
use std::str::FromStr;

use super::{BusError, SpecProblem};

/// Which transport `--bus` names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BusSpec {
    /// The embedded simulated joint, in-process, in virtual time.
    Sim,
    /// One bus of several of the embedded simulator, `sim/CHANNEL` (an arm whose joints'
    /// drives sit on `sim/can0` and `sim/can1`).
    SimChannel {
        /// The channel's name.
        channel: String,
    },
    /// A SocketCAN interface such as `can0` or `vcan0`.
    SocketCan {
        /// The interface name.
        interface: String,
    },
    /// A socketcand server in raw mode: `socketcand://HOST:PORT/CHANNEL`.
    Socketcand {
        /// The server's host.
        host: String,
        /// Its TCP port.
        port: u16,
        /// The CAN interface on the server's side.
        channel: String,
    },
}

/// Linux interface names are at most 15 bytes (IFNAMSIZ − 1).
const IFNAME_MAX: usize = 15;

fn valid_ifname(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= IFNAME_MAX
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.')
}

impl BusSpec {
    /// The CAN interface's name, as a candump log names it: `sim`, the sim's channel, the
    /// SocketCAN interface, or the socketcand server's channel.
    pub fn interface_name(&self) -> &str {
        match self {
            BusSpec::Sim => "sim",
            BusSpec::SimChannel { channel } | BusSpec::Socketcand { channel, .. } => channel,
            BusSpec::SocketCan { interface } => interface,
        }
    }

    /// Whether this is the embedded simulator (`sim` or one of its channels).
    pub fn is_sim(&self) -> bool {
        matches!(self, BusSpec::Sim | BusSpec::SimChannel { .. })
    }
}

impl FromStr for BusSpec {
    type Err = BusError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "sim" {
            return Ok(BusSpec::Sim);
        }
        if let Some(channel) = s.strip_prefix("sim/") {
            if !valid_ifname(channel) {
                return Err(BusError::BadSpec {
                    spec: s.to_owned(),
                    problem: SpecProblem::SimChannel(channel.to_owned()),
                });
            }
            return Ok(BusSpec::SimChannel {
                channel: channel.to_owned(),
            });
        }
        if let Some(rest) = s.strip_prefix("socketcand://") {
            let bad = |problem| BusError::BadSpec {
                spec: s.to_owned(),
                problem,
            };
            let (addr, channel) = rest
                .split_once('/')
                .ok_or_else(|| bad(SpecProblem::NoChannel))?;
            let (host, port) = addr
                .rsplit_once(':')
                .ok_or_else(|| bad(SpecProblem::NoPort))?;
            let port: u16 = port
                .parse()
                .map_err(|_| bad(SpecProblem::BadPort(port.to_owned())))?;
            if port == 0 {
                return Err(bad(SpecProblem::PortZero));
            }
            if host.is_empty() {
                return Err(bad(SpecProblem::EmptyHost));
            }
            if !valid_ifname(channel) {
                return Err(bad(SpecProblem::SocketcandChannel(channel.to_owned())));
            }
            return Ok(BusSpec::Socketcand {
                host: host.to_owned(),
                port,
                channel: channel.to_owned(),
            });
        }
        if valid_ifname(s) {
            return Ok(BusSpec::SocketCan {
                interface: s.to_owned(),
            });
        }
        Err(BusError::UnknownSpec { spec: s.to_owned() })
    }
}

impl fmt::Display for BusSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BusSpec::Sim => f.write_str("sim"),
            BusSpec::SimChannel { channel } => write!(f, "sim/{channel}"),
            BusSpec::SocketCan { interface } => f.write_str(interface),
            BusSpec::Socketcand {
                host,
                port,
                channel,
            } => write!(f, "socketcand://{host}:{port}/{channel}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_each_form() {
        assert_eq!("sim".parse::<BusSpec>().unwrap(), BusSpec::Sim);
        assert_eq!(
            "vcan0".parse::<BusSpec>().unwrap(),
            BusSpec::SocketCan {
                interface: "vcan0".into()
            }
        );
        assert_eq!(
            "socketcand://127.0.0.1:29536/vcan0"
                .parse::<BusSpec>()
                .unwrap(),
            BusSpec::Socketcand {
                host: "127.0.0.1".into(),
                port: 29536,
                channel: "vcan0".into()
            }
        );
    }

    #[test]
    fn rejects_bad_values_naming_them() {
        for bad in [
            "socketcand://127.0.0.1/vcan0",
            "socketcand://127.0.0.1:99999/vcan0",
            "socketcand://h:1/",
            "sim/",
            "sim/a b",
            "a b",
            "",
        ] {
            let err = bad.parse::<BusSpec>().unwrap_err().to_string();
            assert!(err.contains(bad) || bad.is_empty(), "{bad}: {err}");
        }
    }

    #[test]
    fn display_round_trips() {
        for s in [
            "sim",
            "sim/can1",
            "can0",
            "socketcand://localhost:29536/can1",
        ] {
            assert_eq!(s.parse::<BusSpec>().unwrap().to_string(), s);
        }
    }
}
