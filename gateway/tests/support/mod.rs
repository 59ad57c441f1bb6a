//! A scripted bus for tests that need no simulator: frames arrive at scripted times (with a
//! bus stamp and a receive time of their own), rules answer the frames the gateway sends, and
//! everything sent is kept with its time. The clock is virtual: waiting jumps to the next
//! scripted frame or the deadline.

#![allow(dead_code)]

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use canjoint_gateway::bus::{Bus, BusError, BusStats, ClockKind};
use canjoint_protocol::odrive::{self, AxisState, Heartbeat, Message, Profile};
use canjoint_protocol::{Frame, TimedFrame};

/// A frame to deliver: stamped on the bus at `t_s`, received at `rx_s`.
#[derive(Debug, Clone, Copy)]
pub struct Arrival {
    pub t_s: f64,
    pub rx_s: f64,
    pub frame: Frame,
}

/// Reacts to a sent frame (at its send time) by editing the frames still to come.
pub type Rule = Box<dyn FnMut(&Frame, f64, &mut Vec<Arrival>) + Send>;

#[derive(Default)]
struct State {
    now_s: f64,
    incoming: Vec<Arrival>,
    sent: Vec<(f64, Frame)>,
}

/// The scripted bus. Clones share the script, so a test keeps one to read what was sent.
#[derive(Clone)]
pub struct ScriptBus {
    state: Arc<Mutex<State>>,
    rules: Arc<Mutex<Vec<Rule>>>,
}

impl ScriptBus {
    pub fn new() -> Self {
        ScriptBus {
            state: Arc::default(),
            rules: Arc::default(),
        }
    }

    /// Delivers `frame`, on the bus at `t_s`, received at once.
    pub fn at(&self, t_s: f64, frame: Frame) {
        self.arrive(Arrival {
            t_s,
            rx_s: t_s,
            frame,
        });
    }

    pub fn arrive(&self, arrival: Arrival) {
        let mut s = self.state.lock().unwrap();
        s.incoming.push(arrival);
        s.incoming.sort_by(|a, b| a.rx_s.total_cmp(&b.rx_s));
    }

    pub fn arrive_all(&self, arrivals: impl IntoIterator<Item = Arrival>) {
        for arrival in arrivals {
            self.arrive(arrival);
        }
    }

    pub fn rule(&self, rule: impl FnMut(&Frame, f64, &mut Vec<Arrival>) + Send + 'static) {
        self.rules.lock().unwrap().push(Box::new(rule));
    }

    /// An ODrive fw 0.6 axis `node` in heartbeats: IDLE every 100 ms from 1 ms on, and after
    /// each Set_Axis_State the new state (from 5 ms after it), as long as `accepts` says it
    /// takes that request (it is asked with the request's number, from 0).
    pub fn odrive_heartbeats(
        &self,
        node: u8,
        mut accepts: impl FnMut(usize, AxisState) -> bool + Send + 'static,
    ) {
        for k in 0..100 {
            self.at(
                0.001 + 0.1 * f64::from(k),
                heartbeat(node, AxisState::Idle, 0),
            );
        }
        let mut requests = 0;
        self.rule(move |frame, t_s, pending| {
            let Ok(odrive::Decoded {
                node_id,
                body: odrive::Body::Message(Message::SetAxisState(state)),
                ..
            }) = odrive::decode(Profile::Fw06, frame)
            else {
                return;
            };
            if node_id != node {
                return;
            }
            let n = requests;
            requests += 1;
            if !accepts(n, state) {
                return;
            }
            let from_s = t_s + 0.005;
            // The state's heartbeats replace the earlier state's (a test's own heartbeats, with
            // errors, stay).
            pending.retain(|a| {
                a.rx_s < from_s
                    || !matches!(
                        odrive::decode(Profile::Fw06, &a.frame),
                        Ok(odrive::Decoded {
                            node_id,
                            body: odrive::Body::Message(Message::Heartbeat(hb)),
                            ..
                        }) if node_id == node && hb.axis_error == 0
                    )
            });
            for k in 0..100 {
                let t = from_s + 0.1 * f64::from(k);
                pending.push(Arrival {
                    t_s: t,
                    rx_s: t,
                    frame: heartbeat(node, state, 0),
                });
            }
        });
    }

    /// Everything sent so far, with its time.
    pub fn sent(&self) -> Vec<(f64, Frame)> {
        self.state.lock().unwrap().sent.clone()
    }
}

