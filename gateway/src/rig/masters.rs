//! Before a command sends anything: the bench's joints have no other master (see
//! [`OtherMaster`]), and no two of them would answer alike.

use canjoint_protocol::DriveProtocol;

use super::{Bench, RigError};
use crate::bus::listen_on;
use crate::session::{MitDialect, OTHER_MASTER_LISTEN_S, OtherMaster, Watched};

/// What a command sends to the drives, for [`Bench::refuse_other_master`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sends {
    /// Commands (runs, settings, recovery): every joint is listened for.
    Commands,
    /// Only requests for values (an ODrive's Get_* messages), which no drive obeys; a MIT
    /// motor has no such request (`status` commands it), so its joints are listened for.
    Requests,
    /// Nothing a drive acts on (`monitor` only listens): nothing to check.
    Nothing,
}

impl Bench {
    /// Listens for [`OTHER_MASTER_LISTEN_S`] before any command is sent (after the firmware
    /// detection, whose Get_Version requests no drive obeys and no master minds), and refuses,
    /// naming what it heard, when another host commands one of the bench's drives. Refuses
    /// too a bench whose Damiao motors could not be told apart (their replies carry the id's
    /// low four bits only). The embedded sim has no other host: nothing is listened for there.
    pub fn refuse_other_master(&self, sends: Sends) -> Result<(), RigError> {
        let mut joints = Vec::with_capacity(self.node_ids.len());
        for &node in &self.node_ids {
            // After the detection the bench knows each ODrive's firmware.
            let watched = match self.config.protocol_of(self.protocol, node) {
                DriveProtocol::Odrive(profile) => Watched::Odrive(profile),
                protocol => Watched::Mit(self.config.mit_dialect_of(protocol, node)?),
            };
            joints.push((node, watched));
        }
        refuse_damiao_aliases(&joints)?;
        joints.retain(|(_, w)| match sends {
            Sends::Commands => true,
            Sends::Requests => matches!(w, Watched::Mit(_)),
            Sends::Nothing => false,
        });
        if joints.is_empty() || self.is_sim() {
            return Ok(());
        }
        let watch = OtherMaster::new(joints);
        let (mut bus, _probe) = self.open_bus(None)?;
        let bus = bus.as_mut();
        let deadline_s = bus.now_s() + OTHER_MASTER_LISTEN_S;
        let heard = listen_on(
            bus,
            &self.options.interrupt,
            None,
            deadline_s,
            |_, timed| Ok::<_, RigError>(watch.heard(&timed.frame)),
        )?;
        match heard {
            None => Ok(()),
            Some(evidence) => Err(RigError::OtherMaster {
                bus: bus.describe(),
                evidence,
            }),
        }
    }
}

/// Damiao motors whose ids share their low four bits: their replies are the same.
fn refuse_damiao_aliases(joints: &[(u8, Watched)]) -> Result<(), RigError> {
    let damiao: Vec<u8> = joints
        .iter()
        .filter(|(_, w)| matches!(w, Watched::Mit(MitDialect::Damiao { .. })))
        .map(|(node, _)| *node)
        .collect();
    for (i, &a) in damiao.iter().enumerate() {
        if let Some(&b) = damiao[i + 1..].iter().find(|&&b| b & 0xF == a & 0xF) {
            return Err(RigError::DamiaoAlias { a, b });
        }
    }
    Ok(())
}
