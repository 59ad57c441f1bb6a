//! The fw 0.6 endpoints the emulated axis serves over SDO (RxSdo 0x004 read or write,
//! TxSdo 0x005 reply). The table is the sim's own, not a firmware release's: its ids are
//! chosen here, except the watchdog's, which are those of fw 0.6.11. `sim-node
//! --write-endpoints FILE` writes it in the layout of an ODrive `flat_endpoints.json`, for
//! the gateway's `--endpoints`.
//!
//! Some endpoints act on the emulation (the watchdog, the controller's gains and limits, the
//! input modes' filter bandwidth, ramp rate and inertia, the axis state, the bus voltage); the
//! others are only held, so that a configuration can be
//! read, changed and restored. A write is confirmed with a TxSdo carrying the value the
//! endpoint then holds, as fw 0.6.11 and later do; a write the endpoint refuses (read-only,
//! or a value out of range) leaves it as it was. An unknown endpoint is counted as a bad
//! frame.

use std::collections::BTreeMap;

use std::f64::consts::TAU;

use serde_json::json;

use super::controller::Tuning;
use crate::plant::DrivenJoint;

/// What an endpoint is bound to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Slot {
    /// `axis0.config.watchdog_timeout`, s.
    WatchdogTimeout,
    /// `axis0.config.enable_watchdog`.
    EnableWatchdog,
    /// `axis0.watchdog_feed` (function).
    WatchdogFeed,
    /// `save_configuration` (function): saves, then restarts.
    SaveConfiguration,
    /// The position gain, (turn/s)/turn.
    PosGain,
    /// The velocity gain, N·m/(turn/s).
    VelGain,
    /// The velocity integrator gain, N·m/turn.
    VelIntegratorGain,
    /// The velocity limit, turn/s.
    VelLimit,
    /// The current limit, A.
    CurrentLimit,
    /// POS_FILTER's bandwidth, 1/s.
    InputFilterBandwidth,
    /// VEL_RAMP's rate, turn/s².
    VelRampRate,
    /// The load inertia of the input modes' torque feed-forward, N·m/(turn/s²).
    Inertia,
    /// The axis state (read-only).
    CurrentState,
    /// The DC bus voltage, V (read-only).
    BusVoltage,
    /// The torque constant the drive converts with, N·m/A (read-only here: the sim's motor
    /// has the one its plant was configured with).
    TorqueConstant,
    /// The bandwidth of the velocity estimate (the encoder's PLL), rad/s: the plant's
    /// `sensors.velocity_filter_bandwidth_hz` at boot, retuned live by a write.
    EncoderBandwidth,
    /// A value only held, with its default (raw).
    Held(u32),
}

/// One endpoint of the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndpointDef {
    /// Its path.
    pub path: &'static str,
    /// Its id.
    pub id: u16,
    /// Its type, as endpoint files name them.
    pub kind: &'static str,
    /// `"r"`, `"rw"`, or `None` for a function.
    pub access: Option<&'static str>,
    /// What it is bound to.
    pub slot: Slot,
}

const fn value(
    path: &'static str,
    id: u16,
    kind: &'static str,
    access: &'static str,
    slot: Slot,
) -> EndpointDef {
    EndpointDef {
        path,
        id,
        kind,
        access: Some(access),
        slot,
    }
}

const fn function(path: &'static str, id: u16, slot: Slot) -> EndpointDef {
    EndpointDef {
        path,
        id,
        kind: "function",
        access: None,
        slot,
    }
}

