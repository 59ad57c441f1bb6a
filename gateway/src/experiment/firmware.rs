//! Which firmware each ODrive on the bench runs, found out before anything is sent that the
//! two firmwares read differently. fw 0.6 and fw 0.5 share command ids with other meanings
//! (0x00, 0x03–0x06, 0x15, 0x19, 0x1C/0x1D) and lay their heartbeats out differently, so a
//! wrong guess would misread every state and error. `--protocol odrive` asks the drives;
//! a named profile (`odrive-0.6`, `odrive-0.5`) is checked against them, and refused, naming
//! both, where a drive contradicts it.

use canjoint_protocol::odrive::Profile;
use canjoint_protocol::{DriveProtocol, ProtocolChoice};

use super::bench::{Bench, RigError};
use crate::bus::{Bus, listen_on};
use crate::session::{DetectedDrive, FirmwareDetection, SILENT_HEARTBEATS};

/// The longest a detection waits, s: a fw 0.6 drive answers at once, a fw 0.5 one is told by
/// three heartbeats, 0.3 s at its default 10 Hz.
pub const DETECT_TIMEOUT_S: f64 = 1.5;

/// One ODrive joint to detect.
struct Asked {
    node: u8,
    choice: ProtocolChoice,
    bus: u8,
    detection: FirmwareDetection,
}

impl Bench {
    /// Makes every joint's protocol certain: asks each ODrive joint (`choice` is `--protocol`,
    /// a joint of an arm may name its own) for `Get_Version`, sets the profile of the firmware
    /// it runs, and returns what was found. A named profile that a drive contradicts, and a
    /// drive that cannot be told, are refused before any motion. MIT joints are left as
    /// they are.
    pub fn detect_firmware(
        &mut self,
        choice: ProtocolChoice,
    ) -> Result<Vec<DetectedDrive>, RigError> {
        self.protocol = choice.assumed();
        let choices: Vec<(u8, ProtocolChoice)> = self
            .node_ids
            .iter()
            .map(|&node| (node, self.config.protocol_choice_of(choice, node)))
            .filter(|(_, c)| c.is_odrive())
            .collect();
        if choices.is_empty() {
            return Ok(Vec::new());
        }
        let (mut bus, _probe) = self.open_bus(None)?;
        let bus = bus.as_mut();
        let mut asked: Vec<Asked> = choices
            .into_iter()
            .map(|(node, choice)| Asked {
                node,
                choice,
                bus: bus.bus_index_of(node),
                detection: FirmwareDetection::new(node).firmware_only(),
            })
            .collect();
        let rtr = bus.carries_remote_frames();
        for a in &mut asked {
            let request = a.detection.request(rtr).map_err(refused)?;
            bus.send(&request)?;
        }
        let deadline_s = bus.now_s() + DETECT_TIMEOUT_S;
        listen_on(bus, &self.interrupt, None, deadline_s, |bus, timed| {
            for a in asked.iter_mut().filter(|a| a.bus == timed.bus) {
                a.detection.on_frame(&timed.frame);
                if let Some(again) = a.detection.follow_up() {
                    bus.send(&again.map_err(refused)?)?;
                }
            }
            Ok::<_, RigError>(
                asked
                    .iter()
                    .all(|a| a.detection.outcome().is_some())
                    .then_some(()),
            )
        })?;
        let mut found = Vec::with_capacity(asked.len());
        for a in &asked {
            let drive = finding(a, bus)?;
            let protocol = DriveProtocol::Odrive(drive.profile());
            match &mut self.config.arm {
                Some(arm) => arm.set_joint_protocol(a.node, protocol),
                None => self.protocol = protocol,
            }
            found.push(drive);
        }
        if self.config.arm.is_none() {
            if let Some(other) = found.iter().find(|d| d.profile() != found[0].profile()) {
                return Err(RigError::Refused(format!(
                    "nodes {} ({}) and {} ({}) are both on {}: the drives on one bus must speak one protocol",
                    found[0].node,
                    found[0].protocol,
                    other.node,
                    other.protocol,
                    bus.describe()
                )));
            }
        }
        Ok(found)
    }
}

/// What one detection says, held against what was asked for.
fn finding(a: &Asked, bus: &dyn Bus) -> Result<DetectedDrive, RigError> {
    let on = bus.bus_of(a.node);
    let named = a.choice.assumed().odrive_profile();
    let drive = match (a.detection.outcome(), a.choice) {
        (Some(drive), _) => drive,
        // A named fw 0.5 needs no third heartbeat: only a version reply contradicts it.
        (None, ProtocolChoice::Known(DriveProtocol::Odrive(Profile::Fw05)))
            if a.detection.heartbeats_after() > 0 =>
        {
            DetectedDrive::fw05(a.node)
        }
        (None, _) if a.detection.heartbeats_after() == 0 => {
            return Err(RigError::NoAnswer(format!(
                "node {} silent on {on}: no Get_Version reply and no heartbeat within {DETECT_TIMEOUT_S} s (is it powered, and on this bus as node {}?)",
                a.node, a.node
            )));
        }
        (None, _) => {
            return Err(RigError::NoAnswer(format!(
                "node {} on {on}: firmware unknown: no Get_Version reply, and {} of the {SILENT_HEARTBEATS} heartbeats that tell fw 0.5 within {DETECT_TIMEOUT_S} s; a fw 0.5 drive with a slow heartbeat needs --protocol odrive-0.5",
                a.node,
                a.detection.heartbeats_after()
            )));
        }
    };
    match named {
        Some(profile) if a.choice != ProtocolChoice::DetectOdrive && profile != drive.profile() => {
            Err(RigError::Refused(format!(
                "--protocol {profile}: node {} on {on} runs fw {} ({}), which {profile} would misread; use --protocol {}, or odrive to detect it",
                a.node,
                drive.firmware,
                evidence(&drive),
                drive.protocol
            )))
        }
        _ => Ok(drive),
    }
}

/// How a finding was made, for a refusal.
fn evidence(drive: &DetectedDrive) -> String {
    match drive.profile() {
        Profile::Fw06 => "it answered Get_Version".into(),
        Profile::Fw05 => {
            format!("it sent {SILENT_HEARTBEATS} heartbeats and no answer to Get_Version")
        }
    }
}

fn refused(e: canjoint_protocol::ProtocolError) -> RigError {
    RigError::Refused(e.to_string())
}
