//! The factories of a run: the drive sessions and the joint server's configuration, from a
//! resolved configuration, the joints' protocol and their nodes.

use canjoint_protocol::DriveProtocol;
use canjoint_protocol::mit::MitRanges;
use canjoint_protocol::odrive::Profile;

use crate::bus::Bus;
use crate::config::{
    ArmJoint, ArmSection, ConfigError, GatewayArm, GatewayArmJoint, GatewayConfig,
};
use crate::controller::Compensation;
use crate::model::SingleJoint;
use crate::server::{JointConfig, PacingConfig, ServerConfig, SharedArm};
use crate::session::{
    DriveSession, EndpointError, Endpoints, FeedbackMode, MitSession, MitSessionConfig,
    OdriveSession, OdriveSessionConfig, PositionGains,
};

/// ODrive encoder and Iq frames further apart than this many loop periods are of different
/// drive cycles: one of a cycle's frames lost pairs the other with its next-cycle partner
/// (about a period apart), while delivery jitter of a few tenths of a period still pairs.
const PAIR_WINDOW_PERIODS: f64 = 0.75;

/// Each node's single-joint model: `[model]`, or, in an arm, the joint seen alone (its own
/// inertia at the zero pose and its rotor, with its largest gravity torque), which the
/// supervisor's bounds and the drives' own position gains use.
fn joint_models(config: &GatewayConfig, node_ids: &[u8]) -> Vec<SingleJoint> {
    let arm_models = config.arm.as_ref().and_then(|arm| {
        arm.model()
            .ok()
            .map(|m| (arm.node_ids(), ArmSection::joint_equivalents(m.as_ref())))
    });
    node_ids
        .iter()
        .map(|node| {
            arm_models
                .as_ref()
                .and_then(|(ids, models)| ids.iter().position(|n| n == node).map(|i| models[i]))
                .unwrap_or(config.model)
        })
        .collect()
}

/// fw 0.5 has no endpoint access over CAN: what the gateway cannot check or set there.
fn warn_fw05_unchecked(node_id: u8, encoder_bandwidth_rad_s: Option<f64>, drive_closes_loop: bool) {
    tracing::warn!(
        node = node_id,
        "fw 0.5 reads no configuration over CAN: the drive's torque constant is not checked against [drive] kt_nm_per_a (compare axis0.motor.config.torque_constant in odrivetool)"
    );
    if let Some(bandwidth) = encoder_bandwidth_rad_s {
        tracing::warn!(
            node = node_id,
            "[drive] encoder_bandwidth_rad_s = {bandwidth} is not written on fw 0.5: set axis0.encoder.config.bandwidth in odrivetool and save the configuration"
        );
    }
    if drive_closes_loop {
        tracing::warn!(
            node = node_id,
            "fw 0.5 reads no gains over CAN: after the stop the drive's position loop keeps zero gains until it reboots with its saved configuration"
        );
    }
}

/// The MIT motor's kp and kd for the drive's own position loop: the gateway's PD
/// (`kp_nm_per_rad`, `kd_nm_s_per_rad`), each capped at the motor's 12-bit range, with a warning
/// where one is. (Slowing the whole PD until both fit, which keeps its damping ratio, tracked
/// worse on the simulated MIT joint: the loop is then far slower than the reference.)
fn mit_position_gains(
    node_id: u8,
    kp_nm_per_rad: f64,
    kd_nm_s_per_rad: f64,
    ranges: &MitRanges,
    drive_closes_loop: bool,
) -> (f32, f32) {
    let (kp_max, kd_max) = (f64::from(ranges.kp_max), f64::from(ranges.kd_max));
    let (kp, kd) = (kp_nm_per_rad.min(kp_max), kd_nm_s_per_rad.min(kd_max));
    if drive_closes_loop && (kp < kp_nm_per_rad || kd < kd_nm_s_per_rad) {
        tracing::warn!(
            node = node_id,
            "the position loop's kp = {kp_nm_per_rad:.1} N·m/rad, kd = {kd_nm_s_per_rad:.2} N·m·s/rad exceed the motor's ranges (kp ≤ {kp_max}, kd ≤ {kd_max}): the drive gets kp = {kp:.1}, kd = {kd:.2} and tracks with less damping than asked; lower [control] bandwidth_hz, or widen the ranges where the motor's firmware allows"
        );
    }
    (kp as f32, kd as f32)
}