/// Every endpoint the axis serves.
pub const TABLE: &[EndpointDef] = &[
    value("vbus_voltage", 1, "float", "r", Slot::BusVoltage),
    value("serial_number", 2, "uint64", "r", Slot::Held(0)),
    function("save_configuration", 3, Slot::SaveConfiguration),
    value(
        "config.dc_bus_overvoltage_trip_level",
        10,
        "float",
        "rw",
        Slot::Held(0x4260_0000),
    ), // 56.0
    value(
        "config.dc_bus_undervoltage_trip_level",
        11,
        "float",
        "rw",
        Slot::Held(0x4128_0000),
    ), // 10.5
    value(
        "can.config.baud_rate",
        20,
        "uint32",
        "rw",
        Slot::Held(1_000_000),
    ),
    value("can.config.protocol", 21, "uint8", "rw", Slot::Held(1)),
    value("axis0.current_state", 213, "uint8", "r", Slot::CurrentState),
    value(
        "axis0.config.watchdog_timeout",
        233,
        "float",
        "rw",
        Slot::WatchdogTimeout,
    ),
    value(
        "axis0.config.enable_watchdog",
        234,
        "bool",
        "rw",
        Slot::EnableWatchdog,
    ),
    value(
        "axis0.config.encoder_bandwidth",
        243,
        "float",
        "rw",
        Slot::EncoderBandwidth,
    ),
    value(
        "axis0.config.startup_closed_loop_control",
        240,
        "bool",
        "rw",
        Slot::Held(0),
    ),
    value(
        "axis0.config.can.heartbeat_msg_rate_ms",
        250,
        "uint32",
        "rw",
        Slot::Held(100),
    ),
    value(
        "axis0.config.can.encoder_msg_rate_ms",
        251,
        "uint32",
        "rw",
        Slot::Held(10),
    ),
    value(
        "axis0.config.motor.pole_pairs",
        260,
        "int32",
        "rw",
        Slot::Held(7),
    ),
    value(
        "axis0.config.motor.current_soft_max",
        261,
        "float",
        "rw",
        Slot::CurrentLimit,
    ),
    value(
        "axis0.config.motor.torque_constant",
        262,
        "float",
        "r",
        Slot::TorqueConstant,
    ),
    value(
        "axis0.controller.config.pos_gain",
        300,
        "float",
        "rw",
        Slot::PosGain,
    ),
    value(
        "axis0.controller.config.vel_gain",
        301,
        "float",
        "rw",
        Slot::VelGain,
    ),
    value(
        "axis0.controller.config.vel_integrator_gain",
        302,
        "float",
        "rw",
        Slot::VelIntegratorGain,
    ),
    value(
        "axis0.controller.config.vel_limit",
        303,
        "float",
        "rw",
        Slot::VelLimit,
    ),
    value(
        "axis0.controller.config.input_filter_bandwidth",
        304,
        "float",
        "rw",
        Slot::InputFilterBandwidth,
    ),
    value(
        "axis0.controller.config.vel_ramp_rate",
        305,
        "float",
        "rw",
        Slot::VelRampRate,
    ),
    value(
        "axis0.controller.config.inertia",
        306,
        "float",
        "rw",
        Slot::Inertia,
    ),
    function("axis0.watchdog_feed", 593, Slot::WatchdogFeed),
];

/// The endpoint with id `id`.
pub fn find(id: u16) -> Option<&'static EndpointDef> {
    TABLE.iter().find(|e| e.id == id)
}

/// The table in the layout of an ODrive `flat_endpoints.json`, for firmware `fw_version`
/// on hardware `hw_version`.
pub fn endpoint_file(fw_version: &str, hw_version: &str) -> String {
    let endpoints: serde_json::Map<String, serde_json::Value> = TABLE
        .iter()
        .map(|e| {
            let entry = match e.access {
                Some(access) => json!({"id": e.id, "type": e.kind, "access": access}),
                None => json!({"id": e.id, "type": e.kind, "inputs": [], "outputs": []}),
            };
            (e.path.to_owned(), entry)
        })
        .collect();
    let file = json!({"fw_version": fw_version, "hw_version": hw_version, "endpoints": endpoints});
    serde_json::to_string_pretty(&file).expect("JSON of plain values") + "\n"
}

/// The watchdog's settings, as the endpoints hold them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WatchdogSettings {
    /// Timeout, s.
    pub timeout_s: f32,
    /// Armed (in closed loop).
    pub enabled: bool,
}

/// What an SDO access did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SdoOutcome {
    /// Answer with this raw value (a read, or a write's confirmation).
    Reply(u32),
    /// The watchdog was fed; no answer.
    Fed,
    /// Save the configuration and restart; no answer.
    Save,
    /// No such endpoint.
    Unknown,
}

/// The axis state the endpoints read and write.
#[derive(Debug)]
pub struct Endpoints<'a> {
    /// The controller's gains and limits.
    pub tuning: &'a mut Tuning,
    /// The watchdog.
    pub watchdog: &'a mut WatchdogSettings,
    /// The held values, by id.
    pub held: &'a mut BTreeMap<u16, u32>,
    /// The axis state (raw).
    pub axis_state: u8,
    /// The DC bus voltage, V.
    pub bus_voltage_v: f64,
    /// The torque constant the drive converts with, N·m/A.
    pub kt_nm_per_a: f64,
    /// The joint, whose velocity estimate the encoder bandwidth tunes.
    pub plant: &'a mut DrivenJoint,
}

/// The held values at boot: each held endpoint's default.
pub fn held_defaults() -> BTreeMap<u16, u32> {
    TABLE
        .iter()
        .filter_map(|e| match e.slot {
            Slot::Held(raw) => Some((e.id, raw)),
            _ => None,
        })
        .collect()
}

fn float(x: f64) -> u32 {
    (x as f32).to_bits()
}

/// A float write's value, if it is finite and not negative.
fn non_negative(raw: u32) -> Option<f64> {
    let x = f32::from_bits(raw);
    (x.is_finite() && x >= 0.0).then_some(f64::from(x))
}

