//! The key expressions of one gateway. Every key starts with `canjoint/<gateway>`, so
//! `canjoint/**` selects every gateway and `canjoint/*/node1/state` one joint's state on
//! each. A joint is named `node<N>` after its node id.
//!
//! | key | kind | payload |
//! |---|---|---|
//! | `canjoint/<gw>/<joint>/state` | publication | [`crate::StateMessage`] |
//! | `canjoint/<gw>/<joint>/status` | publication on change, and queryable | [`crate::StatusMessage`] |
//! | `canjoint/<gw>/<joint>/timing` | publication | [`crate::TimingMessage`] |
//! | `canjoint/<gw>/<joint>/cmd` | queryable | a command; the reply accepts or refuses it |
//! | `canjoint/<gw>/cmd` | queryable | a command for every joint (`stop`, `shutdown`, …) |
//! | `canjoint/<gw>/config` | queryable | the effective configuration |
//! | `canjoint/<gw>/<joint>` | liveliness token | the joint is served |
//! | `canjoint/<gw>/client/<id>` | liveliness token (clients) | the client is alive |
//!
//! ```
//! use canjoint_zenoh::keys::Keys;
//!
//! let keys = Keys::new("arm").unwrap();
//! assert_eq!(keys.state(3), "canjoint/arm/node3/state");
//! assert_eq!(keys.route("canjoint/arm/node3/cmd"), Some(canjoint_zenoh::keys::Route::JointCmd(3)));
//! assert!(Keys::new("a/b").unwrap_err().to_string().contains("`a/b`"));
//! ```

/// The first chunks of every key.
pub const PREFIX: &str = "canjoint";

/// Keys of the gateway named `gateway`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    base: String,
}

/// What a query's key asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// A command for one joint (node id).
    JointCmd(u8),
    /// A command for every joint.
    GatewayCmd,
    /// A joint's status.
    Status(u8),
    /// The effective configuration.
    Config,
}

/// A joint's name in keys: `node<N>`.
pub fn joint_name(node: u8) -> String {
    format!("node{node}")
}

/// A name that cannot be a chunk of the gateway's keys.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum NameError {
    /// A joint's name that is neither `node<N>` nor `N`.
    #[error("joint `{0}`: expected node<N> or N, with N a node id 0-255")]
    Joint(String),
    /// A gateway's name with characters other than letters, digits, `-` and `_`, or empty.
    #[error("gateway name `{0}`: use letters, digits, `-` and `_` (it is a chunk of every key)")]
    Gateway(String),
}

/// The node id in a joint's name: `node3` or `3`.
pub fn parse_joint(name: &str) -> Result<u8, NameError> {
    name.strip_prefix("node")
        .unwrap_or(name)
        .parse()
        .map_err(|_| NameError::Joint(name.to_owned()))
}

impl Keys {
    /// Keys for the gateway `name` (letters, digits, `-` and `_`).
    pub fn new(name: &str) -> Result<Self, NameError> {
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(NameError::Gateway(name.to_owned()));
        }
        Ok(Keys {
            base: format!("{PREFIX}/{name}"),
        })
    }

    /// `canjoint/<gw>`.
    pub fn base(&self) -> &str {
        &self.base
    }

    /// Every key the server answers queries on.
    pub fn queries(&self) -> String {
        format!("{}/**", self.base)
    }

    /// A joint's liveliness token.
    pub fn joint(&self, node: u8) -> String {
        format!("{}/{}", self.base, joint_name(node))
    }

    /// A joint's state.
    pub fn state(&self, node: u8) -> String {
        format!("{}/state", self.joint(node))
    }

    /// A joint's status.
    pub fn status(&self, node: u8) -> String {
        format!("{}/status", self.joint(node))
    }

    /// A joint's loop timing.
    pub fn timing(&self, node: u8) -> String {
        format!("{}/timing", self.joint(node))
    }

    /// A joint's commands.
    pub fn cmd(&self, node: u8) -> String {
        format!("{}/cmd", self.joint(node))
    }

    /// Commands for every joint.
    pub fn gateway_cmd(&self) -> String {
        format!("{}/cmd", self.base)
    }

    /// The effective configuration.
    pub fn config(&self) -> String {
        format!("{}/config", self.base)
    }

    /// A client's liveliness token.
    pub fn client(&self, id: &str) -> String {
        format!("{}/client/{id}", self.base)
    }

    /// Every client's liveliness token.
    pub fn clients(&self) -> String {
        format!("{}/client/*", self.base)
    }

    /// The client id in a client's liveliness key.
    pub fn client_id<'k>(&self, key: &'k str) -> Option<&'k str> {
        key.strip_prefix(self.base.as_str())?
            .strip_prefix("/client/")
    }

    /// What a query on `key` asks for; `None` for a key the server does not answer.
    pub fn route(&self, key: &str) -> Option<Route> {
        let rest = key.strip_prefix(self.base.as_str())?.strip_prefix('/')?;
        match rest.split('/').collect::<Vec<_>>().as_slice() {
            ["cmd"] => Some(Route::GatewayCmd),
            ["config"] => Some(Route::Config),
            [joint, "cmd"] => Some(Route::JointCmd(parse_node(joint)?)),
            [joint, "status"] => Some(Route::Status(parse_node(joint)?)),
            _ => None,
        }
    }
}

fn parse_node(chunk: &str) -> Option<u8> {
    chunk.strip_prefix("node")?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_key_routes_back() {
        let keys = Keys::new("gw_1").unwrap();
        assert_eq!(keys.route(&keys.cmd(255)), Some(Route::JointCmd(255)));
        assert_eq!(keys.route(&keys.status(0)), Some(Route::Status(0)));
        assert_eq!(keys.route(&keys.gateway_cmd()), Some(Route::GatewayCmd));
        assert_eq!(keys.route(&keys.config()), Some(Route::Config));
        assert_eq!(
            keys.route(&keys.state(1)),
            None,
            "state is published, not queried"
        );
        assert_eq!(keys.route("canjoint/other/node1/cmd"), None);
        assert_eq!(keys.route("canjoint/gw_1/node256/cmd"), None);
        assert_eq!(keys.route("canjoint/gw_1/joint1/cmd"), None);
        assert_eq!(keys.client_id(&keys.client("ab12")), Some("ab12"));
    }

    #[test]
    fn joint_names_parse_both_ways() {
        assert_eq!(parse_joint("node7"), Ok(7));
        assert_eq!(parse_joint("7"), Ok(7));
        assert!(
            parse_joint("node")
                .unwrap_err()
                .to_string()
                .contains("`node`")
        );
        assert!(parse_joint("300").is_err());
    }

    #[test]
    fn names_that_would_break_a_key_are_refused() {
        for bad in ["", "a/b", "a*", "$x", "a b", "#", "é"] {
            assert!(Keys::new(bad).is_err(), "{bad}");
        }
    }
}
