//! What a run is asked to open, before anything is sent: the bus, the protocol as named, the
//! nodes and the resolved configuration. [`Setup::prepare`] makes it a [`Bench`]: it asks
//! the drives for their firmware and listens for another master first.

use canjoint_protocol::ProtocolChoice;
use canjoint_protocol::odrive::{Profile, UNADDRESSED_NODE};

use crate::Interrupt;
use crate::bus::{BusAndProbe, BusSpec};
use crate::config::GatewayConfig;
use crate::session::Endpoints;

use super::{Bench, RigError, RunOptions, Sends};

/// A run's request: where, which drives, with which configuration.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The bus (`sim`, a SocketCAN interface, `socketcand://…`).
    pub bus: BusSpec,
    /// The protocol as named: `odrive` asks each drive for its firmware.
    pub protocol: ProtocolChoice,
    /// The joints' node ids; empty: node 0, or an arm's joints.
    pub nodes: Vec<u8>,
    /// The configuration, read once (file, arm file and command-line overrides applied).
    pub config: GatewayConfig,
    /// How the runs are made.
    pub options: RunOptions,
}

impl Setup {
    /// A setup with the defaults of [`RunOptions::new`] around these four.
    pub fn new(
        bus: BusSpec,
        protocol: ProtocolChoice,
        nodes: Vec<u8>,
        config: GatewayConfig,
        interrupt: Interrupt,
    ) -> Self {
        Setup {
            bus,
            protocol,
            nodes,
            config,
            options: RunOptions::new(interrupt),
        }
    }

    /// The joints' node ids, checked: no id twice (one drive, one master), and in range for
    /// the protocol. Without any: node 0, or an arm's joints; with an arm, they must be the
    /// arm's joints.
    pub fn node_ids(&self) -> Result<Vec<u8>, RigError> {
        if let Some(arm) = &self.config.arm {
            let arm_nodes = arm.node_ids();
            if !self.nodes.is_empty() && self.nodes != arm_nodes {
                return Err(RigError::NotTheArmsNodes {
                    nodes: self.nodes.clone(),
                    arm_nodes,
                });
            }
            return Ok(arm_nodes);
        }
        if self.nodes.is_empty() {
            return Ok(vec![0]);
        }
        for (i, &node) in self.nodes.iter().enumerate() {
            if self.nodes[..i].contains(&node) {
                return Err(RigError::NodeTwice {
                    nodes: self.nodes.clone(),
                    node,
                });
            }
            if self.protocol.is_odrive() && node > UNADDRESSED_NODE {
                return Err(RigError::NodeOutOfRange { node });
            }
        }
        Ok(self.nodes.clone())
    }

    /// Whether every joint is on the embedded sim, as [`Bench::is_sim`] will say.
    pub fn is_sim(&self) -> bool {
        super::bench::is_sim(&self.config, &self.bus)
    }

    /// Where the joints are, as [`Bench::bus_names`] will say.
    pub fn bus_names(&self) -> String {
        super::bench::bus_names(&self.config, &self.bus)
    }

    /// Opens the bus as it is, with no drive asked anything (for a command that asks every
    /// drive on the bus itself, such as an enumeration).
    pub fn open_unprepared(&self) -> Result<BusAndProbe, RigError> {
        self.bench()?.open_bus(None)
    }

    /// Makes the bench: checks the configuration and the nodes, asks every ODrive joint for
    /// its firmware (a named firmware a drive contradicts is refused), checks the endpoint
    /// file against the firmware found, and listens for another master for what the caller
    /// `sends`. Nothing but firmware requests is sent before this returns.
    pub fn prepare(self, sends: Sends) -> Result<Bench, RigError> {
        self.config.validate("the run's configuration")?;
        let choice = self.protocol;
        let mut bench = self.bench()?;
        bench.detect_firmware(choice)?;
        if let Some(path) = &bench.config.drive.endpoints_file {
            // The watchdog's endpoint ids must be those of the firmware the drives run.
            let endpoints = Endpoints::load(path).map_err(RigError::Endpoints)?;
            for drive in bench
                .detected
                .iter()
                .filter(|d| d.profile() == Profile::Fw06)
            {
                endpoints
                    .check_drive(
                        drive.node,
                        &drive.firmware,
                        drive.hardware_version.as_deref(),
                    )
                    .map_err(RigError::Endpoints)?;
            }
        }
        bench.refuse_other_master(sends)?;
        Ok(bench)
    }

    /// The bench before its drives are asked: the protocol as far as it is known.
    fn bench(&self) -> Result<Bench, RigError> {
        let node_ids = self.node_ids()?;
        let protocol = self
            .config
            .arm
            .as_ref()
            .map_or(self.protocol, |arm| arm.protocol(self.protocol))
            .assumed();
        Ok(Bench {
            bus: self.bus.clone(),
            protocol,
            node_ids,
            config: self.config.clone(),
            options: self.options.clone(),
            detected: Vec::new(),
        })
    }
}
