//! The joints' settings as Foxglove parameters, `node<N>/compensation` (a string: `none`,
//! `observer`, `model`, `model+observer`) and `node<N>/k_mu_per_s` (a number, 1/s): their values
//! from a snapshot, and the `compensation` command a client's new value asks for. Plain
//! functions; the server checks and applies the command as it does `serve`'s JSON commands.

use canjoint_gateway::controller::Compensation;
use canjoint_gateway::server::{Command, JointState};
use foxglove::websocket::{Parameter, ParameterType, ParameterValue};

/// The last part of a joint's compensation mode parameter.
pub const COMPENSATION: &str = "compensation";
/// The last part of a joint's observer gain parameter.
pub const K_MU: &str = "k_mu_per_s";

/// A joint's parameter `which` ([`COMPENSATION`] or [`K_MU`]): `node<N>/<which>`.
pub fn name(node: u8, which: &str) -> String {
    format!("node{node}/{which}")
}

/// A joint's settings as it reports them in a snapshot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// The compensation mode.
    pub compensation: Compensation,
    /// The observer gain, 1/s.
    pub k_mu_per_s: f64,
}

impl Settings {
    /// The settings `state` reports.
    pub fn of(state: &JointState) -> Self {
        Settings {
            compensation: state.compensation,
            k_mu_per_s: state.k_mu_per_s,
        }
    }

    /// Both parameters of joint `node` with these values.
    pub fn parameters(&self, node: u8) -> [Parameter; 2] {
        [
            Parameter {
                name: name(node, COMPENSATION),
                r#type: None,
                value: Some(ParameterValue::String(
                    self.compensation.as_str().to_owned(),
                )),
            },
            Parameter {
                name: name(node, K_MU),
                r#type: Some(ParameterType::Float64),
                value: Some(ParameterValue::Float64(self.k_mu_per_s)),
            },
        ]
    }
}

/// The `compensation` command that setting `parameter` asks for, on one of `nodes`; or why
/// it is no setting of theirs.
pub fn command_for(parameter: &Parameter, nodes: &[u8]) -> Result<Command, String> {
    let unknown = || {
        format!(
            "no parameter `{}` (each joint has node<N>/{COMPENSATION} and node<N>/{K_MU}; the joints are {nodes:?})",
            parameter.name
        )
    };
    let (node, which) = parameter.name.split_once('/').ok_or_else(unknown)?;
    let node: u8 = node
        .strip_prefix("node")
        .and_then(|n| n.parse().ok())
        .filter(|n| nodes.contains(n))
        .ok_or_else(unknown)?;
    let joint = Some(node);
    match (which, &parameter.value) {
        (COMPENSATION, Some(ParameterValue::String(mode))) => {
            let mode = mode.parse::<Compensation>().map_err(|e| e.to_string())?;
            Ok(Command::Compensation {
                joint,
                mode: Some(mode),
                k_mu_per_s: None,
            })
        }
        (K_MU, Some(ParameterValue::Float64(k))) => Ok(k_mu(joint, *k)),
        (K_MU, Some(ParameterValue::Integer(k))) => Ok(k_mu(joint, *k as f64)),
        (COMPENSATION, _) => Err(format!(
            "{}: a string, one of none, observer, model, model+observer",
            parameter.name
        )),
        (K_MU, _) => Err(format!("{}: a number, 1/s", parameter.name)),
        _ => Err(unknown()),
    }
}

fn k_mu(joint: Option<u8>, k_mu_per_s: f64) -> Command {
    Command::Compensation {
        joint,
        mode: None,
        k_mu_per_s: Some(k_mu_per_s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(name: &str, value: ParameterValue) -> Parameter {
        Parameter {
            name: name.into(),
            r#type: None,
            value: Some(value),
        }
    }

    #[test]
    fn a_new_value_is_the_compensation_command_of_its_joint() {
        let command = command_for(
            &set("node3/k_mu_per_s", ParameterValue::Float64(150.0)),
            &[1, 3],
        );
        assert_eq!(command, Ok(k_mu(Some(3), 150.0)));
        let command = command_for(&set("node1/k_mu_per_s", ParameterValue::Integer(80)), &[1]);
        assert_eq!(command, Ok(k_mu(Some(1), 80.0)));
        let mode = ParameterValue::String("model+observer".into());
        assert_eq!(
            command_for(&set("node1/compensation", mode), &[1]),
            Ok(Command::Compensation {
                joint: Some(1),
                mode: Some(Compensation::ModelObserver),
                k_mu_per_s: None
            })
        );
        // The range is the server's to check, as for a JSON command.
        let command = command_for(
            &set("node1/k_mu_per_s", ParameterValue::Float64(-1.0)),
            &[1],
        );
        assert_eq!(command, Ok(k_mu(Some(1), -1.0)));
    }

    #[test]
    fn other_names_types_and_modes_are_refused_naming_what_is_expected() {
        let err = command_for(&set("node2/k_mu_per_s", ParameterValue::Float64(1.0)), &[1]);
        assert!(err.unwrap_err().contains("the joints are [1]"));
        let err = command_for(&set("node1/gain", ParameterValue::Float64(1.0)), &[1]);
        assert!(err.unwrap_err().starts_with("no parameter `node1/gain`"));
        let err = command_for(&set("node1/k_mu_per_s", ParameterValue::Bool(true)), &[1]);
        assert_eq!(err.unwrap_err(), "node1/k_mu_per_s: a number, 1/s");
        let err = command_for(
            &set("node1/compensation", ParameterValue::String("pid".into())),
            &[1],
        );
        assert!(err.unwrap_err().contains("pid"));
    }

    #[test]
    fn a_snapshots_settings_are_both_parameters() {
        let settings = Settings {
            compensation: Compensation::Observer,
            k_mu_per_s: 100.0,
        };
        let [mode, k] = settings.parameters(4);
        assert_eq!(mode.name, "node4/compensation");
        assert_eq!(mode.value, Some(ParameterValue::String("observer".into())));
        assert_eq!(k.name, "node4/k_mu_per_s");
        assert_eq!(k.value, Some(ParameterValue::Float64(100.0)));
    }
}
