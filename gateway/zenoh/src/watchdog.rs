//! The network watchdog, sans-IO: which client drives which joint, and when a joint must fall
//! back to the server's idle behaviour because its client went quiet or went away.
//!
//! - A streamed command (a torque, a velocity, a position, setpoints) must be renewed within
//!   the timeout, or the joint falls back.
//! - Any motion a client started falls back when that client's liveliness token disappears
//!   (the process died or lost the network), even a step with time left to run.
//! - `hold`, `stop` and the end of a motion release the joint: holding is the idle behaviour.
//!
//! ```
//! use canjoint_zenoh::watchdog::{Watch, Watchdog};
//!
//! let mut dog = Watchdog::new(0.2);
//! dog.command(1, Some("client-a"), Watch::Streamed, Some(7), 10.0);
//! assert!(dog.expired(10.1).is_empty());
//! let fallen = dog.expired(10.25);
//! assert_eq!(fallen[0].node, 1);
//! assert!(fallen[0].reason.contains("no command for 0.25 s"));
//! ```

use std::collections::BTreeMap;

/// How a command is watched.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Watch {
    /// A setpoint that only lasts while it is renewed (torque, velocity, position, points).
    Streamed,
    /// A motion that ends by itself (step, ramp, sine, trajectory, impedance): watched only for the
    /// client's presence.
    Bounded,
    /// Releases the joint (hold, stop).
    Release,
    /// Changes nothing about the watch (compensation, K_μ).
    Unchanged,
}

/// A joint that must fall back, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Fallback {
    /// Node id.
    pub node: u8,
    /// Why, for the status message.
    pub reason: String,
}

#[derive(Debug, Clone, PartialEq)]
struct Watched {
    client: Option<String>,
    /// The motion the command started, where the reply gave its id.
    motion: Option<u64>,
    /// Whether the server's state has shown that motion yet (state published before the
    /// command still shows the one before).
    seen: bool,
    /// When a streamed setpoint was last renewed, s.
    renewed_s: Option<f64>,
}

/// The watch over every joint a network client moves.
#[derive(Debug, Clone, PartialEq)]
pub struct Watchdog {
    timeout_s: f64,
    joints: BTreeMap<u8, Watched>,
}

impl Watchdog {
    /// A watchdog with this timeout for streamed setpoints, s.
    pub fn new(timeout_s: f64) -> Self {
        Watchdog {
            timeout_s,
            joints: BTreeMap::new(),
        }
    }

    /// The timeout for streamed setpoints, s.
    pub fn timeout_s(&self) -> f64 {
        self.timeout_s
    }

    /// An accepted command for `node` from `client` (its liveliness id, if it sent one), that
    /// started `motion`, at `now_s`.
    pub fn command(
        &mut self,
        node: u8,
        client: Option<&str>,
        watch: Watch,
        motion: Option<u64>,
        now_s: f64,
    ) {
        let client = client.map(str::to_owned);
        match watch {
            Watch::Streamed => {
                self.joints.insert(
                    node,
                    Watched {
                        client,
                        motion,
                        seen: false,
                        renewed_s: Some(now_s),
                    },
                );
            }
            Watch::Bounded => {
                self.joints.insert(
                    node,
                    Watched {
                        client,
                        motion,
                        seen: false,
                        renewed_s: None,
                    },
                );
            }
            Watch::Release => {
                self.joints.remove(&node);
            }
            Watch::Unchanged => {}
        }
    }

    /// The server reports `motion` as `node`'s present one: a watched motion that has been
    /// seen and is no longer the present one has ended (it finished, or the joint went to its
    /// idle behaviour some other way), and is released.
    pub fn motion_is(&mut self, node: u8, motion: u64) {
        let Some(w) = self.joints.get_mut(&node) else {
            return;
        };
        match w.motion {
            Some(m) if m == motion => w.seen = true,
            Some(_) if w.seen => {
                self.joints.remove(&node);
            }
            _ => {}
        }
    }

