//! `serve --foxglove`: the options of the live view in Foxglove, and starting it.

use std::net::SocketAddr;

use anyhow::Context;
use canjoint_foxglove::{DEFAULT_BIND, FoxgloveOptions, FoxgloveServer};
use canjoint_gateway::server::JointServer;
use clap::Args;

use crate::experiment::check_range;

/// The Foxglove options of `serve`.
#[derive(Debug, Clone, Args)]
pub struct FoxgloveArgs {
    /// Serve the joints live to Foxglove over its WebSocket protocol, at ADDR (default
    /// 127.0.0.1:8765; port 0: any free port). A non-loopback ADDR needs --foxglove-bind-any.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = DEFAULT_BIND)]
    pub foxglove: Option<SocketAddr>,
    /// Publish the channels at this rate, Hz.
    #[arg(long, value_name = "HZ", default_value_t = 50.0, requires = "foxglove")]
    pub foxglove_rate: f64,
    /// Let Foxglove clients send serve's JSON commands (on /canjoint/command) and set the
    /// joints' parameters; off, both are refused.
    #[arg(long, requires = "foxglove")]
    pub foxglove_commands: bool,
    /// Allow --foxglove an address other machines reach: anyone who can reach it sees the
    /// joints and, with --foxglove-commands, moves them.
    #[arg(long, requires = "foxglove")]
    pub foxglove_bind_any: bool,
}

impl FoxgloveArgs {
    /// Checks the options before any drive is brought up: the rate, and an address other
    /// machines reach only with `--foxglove-bind-any`.
    pub fn check(&self, rate_hz: f64) -> anyhow::Result<()> {
        let Some(bind) = self.foxglove else {
            return Ok(());
        };
        check_range("--foxglove-rate", self.foxglove_rate, 0.1, rate_hz, "Hz")?;
        if !bind.ip().is_loopback() && !self.foxglove_bind_any {
            anyhow::bail!(
                "--foxglove {bind}: not a loopback address; anyone who reaches it sees the joints \
                 (and, with --foxglove-commands, moves them): add --foxglove-bind-any to mean it"
            );
        }
        Ok(())
    }

    /// Starts the live view of `server`'s joints `nodes`, if `--foxglove`.
    pub fn start(
        &self,
        server: &JointServer,
        nodes: &[u8],
        rate_hz: f64,
    ) -> anyhow::Result<Option<FoxgloveServer>> {
        let Some(bind) = self.foxglove else {
            return Ok(None);
        };
        self.check(rate_hz)?;
        let options = FoxgloveOptions {
            bind,
            rate_hz: self.foxglove_rate,
            loop_rate_hz: rate_hz,
            commands: self.foxglove_commands,
        };
        let live = FoxgloveServer::start(server, nodes, &options)
            .with_context(|| format!("serving foxglove at {bind}"))?;
        Ok(Some(live))
    }
}
