//! Which firmware each ODrive on the bench runs, found out before anything is sent that the
//! two firmwares read differently. fw 0.6 and fw 0.5 share command ids with other meanings
//! (0x00, 0x03–0x06, 0x15, 0x19, 0x1C/0x1D) and lay their heartbeats out differently, so a
//! wrong guess would misread every state and error. `--protocol odrive` asks the drives;
//! a named profile (`odrive-0.6`, `odrive-0.5`) is checked against them, and refused, naming
//! both, where a drive contradicts it.

use canjoint_protocol::odrive::Profile;
use canjoint_protocol::{DriveProtocol, ProtocolChoice};

use super::{Bench, RigError};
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
    pub(super) fn detect_firmware(&mut self, choice: ProtocolChoice) -> Result<(), RigError> {
        self.protocol = choice.assumed();
        let choices: Vec<(u8, ProtocolChoice)> = self
            .node_ids
            .iter()
            .map(|&node| (node, self.config.protocol_choice_of(choice, node)))
            .filter(|(_, c)| c.is_odrive())
            .collect();
        if choices.is_empty() {
            return Ok(());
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
            let request = a.detection.request(rtr)?;
            bus.send(&request)?;
        }
        let deadline_s = bus.now_s() + DETECT_TIMEOUT_S;
        listen_on(
            bus,
            &self.options.interrupt,
            None,
            deadline_s,
            |bus, timed| {
                for a in asked.iter_mut().filter(|a| a.bus == timed.bus) {
                    a.detection.on_frame(&timed.frame);
                    if let Some(again) = a.detection.follow_up() {
                        bus.send(&again?)?;
                    }
                }
                Ok::<_, RigError>(
                    asked
                        .iter()
                        .all(|a| a.detection.outcome().is_some())
                        .then_some(()),
                )
            },
        )?;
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
                return Err(RigError::MixedFirmware {
                    node: found[0].node,
                    protocol: found[0].protocol,
                    other: other.node,
                    other_protocol: other.protocol,
                    bus: bus.describe(),
                });
            }
        }
        self.detected = found;
        Ok(())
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
            return Err(RigError::DriveSilent {
                node: a.node,
                bus: on,
            });
        }
        (None, _) => {
            return Err(RigError::FirmwareUnknown {
                node: a.node,
                bus: on,
                heartbeats: a.detection.heartbeats_after(),
            });
        }
    };
    match named {
        Some(profile) if a.choice != ProtocolChoice::DetectOdrive && profile != drive.profile() => {
            Err(RigError::FirmwareContradicted {
                named: profile,
                node: a.node,
                bus: on,
                runs: drive.profile(),
                firmware: drive.firmware,
                found: drive.protocol,
            })
        }
        _ => Ok(drive),
    }
}

/// How a drive running `profile` was found to, for a refusal.
pub(super) fn evidence(profile: Profile) -> String {
    match profile {
        Profile::Fw06 => "it answered Get_Version".into(),
        Profile::Fw05 => {
            format!("it sent {SILENT_HEARTBEATS} heartbeats and no answer to Get_Version")
        }
    }
}