impl Endpoints<'_> {
    fn read(&self, def: &EndpointDef) -> u32 {
        let t = &self.tuning;
        match def.slot {
            Slot::WatchdogTimeout => self.watchdog.timeout_s.to_bits(),
            Slot::EnableWatchdog => u32::from(self.watchdog.enabled),
            Slot::PosGain => float(t.pos_gain_turn_s_per_turn),
            Slot::VelGain => float(t.vel_gain_nm_s_per_turn),
            Slot::VelIntegratorGain => float(t.vel_integrator_gain_nm_per_turn),
            Slot::VelLimit => float(t.vel_limit_turn_s),
            Slot::CurrentLimit => float(t.current_limit_a),
            Slot::InputFilterBandwidth => float(t.input_filter_bandwidth_per_s),
            Slot::VelRampRate => float(t.vel_ramp_rate_turn_s2),
            Slot::Inertia => float(t.inertia_nm_per_turn_s2),
            Slot::CurrentState => u32::from(self.axis_state),
            Slot::BusVoltage => float(self.bus_voltage_v),
            Slot::TorqueConstant => float(self.kt_nm_per_a),
            Slot::EncoderBandwidth => float(TAU * self.plant.velocity_bandwidth_hz()),
            Slot::Held(default) => self.held.get(&def.id).copied().unwrap_or(default),
            Slot::WatchdogFeed | Slot::SaveConfiguration => 0,
        }
    }

    fn write(&mut self, def: &EndpointDef, raw: u32) {
        if def.access != Some("rw") {
            return;
        }
        let t = &mut self.tuning;
        match def.slot {
            Slot::WatchdogTimeout => {
                if let Some(timeout_s) = non_negative(raw) {
                    self.watchdog.timeout_s = timeout_s as f32;
                }
            }
            Slot::EnableWatchdog => self.watchdog.enabled = raw & 0xFF != 0,
            Slot::PosGain => {
                t.pos_gain_turn_s_per_turn = non_negative(raw).unwrap_or(t.pos_gain_turn_s_per_turn)
            }
            Slot::VelGain => {
                t.vel_gain_nm_s_per_turn = non_negative(raw).unwrap_or(t.vel_gain_nm_s_per_turn)
            }
            Slot::VelIntegratorGain => {
                t.vel_integrator_gain_nm_per_turn =
                    non_negative(raw).unwrap_or(t.vel_integrator_gain_nm_per_turn)
            }
            Slot::VelLimit => t.vel_limit_turn_s = non_negative(raw).unwrap_or(t.vel_limit_turn_s),
            Slot::CurrentLimit => {
                t.current_limit_a = non_negative(raw).unwrap_or(t.current_limit_a)
            }
            Slot::InputFilterBandwidth => {
                t.input_filter_bandwidth_per_s =
                    non_negative(raw).unwrap_or(t.input_filter_bandwidth_per_s)
            }
            Slot::VelRampRate => {
                t.vel_ramp_rate_turn_s2 = non_negative(raw).unwrap_or(t.vel_ramp_rate_turn_s2)
            }
            Slot::Inertia => {
                t.inertia_nm_per_turn_s2 = non_negative(raw).unwrap_or(t.inertia_nm_per_turn_s2)
            }
            Slot::EncoderBandwidth => {
                // A bandwidth ≤ 0 or one the estimate cannot run at is refused by the plant.
                let rad_s = f64::from(f32::from_bits(raw));
                self.plant.set_velocity_bandwidth_hz(rad_s / TAU);
            }
            Slot::Held(_) => {
                self.held.insert(def.id, raw);
            }
            Slot::CurrentState
            | Slot::BusVoltage
            | Slot::TorqueConstant
            | Slot::WatchdogFeed
            | Slot::SaveConfiguration => {}
        }
    }

    /// An access with `opcode` (0 read, 1 write) to `endpoint_id` with the raw `value`.
    pub fn access(&mut self, opcode: u8, endpoint_id: u16, value: u32) -> SdoOutcome {
        let Some(def) = find(endpoint_id) else {
            return SdoOutcome::Unknown;
        };
        let write = opcode == 1;
        match def.slot {
            Slot::WatchdogFeed if write => SdoOutcome::Fed,
            Slot::SaveConfiguration if write => SdoOutcome::Save,
            Slot::WatchdogFeed | Slot::SaveConfiguration => SdoOutcome::Unknown,
            _ => {
                if write {
                    self.write(def, value);
                }
                SdoOutcome::Reply(self.read(def))
            }
        }
    }

    /// Every writable value, raw, by id: what a save keeps.
    pub fn snapshot(&self) -> BTreeMap<u16, u32> {
        TABLE
            .iter()
            .filter(|e| e.access == Some("rw"))
            .map(|e| (e.id, self.read(e)))
            .collect()
    }

    /// Writes back what [`Self::snapshot`] kept.
    pub fn apply(&mut self, saved: &BTreeMap<u16, u32>) {
        for (&id, &raw) in saved {
            if let Some(def) = find(id) {
                self.write(def, raw);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tuning() -> Tuning {
        Tuning {
            pos_gain_turn_s_per_turn: 20.0,
            vel_gain_nm_s_per_turn: 0.16,
            vel_integrator_gain_nm_per_turn: 0.32,
            vel_limit_turn_s: 10.0,
            current_limit_a: 20.0,
            input_filter_bandwidth_per_s: 2.0,
            vel_ramp_rate_turn_s2: 1.0,
            inertia_nm_per_turn_s2: 0.0,
        }
    }

    #[test]
    fn writes_act_or_are_held_and_are_confirmed_with_the_value_held() {
        let (mut t, mut w, mut held) = (
            tuning(),
            WatchdogSettings {
                timeout_s: 0.0,
                enabled: false,
            },
            held_defaults(),
        );
        let mut plant = DrivenJoint::single(crate::plant::PlantConfig::default(), 1).unwrap();
        let mut e = Endpoints {
            tuning: &mut t,
            watchdog: &mut w,
            held: &mut held,
            axis_state: 8,
            bus_voltage_v: 24.0,
            kt_nm_per_a: 0.0827,
            plant: &mut plant,
        };
        assert_eq!(
            e.access(1, 233, 0.1f32.to_bits()),
            SdoOutcome::Reply(0.1f32.to_bits())
        );
        assert_eq!(e.access(1, 234, 1), SdoOutcome::Reply(1));
        assert_eq!(
            e.access(1, 303, 2.5f32.to_bits()),
            SdoOutcome::Reply(2.5f32.to_bits())
        );
        assert_eq!(e.access(1, 250, 50), SdoOutcome::Reply(50));
        assert_eq!(
            e.access(1, 304, 25.0f32.to_bits()),
            SdoOutcome::Reply(25.0f32.to_bits())
        );
        // Refused: a negative limit, a read-only value.
        assert_eq!(
            e.access(1, 303, (-1.0f32).to_bits()),
            SdoOutcome::Reply(2.5f32.to_bits())
        );
        assert_eq!(e.access(1, 213, 1), SdoOutcome::Reply(8));
        assert_eq!(e.access(0, 1, 0), SdoOutcome::Reply(24.0f32.to_bits()));
        assert_eq!(
            e.access(1, 262, 0.1f32.to_bits()),
            SdoOutcome::Reply(0.0827f32.to_bits())
        );
        // The encoder bandwidth: 2π·160 Hz at boot; a write retunes the PLL, one ≤ 0 or
        // beyond what the PLL runs stably at its 20 kHz is refused.
        let boot = float(TAU * 160.0);
        assert_eq!(e.access(0, 243, 0), SdoOutcome::Reply(boot));
        assert_eq!(
            e.access(1, 243, 250.0f32.to_bits()),
            SdoOutcome::Reply(250.0f32.to_bits())
        );
        for refused in [0.0f32, -5.0, f32::NAN, 1e5] {
            assert_eq!(
                e.access(1, 243, refused.to_bits()),
                SdoOutcome::Reply(250.0f32.to_bits()),
                "{refused}"
            );
        }
        assert_eq!(e.access(1, 593, 0), SdoOutcome::Fed);
        assert_eq!(e.access(1, 3, 0), SdoOutcome::Save);
        assert_eq!(e.access(1, 999, 0), SdoOutcome::Unknown);
        let saved = e.snapshot();
        assert_eq!(saved[&250], 50);
        assert!(!saved.contains_key(&213), "read-only values are not saved");
        assert_eq!(w.timeout_s, 0.1);
        assert!(w.enabled);
        assert_eq!(t.vel_limit_turn_s, 2.5);
        assert_eq!(t.input_filter_bandwidth_per_s, 25.0);
        assert!((plant.velocity_bandwidth_hz() - 250.0 / TAU).abs() < 1e-9);
    }

    #[test]
    fn the_file_lists_every_endpoint_with_unique_ids() {
        let text = endpoint_file("0.6.10", "4.4.58");
        let j: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(j["fw_version"], "0.6.10");
        assert_eq!(j["endpoints"].as_object().unwrap().len(), TABLE.len());
        assert_eq!(j["endpoints"]["axis0.config.enable_watchdog"]["id"], 234);
        let mut ids: Vec<u16> = TABLE.iter().map(|e| e.id).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), TABLE.len());
    }
}
