//! `serve --zenoh`: the options of the joint server's network side, and starting it.

use std::path::PathBuf;

use anyhow::Context;
use canjoint_gateway::rig::Bench;
use canjoint_gateway::server::JointServer;
use canjoint_zenoh::config::{DEFAULT_LISTEN, Mode, session_config};
use canjoint_zenoh::{DEFAULT_GATEWAY, NetOptions, NetServer, Ros2Options};
use clap::Args;
use serde_json::json;
use zenoh::Wait;

use crate::experiment::check_range;

/// The Zenoh options of `serve`.
#[derive(Debug, Clone, Args)]
pub struct NetArgs {
    /// Serve over Zenoh (a router listening on tcp/127.0.0.1:7447 unless configured).
    #[arg(long)]
    pub zenoh: bool,
    /// The gateway's name in keys: canjoint/NAME/…
    #[arg(long, default_value = DEFAULT_GATEWAY, requires = "zenoh")]
    pub name: String,
    /// Listen on this Zenoh endpoint (repeatable; default tcp/127.0.0.1:7447 when no
    /// --zenoh-config is given).
    #[arg(long, value_name = "ENDPOINT", requires = "zenoh")]
    pub listen: Vec<String>,
    /// Connect to this Zenoh endpoint as well (repeatable), e.g. a ROS 2 router.
    #[arg(long = "zenoh-connect", value_name = "ENDPOINT", requires = "zenoh")]
    pub zenoh_connect: Vec<String>,
    /// A Zenoh JSON5 configuration file: other machines, TLS, access control.
    #[arg(long, value_name = "FILE", requires = "zenoh")]
    pub zenoh_config: Option<PathBuf>,
    /// Publish each joint's state at this rate, Hz (default: the loop rate).
    #[arg(long, value_name = "HZ", requires = "zenoh")]
    pub zenoh_rate: Option<f64>,
    /// A streamed setpoint (torque, velocity, position, points, ROS 2 commands) not renewed
    /// within this time sends the joint to its idle behaviour, s.
    #[arg(long, value_name = "S", default_value_t = 0.2, requires = "zenoh")]
    pub watchdog: f64,
    /// The ROS 2 domain of the joint_states topic and the command topics.
    #[arg(long, value_name = "ID", default_value_t = 0, requires = "zenoh")]
    pub ros_domain: u32,
    /// No ROS 2 topics.
    #[arg(long, requires = "zenoh")]
    pub no_ros2: bool,
}

impl NetArgs {
    /// Starts the network side of `server`, if `--zenoh`; with where it listens.
    pub fn start(
        &self,
        server: &JointServer,
        bench: &Bench,
        rate_hz: f64,
    ) -> anyhow::Result<Option<(NetServer, String)>> {
        if !self.zenoh {
            return Ok(None);
        }
        let state_rate_hz = self.zenoh_rate.unwrap_or(rate_hz);
        check_range("--zenoh-rate", state_rate_hz, 0.01, rate_hz, "Hz")?;
        check_range("--watchdog", self.watchdog, 0.001, 60.0, "s")?;
        if self.ros_domain > 232 {
            anyhow::bail!("--ros-domain {}: must be in [0, 232]", self.ros_domain);
        }
        let listen = if self.listen.is_empty() && self.zenoh_config.is_none() {
            vec![DEFAULT_LISTEN.to_owned()]
        } else {
            self.listen.clone()
        };
        let config = session_config(
            Mode::Router,
            self.zenoh_config.as_deref(),
            &listen,
            &self.zenoh_connect,
        )?;
        let at = if listen.is_empty() {
            "the endpoints of --zenoh-config".to_owned()
        } else {
            listen.join(", ")
        };
        let session = zenoh::open(config)
            .wait()
            .map_err(|e| anyhow::anyhow!("zenoh: listening on {at}: {e}"))?;
        let effective = json!({
            "gateway": self.name,
            "bus": bench.bus.to_string(),
            "protocol": bench.protocol.to_string(),
            "nodes": bench.node_ids,
            "zenoh_rate_hz": state_rate_hz,
            "watchdog_s": self.watchdog,
            "ros_domain": (!self.no_ros2).then_some(self.ros_domain),
            "config": bench.config,
        });
        let options = NetOptions {
            gateway: self.name.clone(),
            state_rate_hz,
            loop_rate_hz: rate_hz,
            watchdog_s: self.watchdog,
            ros2: (!self.no_ros2).then(|| Ros2Options {
                domain: self.ros_domain,
                ..Ros2Options::default()
            }),
        };
        let net = NetServer::start(session, server, &bench.node_ids, effective, &options)
            .context("serving over zenoh")?;
        Ok(Some((net, at)))
    }
}