/// One drive session per node for `protocol` on `bus`. `drive_closes_loop` sets the
/// drives' own position controllers up (ODrive POSITION mode, MIT kp/kd) instead of
/// torque passthrough.
pub fn sessions(
    config: &GatewayConfig,
    protocol: DriveProtocol,
    node_ids: &[u8],
    bus: &dyn Bus,
    drive_closes_loop: bool,
) -> Result<Vec<Box<dyn DriveSession>>, ConfigError> {
    let invalid = |key: &str, value: String, reason: String| ConfigError::Invalid {
        path: "command line".into(),
        key: key.into(),
        value,
        reason,
    };
    let gains = config.gains();
    let models = joint_models(config, node_ids);
    // fw 0.6 ODrives arm their watchdog, and have their torque constant checked, over the
    // endpoints of this file.
    let uses_fw06 = node_ids
        .iter()
        .any(|&n| config.protocol_of(protocol, n) == DriveProtocol::Odrive(Profile::Fw06));
    let (watchdog, kt_endpoint_id, bandwidth_id, gain_ids) = match (
        &config.drive.endpoints_file,
        uses_fw06,
    ) {
        (Some(path), true) => {
            let refused = |e: EndpointError| {
                invalid(
                    "drive.endpoints_file",
                    path.display().to_string(),
                    e.to_string(),
                )
            };
            let endpoints = Endpoints::load(path).map_err(refused)?;
            let ids = endpoints.watchdog().map_err(refused)?;
            let kt_id = endpoints.torque_constant_id();
            if kt_id.is_none() {
                tracing::warn!(
                    file = %path.display(),
                    "the endpoint file has no float axis0.config.motor.torque_constant: the drive's K_t is not checked against [drive] kt_nm_per_a"
                );
            }
            let bandwidth_id = match config.drive.encoder_bandwidth_rad_s {
                Some(_) => Some(endpoints.encoder_bandwidth_id().map_err(refused)?),
                None => None,
            };
            let gain_ids = match endpoints.gains() {
                Ok(ids) => Some(ids),
                Err(e) if drive_closes_loop => {
                    tracing::warn!(
                        "{e}: the drive's own gains are not read, so its position loop keeps zero gains after the stop until it reboots"
                    );
                    None
                }
                Err(_) => None,
            };
            (
                Some((ids, config.drive.watchdog_timeout_s)),
                kt_id,
                bandwidth_id,
                gain_ids,
            )
        }
        _ => (None, None, None, None),
    };
    if drive_closes_loop && uses_fw06 && config.drive.endpoints_file.is_none() {
        tracing::warn!(
            "no [drive] endpoints_file: the drive's own gains are not read, so its position loop keeps zero gains after the stop until it reboots with its saved configuration"
        );
    }
    if let (Some(bandwidth), true, None) = (
        config.drive.encoder_bandwidth_rad_s,
        uses_fw06,
        &config.drive.endpoints_file,
    ) {
        return Err(invalid(
            "drive.encoder_bandwidth_rad_s",
            canjoint_protocol::Shortest(bandwidth).to_string(),
            "a fw 0.6 drive takes it over CAN through its endpoint ids: set [drive] endpoints_file"
                .into(),
        ));
    }
    node_ids
        .iter()
        .zip(&models)
        .map(|(&node_id, model)| -> Result<Box<dyn DriveSession>, ConfigError> {
            let inertia_kg_m2 = model.total_inertia_kg_m2();
            let drive = config.drive_of(node_id);
            match config.protocol_of(protocol, node_id) {
                DriveProtocol::Odrive(profile) => {
                    if profile == Profile::Fw05 {
                        warn_fw05_unchecked(node_id, config.drive.encoder_bandwidth_rad_s, drive_closes_loop);
                    }
                    let feedback = match (config.drive.poll_feedback, bus.carries_remote_frames(), profile) {
                        (false, _, _) => FeedbackMode::Cyclic,
                        (true, true, _) => FeedbackMode::PollRtr,
                        (true, false, Profile::Fw05) => FeedbackMode::PollEmptyData,
                        (true, false, Profile::Fw06) => {
                            return Err(invalid(
                                "drive.poll_feedback",
                                "true".into(),
                                format!("{} carries no remote frames and fw 0.6 takes an empty data frame as a request for Get_Version only; use the drive's cyclic messages", bus.describe()),
                            ));
                        }
                    };
                    let config = OdriveSessionConfig {
                        profile,
                        node_id,
                        bus: bus.bus_index_of(node_id),
                        units: drive.units,
                        current_limit_a: drive.current_limit_a,
                        vel_limit_rad_s: config.drive.vel_limit_rad_s,
                        heartbeat_timeout_s: config.drive.heartbeat_timeout_s,
                        feedback,
                        position_gains: drive_closes_loop.then_some(PositionGains {
                            kp_per_s2: gains.kp_per_s2,
                            kd_per_s: gains.kd_per_s,
                            inertia_kg_m2,
                            bandwidth_hz: config.control.bandwidth_hz,
                        }),
                        watchdog: watchdog.filter(|_| profile == Profile::Fw06),
                        kt_endpoint_id: kt_endpoint_id.filter(|_| profile == Profile::Fw06),
                        pair_window_s: PAIR_WINDOW_PERIODS / config.control.rate_hz,
                        encoder_bandwidth: bandwidth_id
                            .filter(|_| profile == Profile::Fw06)
                            .zip(config.drive.encoder_bandwidth_rad_s.map(|b| b as f32)),
                        gain_endpoints: gain_ids.filter(|_| profile == Profile::Fw06),
                    };
                    Ok(Box::new(OdriveSession::new(config).map_err(|e| {
                        invalid("node id", node_id.to_string(), e.to_string())
                    })?))
                }
                protocol @ (DriveProtocol::Mit | DriveProtocol::Damiao) => {
                    let dialect = config.mit_dialect_of(protocol, node_id)?;
                    let ranges = config.mit_ranges_of(node_id)?;
                    let position_gains = mit_position_gains(
                        node_id,
                        inertia_kg_m2 * gains.kp_per_s2,
                        inertia_kg_m2 * gains.kd_per_s,
                        &ranges,
                        drive_closes_loop,
                    );
                    let config = MitSessionConfig {
                        motor_id: node_id,
                        bus: bus.bus_index_of(node_id),
                        ranges,
                        position_gains,
                        zero_on_start: config.mit.zero_on_start,
                        reply_timeout_s: config.drive.heartbeat_timeout_s,
                        dialect,
                    };
                    Ok(Box::new(MitSession::new(config).map_err(|e| {
                        invalid("node id", node_id.to_string(), e.to_string())
                    })?))
                }
                other => Err(invalid(
                    "protocol",
                    other.to_string(),
                    "no session for this protocol".into(),
                )),
            }
        })
        .collect()
}

