//! Benchmark equipment: the floor of the wire-latency benchmark (`scripts/bench/wire_latency.sh
//! --loops floor`), a receive→send echo over the gateway's socketcand adapter.
//!
//! ```text
//! cargo run --release -p canjoint-gateway --example wire_floor -- PORT [DURATION_S]
//! ```
//!
//! Connects to the socketcand server on `127.0.0.1:PORT` (channel `vcan0`) with
//! [`SocketcandBus`], brings ODrive fw 0.6 node 0 to closed-loop torque control the way
//! `scripts/bench/peer_loop.py` does (a heartbeat, Clear_Errors, Set_Controller_Mode TORQUE +
//! PASSTHROUGH, Set_Limits, Set_Axis_State CLOSED_LOOP_CONTROL confirmed by a heartbeat at
//! least 10 ms after the request, a zero torque), then for `DURATION_S` seconds (default 10)
//! answers every cycle: once the cycle's Get_Encoder_Estimates (0x009) and Get_Iq (0x014) have
//! both come (server stamps less than half a period apart, as `wire_latency.py` pairs them), it
//! sends one Set_Input_Torque (0x00E) of [`FLOOR_TORQUE_NM`]. No control law, no supervisor:
//! what the wire shows is the transport, the wake-up and the read. Then zero torque and IDLE,
//! confirmed by a heartbeat. Prints `{"cycles", "recv_to_send_us", "fault", "idle_confirmed"}`
//! as JSON on stdout (the fields of `peer_loop.py --json` that `wire_report.py` reads).
//!
//! Exit status: 0 done, 2 stopped on a fault (drive error, silent node, bus error), 130 on a
//! terminating signal (after the same safe stop).

use std::process::ExitCode;

use canjoint_gateway::Interrupt;
use canjoint_gateway::bus::{Bus, BusError, SocketcandBus};
use canjoint_protocol::odrive::{
    self, AxisState, Body, CmdId, ControlMode, InputMode, Message, Profile,
};

const PROFILE: Profile = Profile::Fw06;
const NODE_ID: u8 = 0;
/// The torque every cycle's command carries, motor-side N·m: not exactly zero, because
/// `wire_latency.py` leaves exactly-zero torques (the start and stop commands) out, and far
/// below the joint's friction (1 N·m link side), so the joint stays put.
const FLOOR_TORQUE_NM: f32 = 1e-6;
/// Set_Limits before closed loop, as `peer_loop.py` sends them: 10 rad/s at the link through
/// a 50:1 gear, in motor turn/s, and 20 A.
const VEL_LIMIT_TURN_S: f32 = (10.0 * 50.0 / std::f64::consts::TAU) as f32;
const CURRENT_LIMIT_A: f32 = 20.0;
/// A heartbeat confirms a state only if heard this long after the request, s.
const CONFIRM_MARGIN_S: f64 = 0.010;
/// The feedback period the drive runs at (1 kHz), s: frames of one cycle lie within half of it.
const PERIOD_S: f64 = 0.001;
/// No feedback for this long stops the loop, s.
const SILENCE_S: f64 = 0.1;

struct Fault(String);

impl From<BusError> for Fault {
    fn from(e: BusError) -> Self {
        Fault(e.to_string())
    }
}

/// The bus, node 0's last heartbeat state and the signal flag.
struct Floor {
    bus: SocketcandBus,
    state: Option<(f64, AxisState)>,
    interrupt: Interrupt,
}

impl Floor {
    fn send(&mut self, msg: &Message) -> Result<(), Fault> {
        let frame = odrive::encode(PROFILE, NODE_ID, msg).map_err(|e| Fault(e.to_string()))?;
        Ok(self.bus.send(&frame)?)
    }

    /// The next frame of node 0 until `deadline_s` (heartbeats recorded, a drive error is a
    /// fault), as (command, server stamp, receive time).
    fn recv(&mut self, deadline_s: f64) -> Result<Option<(CmdId, f64, f64)>, Fault> {
        let Some(timed) = self.bus.recv_until(deadline_s)? else {
            return Ok(None);
        };
        let Ok(decoded) = odrive::decode(PROFILE, &timed.frame) else {
            return Ok(None);
        };
        if decoded.node_id != NODE_ID {
            return Ok(None);
        }
        if let Body::Message(Message::Heartbeat(hb)) = decoded.body {
            if hb.axis_error != 0 {
                return Err(Fault(format!(
                    "drive error 0x{:08X} in state {}",
                    hb.axis_error, hb.axis_state
                )));
            }
            self.state = Some((timed.rx_s, hb.axis_state));
        }
        Ok(Some((decoded.cmd, timed.t_s, timed.rx_s)))
    }

    /// Waits up to `timeout_s` for a heartbeat in `state` heard [`CONFIRM_MARGIN_S`] after
    /// `since_s`.
    fn wait_state(
        &mut self,
        state: AxisState,
        since_s: f64,
        timeout_s: f64,
    ) -> Result<bool, Fault> {
        let deadline = self.bus.now_s() + timeout_s;
        while self.bus.now_s() < deadline {
            self.recv(deadline)?;
            if matches!(self.state, Some((t, s)) if s == state && t >= since_s + CONFIRM_MARGIN_S) {
                return Ok(true);
            }
        }
        Ok(false)
    }

