//! Whether the bus can carry the joints: checked before the loop starts, with the loop's own
//! frames, and after listening to the bus, with the drives' own traffic.
//!
//! - The loop's frames per cycle (each session's [`cycle_frames`]) at the rate must fit the
//!   bus with the stuffing random data needs (CAN FD frames with their data phase at the data
//!   bitrate; loads are in time on the wire, quoted in bits at the nominal bitrate); the refusal names the highest rate that
//!   keeps them under [`WARN_PCT`] at worst-case stuffing, which leaves room for heartbeats and
//!   other traffic (and, where that rate's delay needs it, a bandwidth that fits). Above
//!   [`WARN_PCT`] at worst case it warns.
//! - The wire is part of the loop's delay. In the worst case a joint's feedback waits behind
//!   every other frame of the cycle, and its command again: twice the cycle's worst-case wire
//!   time, with half a period of sample-and-hold and the current loop, must stay within the
//!   delay budget of the control bandwidth ([`delay_budget_s`], 30° of phase margin).
//! - Measured: what the drives send on their own (cyclic feedback, heartbeats) while the
//!   gateway listens before the bring-up, plus the loop's commands, must fit too.
//!
//! [`cycle_frames`]: crate::session::DriveSession::cycle_frames

use canjoint_protocol::wire::{Stuffing, WireFrame, frame_bits};

use super::supervisor::{CURRENT_LOOP_DELAY_S, delay_budget_s};
use crate::bus::Bus;
use crate::session::{DriveSession, Fault};

/// One bus of the server and the load its joints' cycle puts on it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BusLoad {
    /// The bus, e.g. `can0` or `socketcand://127.0.0.1:29536/can1`.
    pub bus: String,
    /// Its index, as its frames' [`TimedFrame::bus`](canjoint_protocol::TimedFrame::bus) says.
    pub index: u8,
    /// The drives on it.
    pub nodes: Vec<u8>,
    /// The loop's frames per cycle at the rate, % of the bitrate at worst-case stuffing.
    pub planned_load_pct: f64,
    /// Every frame sent or received on it during the run (listening, bring-up and stop
    /// included), % of the bitrate at worst-case stuffing (`None` before a run has measured
    /// it).
    pub measured_load_pct: Option<f64>,
}

/// Each bus of `bus` that carries one of `sessions`' drives, in the sessions' order, with the
/// load the loop's frames at `rate_hz` put on it, or why it cannot carry them (see
/// `check_loop`).
pub fn plan(
    bus: &dyn Bus,
    sessions: &[Box<dyn DriveSession>],
    rate_hz: f64,
    bandwidth_hz: f64,
    bitrate_bit_s: f64,
    data_bitrate_bit_s: f64,
) -> Vec<Result<BusLoad, BusLoadRefused>> {
    let mut planned: Vec<(String, Result<BusLoad, BusLoadRefused>)> = Vec::new();
    for session in sessions {
        let name = bus.bus_of(session.node_id());
        if planned.iter().any(|(b, _)| *b == name) {
            continue;
        }
        let on_it: Vec<&dyn DriveSession> = sessions
            .iter()
            .filter(|s| bus.bus_of(s.node_id()) == name)
            .map(|s| s.as_ref())
            .collect();
        let rates = (bitrate_bit_s, data_bitrate_bit_s);
        let load = check_loop(&name, &on_it, rate_hz, bandwidth_hz, rates).map(|pct| BusLoad {
            bus: name.clone(),
            index: bus.bus_index_of(session.node_id()),
            nodes: on_it.iter().map(|s| s.node_id()).collect(),
            planned_load_pct: pct,
            measured_load_pct: None,
        });
        planned.push((name, load));
    }
    planned.into_iter().map(|(_, load)| load).collect()
}

/// Why a bus cannot carry its joints' cycle; the message names the figures and what to change.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BusLoadRefused {
    /// The cycle's frames need more than the bitrate.
    #[error(
        "{bus}: {joints} joints at {rate_hz} Hz need {:.0} kbit/s on the bus (typical bit stuffing, {:.0} % of it), more than its {:.0} kbit/s: lower `[control] rate_hz` to at most {rate_fit_hz:.0} Hz{}, or spread the joints over more buses",
        .need_bit_s / 1e3,
        100.0 * .need_bit_s / .bitrate_bit_s,
        .bitrate_bit_s / 1e3,
        and_bandwidth(*.bandwidth_fit_hz)
    )]
    Bitrate {
        /// The bus.
        bus: String,
        /// The joints on it.
        joints: usize,
        /// The loop rate, Hz.
        rate_hz: f64,
        /// What the cycle's frames need at the rate with typical bit stuffing, bit/s.
        need_bit_s: f64,
        /// The bus's bitrate, bit/s.
        bitrate_bit_s: f64,
        /// The highest rate that keeps them under [`WARN_PCT`] at worst-case stuffing, Hz.
        rate_fit_hz: f64,
        /// The bandwidth whose delay budget that rate keeps, Hz, where the configured one is
        /// too high for it.
        bandwidth_fit_hz: Option<f64>,
    },
    /// The cycle's wire time leaves the loop without phase margin.
    #[error(
        "{bus}: {joints} joints at {rate_hz} Hz: the cycle's frames take up to {:.2} ms on the wire, each way; with half a period of sampling the loop's delay reaches {:.2} ms, more than the {:.2} ms that {bandwidth_hz} Hz of control bandwidth tolerates: lower `[control] bandwidth_hz` to at most {bandwidth_fit_hz:.1} Hz, raise the rate, or spread the joints over more buses",
        .wire_s * 1e3,
        .delay_s * 1e3,
        .budget_s * 1e3
    )]
    WireDelay {
        /// The bus.
        bus: String,
        /// The joints on it.
        joints: usize,
        /// The loop rate, Hz.
        rate_hz: f64,
        /// The cycle's frames on the wire at worst-case stuffing, s.
        wire_s: f64,
        /// The loop's delay with them, s.
        delay_s: f64,
        /// The delay budget of the bandwidth, s.
        budget_s: f64,
        /// The control bandwidth, Hz.
        bandwidth_hz: f64,
        /// The bandwidth whose delay budget holds that delay, Hz.
        bandwidth_fit_hz: f64,
    },
}