/// The joint server's configuration for `node_ids`, with the compensation and K_μ of
/// `[control]` (observer compensation by default).
pub fn server_config(
    config: &GatewayConfig,
    node_ids: &[u8],
    drive_closes_loop: bool,
) -> ServerConfig {
    let arm_joint = |node_id: u8| {
        config
            .arm
            .as_ref()
            .and_then(|arm| arm.joints.iter().find(|j| j.node == node_id))
    };
    let joint = |(node_id, model): (u8, SingleJoint)| JointConfig {
        node_id,
        model,
        gains: config.gains(),
        compensation: Compensation::Observer,
        k_mu_per_s: config.control.k_mu_per_s,
        reversal_k_mu_per_s: config.control.k_mu_reversal_per_s,
        reversal_window_s: config.control.reversal_window_s,
        friction_model: config.friction_model,
        dual_encoder: config.control.dual_encoder,
        drive_closes_loop,
        setpoint_lead_s: config
            .control
            .setpoint_lead_s
            .unwrap_or(0.5 / config.control.rate_hz),
        // Checked on load: a joint's own keys over `[limits]` always make bounds.
        limits: arm_joint(node_id)
            .and_then(|j| j.limits(&config.limits).ok())
            .unwrap_or(config.limits),
        mounting: arm_joint(node_id)
            .map(ArmJoint::mounting)
            .unwrap_or_default(),
        collision: config.collision_settings(),
    };
    let models = joint_models(config, node_ids);
    ServerConfig {
        rate_hz: config.control.rate_hz,
        bandwidth_hz: config.control.bandwidth_hz,
        idle: config.server.idle,
        pacing: PacingConfig {
            max_missed_cycles: config.control.max_missed_cycles,
            overrun_window_cycles: config.control.overrun_window_cycles,
            overrun_max_fraction: config.control.overrun_max_fraction,
        },
        bitrate_bit_s: config.control.bitrate_bit_s,
        stop_timeout_s: config.control.stop_timeout_s,
        joints: node_ids.iter().copied().zip(models).map(joint).collect(),
        arm: config
            .arm
            .as_ref()
            .filter(|arm| arm.node_ids() == node_ids)
            .and_then(|arm| arm.model().ok())
            .map(SharedArm),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mit_pd_beyond_the_motors_ranges_is_capped_gain_by_gain() {
        let ranges = MitRanges::custom(12.5, 65.0, 18.0, 500.0, 5.0).unwrap();
        assert_eq!(
            mit_position_gains(1, 100.0, 2.0, &ranges, true),
            (100.0, 2.0)
        );
        // 10 Hz, critically damped, on 0.3 kg·m²: both over the 500 / 5 of the default ranges.
        assert_eq!(
            mit_position_gains(1, 1184.4, 37.7, &ranges, true),
            (ranges.kp_max, ranges.kd_max)
        );
        assert_eq!(
            mit_position_gains(1, 100.0, 37.7, &ranges, false),
            (100.0, ranges.kd_max)
        );
    }
}