    fn start(&mut self) -> Result<(), Fault> {
        let deadline = self.bus.now_s() + 2.0;
        while self.state.is_none() {
            if self.bus.now_s() > deadline {
                return Err(Fault("no heartbeat from the node".into()));
            }
            self.recv(deadline)?;
        }
        self.send(&Message::ClearErrors { identify: false })?;
        self.send(&Message::SetControllerMode {
            control_mode: ControlMode::TorqueControl,
            input_mode: InputMode::Passthrough,
        })?;
        self.send(&Message::SetLimits {
            vel_limit_turn_s: VEL_LIMIT_TURN_S,
            current_limit_a: CURRENT_LIMIT_A,
        })?;
        let requested = self.bus.now_s();
        self.send(&Message::SetAxisState(AxisState::ClosedLoopControl))?;
        if !self.wait_state(AxisState::ClosedLoopControl, requested, 2.0)? {
            return Err(Fault(
                "CLOSED_LOOP_CONTROL not confirmed by a heartbeat".into(),
            ));
        }
        self.send(&Message::SetInputTorque { torque_nm: 0.0 })
    }

    /// Answers every complete cycle for `duration_s`; returns the receive→send times, µs.
    fn run(&mut self, duration_s: f64) -> Result<Vec<f64>, Fault> {
        let torque = odrive::encode(
            PROFILE,
            NODE_ID,
            &Message::SetInputTorque {
                torque_nm: FLOOR_TORQUE_NM,
            },
        )
        .map_err(|e| Fault(e.to_string()))?;
        let mut handover = Vec::with_capacity((duration_s / PERIOD_S) as usize + 16);
        // Server stamps of this cycle's encoder and Iq frames, once they have come.
        let mut cycle = [None::<f64>; 2];
        let end = self.bus.now_s() + duration_s;
        let mut last_rx = self.bus.now_s();
        loop {
            if self.interrupt.raised().is_some() {
                return Ok(handover);
            }
            let now = self.bus.now_s();
            if now >= end {
                return Ok(handover);
            }
            if now - last_rx > SILENCE_S {
                return Err(Fault(format!(
                    "node silent for {:.1} ms",
                    1e3 * (now - last_rx)
                )));
            }
            let Some((cmd, stamp, rx)) = self.recv(end.min(last_rx + SILENCE_S))? else {
                continue;
            };
            let k = match cmd {
                CmdId::GetEncoderEstimates => 0,
                CmdId::GetIq => 1,
                CmdId::Heartbeat => match self.state {
                    Some((_, AxisState::ClosedLoopControl)) | None => continue,
                    Some((_, state)) => {
                        return Err(Fault(format!("left closed loop (state {state})")));
                    }
                },
                _ => continue,
            };
            last_rx = rx;
            // A repeated frame, or one of another cycle, starts the cycle afresh.
            if cycle[k].is_some()
                || cycle
                    .iter()
                    .flatten()
                    .any(|t| (stamp - t).abs() >= PERIOD_S / 2.0)
            {
                cycle = [None; 2];
            }
            cycle[k] = Some(stamp);
            if cycle.iter().all(Option::is_some) {
                self.bus.send(&torque)?;
                handover.push((self.bus.now_s() - rx) * 1e6);
                cycle = [None; 2];
            }
        }
    }

    /// Zero torque and IDLE; whether a heartbeat confirmed IDLE within 0.5 s.
    fn stop(&mut self) -> bool {
        let confirmed = (|| {
            self.send(&Message::SetInputTorque { torque_nm: 0.0 })?;
            let requested = self.bus.now_s();
            self.send(&Message::SetAxisState(AxisState::Idle))?;
            self.wait_state(AxisState::Idle, requested, 0.5)
        })()
        .unwrap_or(false);
        let _ = self.bus.close(0.5);
        confirmed
    }
}

/// Nearest-rank percentile of sorted values (None if there are none).
fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len().max(1));
    sorted.get(rank - 1).copied()
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(port), duration_s) = (
        args.first().and_then(|p| p.parse::<u16>().ok()),
        args.get(1).map_or(Ok(10.0), |d| d.parse::<f64>()),
    ) else {
        eprintln!("usage: wire_floor PORT [DURATION_S]");
        return ExitCode::from(1);
    };
    let Ok(duration_s) = duration_s else {
        eprintln!("wire_floor: DURATION_S is a number of seconds");
        return ExitCode::from(1);
    };
    let interrupt = match Interrupt::on_signals() {
        Ok(i) => i,
        Err(e) => {
            eprintln!("wire_floor: {e}");
            return ExitCode::from(1);
        }
    };
    let bus = match SocketcandBus::connect("127.0.0.1", port, "vcan0", &interrupt) {
        Ok(bus) => bus,
        Err(e) => {
            eprintln!("wire_floor: {e}");
            return ExitCode::from(2);
        }
    };
    let mut floor = Floor {
        bus,
        state: None,
        interrupt,
    };
    let outcome = floor.start().and_then(|()| floor.run(duration_s));
    let idle_confirmed = floor.stop();
    let (mut handover, fault) = match outcome {
        Ok(h) => (
            h,
            floor
                .interrupt
                .raised()
                .map(|s| format!("interrupted ({s})")),
        ),
        Err(Fault(f)) => (Vec::new(), Some(f)),
    };
    handover.sort_by(f64::total_cmp);
    let result = serde_json::json!({
        "cycles": handover.len(),
        "recv_to_send_us": {
            "p50": percentile(&handover, 0.5),
            "p99": percentile(&handover, 0.99),
            "max": handover.last(),
        },
        "fault": fault,
        "idle_confirmed": idle_confirmed,
    });
    println!("{result}");
    match (fault, floor.interrupt.raised()) {
        (None, _) => ExitCode::SUCCESS,
        (Some(_), Some(_)) => ExitCode::from(130),
        (Some(f), None) => {
            eprintln!("wire_floor: stopped: {f}");
            ExitCode::from(2)
        }
    }
}