impl BusLoadRefused {
    /// The bus that cannot carry its joints.
    pub fn bus(&self) -> &str {
        match self {
            BusLoadRefused::Bitrate { bus, .. } | BusLoadRefused::WireDelay { bus, .. } => bus,
        }
    }
}

fn and_bandwidth(bandwidth_fit_hz: Option<f64>) -> String {
    bandwidth_fit_hz.map_or_else(String::new, |hz| {
        format!(" and `[control] bandwidth_hz` to at most {hz:.1} Hz")
    })
}

/// Bus load above which the loop warns, % (worst-case stuffing).
pub const WARN_PCT: f64 = 90.0;
/// How long the gateway listens to the bus before a bring-up, s.
pub const LISTEN_S: f64 = 0.1;

/// The loop's own frames on `bus` (the sessions of its joints): refused (with the reason) if
/// the bus cannot carry them or their wire time leaves the loop without phase margin; a warning
/// if they load it above [`WARN_PCT`]. The load at worst-case stuffing, %, when they fit.
fn check_loop(
    bus: &str,
    sessions: &[&dyn DriveSession],
    rate_hz: f64,
    bandwidth_hz: f64,
    (bitrate_bit_s, data_bitrate_bit_s): (f64, f64),
) -> Result<f64, BusLoadRefused> {
    let frames: Vec<WireFrame> = sessions.iter().flat_map(|s| s.cycle_frames()).collect();
    // Time on the wire, in bits at the nominal rate.
    let bits = |stuffing| -> f64 {
        frames
            .iter()
            .map(|f| f.duration_s(stuffing, bitrate_bit_s, data_bitrate_bit_s) * bitrate_bit_s)
            .sum()
    };
    let (typical_bits, worst_bits) = (bits(Stuffing::Typical), bits(Stuffing::Worst));
    let joints = sessions.len();
    let wire_s = worst_bits / bitrate_bit_s;
    let budget_s = delay_budget_s(bandwidth_hz);
    let delay_at = |rate_hz: f64| 0.5 / rate_hz + CURRENT_LOOP_DELAY_S + 2.0 * wire_s;
    // The bandwidth whose delay budget holds the delay at `rate_hz` (the budget is ∝ 1/f_bw).
    let bandwidth_fit =
        |rate_hz: f64| (bandwidth_hz * budget_s / delay_at(rate_hz) * 10.0).floor() / 10.0;
    if typical_bits * rate_hz > bitrate_bit_s {
        let rate_fit = (WARN_PCT / 100.0 * bitrate_bit_s / worst_bits).floor();
        return Err(BusLoadRefused::Bitrate {
            bus: bus.to_owned(),
            joints,
            rate_hz,
            need_bit_s: typical_bits * rate_hz,
            bitrate_bit_s,
            rate_fit_hz: rate_fit,
            bandwidth_fit_hz: (delay_at(rate_fit) > budget_s).then(|| bandwidth_fit(rate_fit)),
        });
    }
    let delay_s = delay_at(rate_hz);
    if delay_s > budget_s {
        return Err(BusLoadRefused::WireDelay {
            bus: bus.to_owned(),
            joints,
            rate_hz,
            wire_s,
            delay_s,
            budget_s,
            bandwidth_hz,
            bandwidth_fit_hz: bandwidth_fit(rate_hz),
        });
    }
    let load_pct = 100.0 * worst_bits * rate_hz / bitrate_bit_s;
    if load_pct > WARN_PCT {
        tracing::warn!(
            "{bus}: the control loop alone loads the bus to {load_pct:.0} % of {:.0} kbit/s at worst-case bit stuffing: frames will queue and feedback arrive late",
            bitrate_bit_s / 1e3
        );
    }
    Ok(load_pct)
}

/// The drives' own traffic, `drive_frames_per_s` as measured, plus the loop's commands.
pub(crate) fn check_measured(
    drive_frames_per_s: f64,
    joints: usize,
    rate_hz: f64,
    bitrate_bit_s: f64,
) -> Result<(), Fault> {
    let loop_frames_per_s = rate_hz * joints as f64;
    let bits_per_s = (drive_frames_per_s + loop_frames_per_s) * frame_bits(8, Stuffing::Typical);
    let load_pct = 100.0 * bits_per_s / bitrate_bit_s;
    if load_pct > 100.0 {
        return Err(Fault::BusOverloaded {
            drive_frames_per_s,
            loop_frames_per_s,
            load_pct,
            bitrate_kbit_s: bitrate_bit_s / 1e3,
        });
    }
    Ok(())
}