    /// Whether `node` is watched.
    pub fn is_watched(&self, node: u8) -> bool {
        self.joints.contains_key(&node)
    }

    /// Joints whose streamed setpoint was not renewed in time; they are no longer watched.
    pub fn expired(&mut self, now_s: f64) -> Vec<Fallback> {
        let timeout_s = self.timeout_s;
        self.take(|w| {
            let quiet_s = now_s - w.renewed_s?;
            (quiet_s > timeout_s).then(|| {
                format!(
                    "watchdog: no command for {quiet_s:.2} s (timeout {timeout_s} s){}",
                    w.client
                        .as_deref()
                        .map(|c| format!(" from client {c}"))
                        .unwrap_or_default()
                )
            })
        })
    }

    /// `client`'s liveliness token disappeared: every joint it moves falls back.
    pub fn client_gone(&mut self, client: &str) -> Vec<Fallback> {
        self.take(|w| {
            (w.client.as_deref() == Some(client))
                .then(|| format!("watchdog: client {client} is gone (its liveliness token ended)"))
        })
    }

    fn take(&mut self, mut why: impl FnMut(&Watched) -> Option<String>) -> Vec<Fallback> {
        let mut fallen = Vec::new();
        self.joints.retain(|&node, w| match why(w) {
            Some(reason) => {
                fallen.push(Fallback { node, reason });
                false
            }
            None => true,
        });
        fallen
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_renewed_setpoint_keeps_the_joint() {
        let mut dog = Watchdog::new(0.1);
        for i in 0..10 {
            dog.command(2, None, Watch::Streamed, Some(1), f64::from(i) * 0.05);
            assert!(dog.expired(f64::from(i) * 0.05 + 0.09).is_empty());
        }
        assert_eq!(dog.expired(0.45 + 0.11).len(), 1);
        assert!(!dog.is_watched(2), "a fallen joint is released");
    }

    #[test]
    fn a_bounded_motion_only_falls_back_when_its_client_goes() {
        let mut dog = Watchdog::new(0.1);
        dog.command(1, Some("a"), Watch::Bounded, Some(1), 0.0);
        dog.command(2, Some("b"), Watch::Bounded, Some(2), 0.0);
        assert!(dog.expired(100.0).is_empty());
        assert!(dog.client_gone("c").is_empty());
        let fallen = dog.client_gone("a");
        assert_eq!(fallen.len(), 1);
        assert_eq!(fallen[0].node, 1);
        assert!(fallen[0].reason.contains("client a is gone"));
        assert!(dog.is_watched(2));
    }

    #[test]
    fn hold_and_the_end_of_a_motion_release_the_joint() {
        let mut dog = Watchdog::new(0.1);
        dog.command(1, Some("a"), Watch::Streamed, Some(4), 0.0);
        dog.command(1, Some("a"), Watch::Unchanged, None, 0.0);
        dog.motion_is(1, 4);
        assert!(dog.is_watched(1));
        dog.command(1, Some("a"), Watch::Release, Some(5), 0.0);
        assert!(dog.expired(1.0).is_empty());
        dog.command(1, Some("a"), Watch::Bounded, Some(6), 0.0);
        dog.motion_is(1, 5);
        assert!(dog.is_watched(1), "a state from before the command");
        dog.motion_is(1, 6);
        dog.motion_is(1, 0);
        assert!(
            dog.client_gone("a").is_empty(),
            "the step ended before its client"
        );
    }

    #[test]
    fn a_client_without_a_token_is_watched_by_time_alone() {
        let mut dog = Watchdog::new(0.2);
        dog.command(3, None, Watch::Streamed, Some(1), 0.0);
        assert!(dog.client_gone("anyone").is_empty());
        let fallen = dog.expired(0.3);
        assert_eq!(fallen.len(), 1);
        assert!(!fallen[0].reason.contains("client"), "{}", fallen[0].reason);
    }
}