impl Bus for ScriptBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let now_s = {
            let mut s = self.state.lock().unwrap();
            let now_s = s.now_s;
            s.sent.push((now_s, *frame));
            s.now_s
        };
        let mut s = self.state.lock().unwrap();
        for rule in self.rules.lock().unwrap().iter_mut() {
            rule(frame, now_s, &mut s.incoming);
        }
        s.incoming.sort_by(|a, b| a.rx_s.total_cmp(&b.rx_s));
        Ok(())
    }

    fn recv_until(&mut self, deadline_s: f64) -> Result<Option<TimedFrame>, BusError> {
        let mut s = self.state.lock().unwrap();
        match s.incoming.first() {
            Some(a) if a.rx_s <= deadline_s => {
                let a = s.incoming.remove(0);
                s.now_s = s.now_s.max(a.rx_s);
                Ok(Some(TimedFrame {
                    t_s: a.t_s,
                    rx_s: a.rx_s,
                    bus: 0,
                    frame: a.frame,
                }))
            }
            _ => {
                s.now_s = s.now_s.max(deadline_s);
                Ok(None)
            }
        }
    }

    fn now_s(&self) -> f64 {
        self.state.lock().unwrap().now_s
    }

    fn clock(&self) -> ClockKind {
        ClockKind::Virtual
    }

    fn describe(&self) -> String {
        "script".into()
    }

    fn stats(&self) -> BusStats {
        BusStats::default()
    }
}

/// An ODrive fw 0.6 heartbeat of `node`.
pub fn heartbeat(node: u8, state: AxisState, axis_error: u32) -> Frame {
    odrive::encode(
        Profile::Fw06,
        node,
        &Message::Heartbeat(Heartbeat {
            axis_error,
            axis_state: state,
            procedure_result: odrive::ProcedureResult::Success,
            trajectory_done: true,
            motor_error_flag: false,
            encoder_error_flag: false,
            controller_error_flag: false,
        }),
    )
    .unwrap()
}

/// Encoder estimates of `node` (motor turns, turn/s).
pub fn encoder(node: u8, pos_turn: f32, vel_turn_s: f32) -> Frame {
    odrive::encode(
        Profile::Fw06,
        node,
        &Message::EncoderEstimates {
            pos_turn,
            vel_turn_s,
        },
    )
    .unwrap()
}

/// Get_Iq of `node`.
pub fn iq(node: u8, measured_a: f32) -> Frame {
    odrive::encode(
        Profile::Fw06,
        node,
        &Message::Iq {
            setpoint_a: measured_a,
            measured_a,
        },
    )
    .unwrap()
}

/// The decoded fw 0.6 messages among `sent`, with their times.
pub fn messages(sent: &[(f64, Frame)]) -> Vec<(f64, Message)> {
    sent.iter()
        .filter_map(|(t, f)| match odrive::decode(Profile::Fw06, f) {
            Ok(odrive::Decoded {
                body: odrive::Body::Message(m),
                ..
            }) => Some((*t, m)),
            _ => None,
        })
        .collect()
}

/// A queue of arrivals, for scripting a stream: a joint creeping at 0.01 turn/s.
pub fn stream(
    node: u8,
    from_s: f64,
    to_s: f64,
    period_s: f64,
    delay: impl FnMut(usize) -> Option<f64>,
) -> VecDeque<Arrival> {
    stream_moving(node, from_s, to_s, period_s, 0.01, delay)
}

/// A stream of a joint moving at `vel_turn_s` (motor turns/s) from 0 at time 0, with Iq 0.1 A.
pub fn stream_moving(
    node: u8,
    from_s: f64,
    to_s: f64,
    period_s: f64,
    vel_turn_s: f32,
    mut delay: impl FnMut(usize) -> Option<f64>,
) -> VecDeque<Arrival> {
    let mut out = VecDeque::new();
    let mut k = 0;
    loop {
        let t = from_s + period_s * k as f64;
        if t > to_s {
            break;
        }
        if let Some(d) = delay(k) {
            let pos = vel_turn_s * t as f32;
            out.push_back(Arrival {
                t_s: t,
                rx_s: t + d,
                frame: encoder(node, pos, vel_turn_s),
            });
            out.push_back(Arrival {
                t_s: t + 1e-6,
                rx_s: t + d + 1e-6,
                frame: iq(node, 0.1),
            });
        }
        k += 1;
    }
    out
}
