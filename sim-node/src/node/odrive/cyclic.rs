//! The schedule of an axis's cyclic messages. Messages with the same period fall due at the
//! same instant, so one control cycle's encoder, Iq and torque frames leave back-to-back.

use canjoint_protocol::odrive::CmdId;

use crate::node_config::CyclicPeriods;

/// Tolerance for "due now" against float accumulation, s.
const EPS_S: f64 = 1e-9;

#[derive(Debug, Clone)]
struct Entry {
    cmd: CmdId,
    period_s: f64,
    next_s: f64,
}

/// Cyclic messages with their next due times.
#[derive(Debug, Clone)]
pub struct Cyclic {
    entries: Vec<Entry>,
    heartbeat_enabled: bool,
}

impl Cyclic {
    /// The schedule for `periods` (0 = off), first messages one period after `start_s`
    /// (the heartbeat right at `start_s`).
    pub fn new(periods: &CyclicPeriods, start_s: f64) -> Self {
        let all = [
            (CmdId::Heartbeat, periods.heartbeat_s),
            (CmdId::GetEncoderEstimates, periods.encoder_s),
            (CmdId::GetIq, periods.iq_s),
            (CmdId::GetTorques, periods.torques_s),
            (CmdId::GetError, periods.error_s),
            (CmdId::GetTemperature, periods.temperature_s),
            (CmdId::GetBusVoltageCurrent, periods.bus_voltage_s),
        ];
        let entries = all
            .into_iter()
            .filter(|(_, period_s)| *period_s > 0.0)
            .map(|(cmd, period_s)| Entry {
                cmd,
                period_s,
                next_s: if cmd == CmdId::Heartbeat {
                    start_s
                } else {
                    start_s + period_s
                },
            })
            .collect();
        Cyclic {
            entries,
            heartbeat_enabled: true,
        }
    }

    /// Stops (or resumes) heartbeats.
    pub fn set_heartbeat_enabled(&mut self, enabled: bool) {
        self.heartbeat_enabled = enabled;
    }

    /// The messages due at `t_s`, in a fixed order; each is rescheduled one period on (or one
    /// period after `t_s` if it fell behind by more than a period).
    pub fn due(&mut self, t_s: f64, out: &mut Vec<CmdId>) {
        for entry in &mut self.entries {
            if entry.next_s > t_s + EPS_S {
                continue;
            }
            entry.next_s += entry.period_s;
            if entry.next_s <= t_s + EPS_S {
                entry.next_s = t_s + entry.period_s;
            }
            if entry.cmd != CmdId::Heartbeat || self.heartbeat_enabled {
                out.push(entry.cmd);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::node_config::CyclicConfig;
    use canjoint_protocol::odrive::Profile;

    #[test]
    fn same_period_messages_fall_due_together() {
        let periods = CyclicConfig::default().periods(Profile::Fw06);
        let mut cyclic = Cyclic::new(&periods, 0.0);
        let mut due = Vec::new();
        cyclic.due(0.0, &mut due);
        assert_eq!(due, [CmdId::Heartbeat]);
        due.clear();
        cyclic.due(0.001, &mut due);
        // Get_Torques is off by default (the gateway needs encoder and Iq only).
        assert_eq!(due, [CmdId::GetEncoderEstimates, CmdId::GetIq]);
        let mut counts = [0usize; 2];
        for step in 2..=1000 {
            due.clear();
            cyclic.due(step as f64 * 0.001, &mut due);
            counts[0] += due.iter().filter(|c| **c == CmdId::Heartbeat).count();
            counts[1] += due
                .iter()
                .filter(|c| **c == CmdId::GetEncoderEstimates)
                .count();
        }
        assert_eq!(counts, [10, 999]);
        cyclic.set_heartbeat_enabled(false);
        due.clear();
        cyclic.due(1.1, &mut due);
        assert!(!due.contains(&CmdId::Heartbeat) && due.contains(&CmdId::GetTemperature));
    }
}
