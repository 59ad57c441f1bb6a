//! A joint server on the embedded sim (real time) served over Zenoh on a free loopback port,
//! and clients of it.

#![allow(dead_code)]

use std::path::Path;
use std::time::{Duration, Instant};

use canjoint_gateway::Interrupt;
use canjoint_gateway::bus::BusSpec;
use canjoint_gateway::config::GatewayConfig;
use canjoint_gateway::rig::{Sends, Setup};
use canjoint_gateway::server::{JointServer, Outcome};
use canjoint_protocol::ProtocolChoice;
use canjoint_zenoh::config::{Mode, session_config};
use canjoint_zenoh::remote::Remote;
use canjoint_zenoh::{NetOptions, NetServer, Ros2Options, StateMessage};
use zenoh::Wait;

/// The gateway's name in these tests.
pub const GATEWAY: &str = "test";
/// The watchdog of streamed setpoints, s.
pub const WATCHDOG_S: f64 = 0.2;

/// A free TCP port on 127.0.0.1 (bound and released: another process could take it first,
/// which would fail the test loudly, never silently).
pub fn free_endpoint() -> String {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    format!(
        "tcp/127.0.0.1:{}",
        listener.local_addr().expect("addr").port()
    )
}

/// What [`Served`] serves: gateway [`GATEWAY`], the default ROS 2 topics on domain 0.
pub fn net_options(state_rate_hz: f64, loop_rate_hz: f64) -> NetOptions {
    NetOptions {
        gateway: GATEWAY.into(),
        state_rate_hz,
        loop_rate_hz,
        watchdog_s: WATCHDOG_S,
        ros2: Some(Ros2Options::default()),
    }
}

/// A served joint server.
pub struct Served {
    pub server: Option<JointServer>,
    pub net: Option<NetServer>,
    pub endpoint: String,
}

impl Served {
    /// Nodes `nodes` on the embedded sim, served at `state_rate_hz` with `zenoh_config` (a
    /// JSON5 file) if given.
    pub fn start(nodes: &[u8], state_rate_hz: f64, zenoh_config: Option<&Path>) -> Self {
        let mut setup = Setup::new(
            BusSpec::Sim,
            ProtocolChoice::DetectOdrive,
            nodes.to_vec(),
            GatewayConfig::default(),
            Interrupt::new(),
        );
        setup.options.sim.real_time = true;
        let bench = setup.prepare(Sends::Commands).expect("bench");
        let server = bench.serve(bench.server_builder(false)).expect("server");
        let config = &bench.config;
        let endpoint = free_endpoint();
        let session_config = session_config(
            Mode::Router,
            zenoh_config,
            std::slice::from_ref(&endpoint),
            &[],
        )
        .expect("config");
        let session = zenoh::open(session_config).wait().expect("zenoh session");
        let options = net_options(state_rate_hz, config.control.rate_hz);
        let net = NetServer::start(
            session,
            &server,
            nodes,
            serde_json::json!({"nodes": nodes}),
            &options,
        )
        .expect("net server");
        Served {
            server: Some(server),
            net: Some(net),
            endpoint,
        }
    }

    /// A client; `zenoh_config` adds a JSON5 file (credentials).
    pub fn client_with(&self, zenoh_config: Option<&Path>) -> Remote {
        let config = session_config(
            Mode::Client,
            zenoh_config,
            &[],
            std::slice::from_ref(&self.endpoint),
        )
        .expect("client config");
        Remote::connect(config, GATEWAY).expect("connect")
    }

    /// A client.
    pub fn client(&self) -> Remote {
        self.client_with(None)
    }

    /// Shuts the server down and closes the network side.
    pub fn stop(mut self) -> Outcome {
        let outcome = self.server.take().expect("running").shutdown();
        self.net.take().expect("running").close();
        outcome
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        if let Some(server) = self.server.take() {
            let _ = server.shutdown();
        }
        if let Some(net) = self.net.take() {
            net.close();
        }
    }
}

/// The first state of `node` that satisfies `wanted`, within `limit`.
pub fn wait_state(
    remote: &Remote,
    node: u8,
    limit: Duration,
    what: &str,
    wanted: impl Fn(&StateMessage) -> bool,
) -> StateMessage {
    let states = remote.states(node).expect("subscribe");
    let give_up = Instant::now() + limit;
    while Instant::now() < give_up {
        if let Some(state) = states.next(Duration::from_millis(50)).expect("state") {
            if wanted(&state) {
                return state;
            }
        }
    }
    panic!("no state of node {node} within {limit:?}: {what}");
}
