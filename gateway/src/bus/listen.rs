//! A receive loop for request/answer exchanges outside the control loop (firmware detection,
//! `status`, clearing errors, rebooting): frames in, until the exchange is done or its time is
//! up, honouring Ctrl-C.

use canjoint_protocol::TimedFrame;

use super::{Bus, BusError};
use crate::Interrupt;

/// Longest wait between two looks at the interrupt flag, s.
const SLICE_S: f64 = 0.05;

/// Hands each frame of bus `on_bus` of a joined bus (every bus's: `None`) to `take`, with the
/// bus to send on, until it returns a value; `Ok(None)` at `deadline_s` on the bus clock. A
/// raised `interrupt` ends the wait with [`BusError::Interrupted`].
pub fn listen_on<T, E: From<BusError>>(
    bus: &mut dyn Bus,
    interrupt: &Interrupt,
    on_bus: Option<u8>,
    deadline_s: f64,
    mut take: impl FnMut(&mut dyn Bus, &TimedFrame) -> Result<Option<T>, E>,
) -> Result<Option<T>, E> {
    loop {
        if let Some(signal) = interrupt.raised() {
            return Err(BusError::Interrupted {
                signal,
                what: format!("waiting for an answer on {}", bus.describe()),
            }
            .into());
        }
        let now_s = bus.now_s();
        if now_s >= deadline_s {
            return Ok(None);
        }
        match bus.recv_until(deadline_s.min(now_s + SLICE_S))? {
            Some(timed) if on_bus.is_none_or(|b| b == timed.bus) => {
                if let Some(done) = take(bus, &timed)? {
                    return Ok(Some(done));
                }
            }
            _ => {}
        }
    }
}

/// [`listen_on`] the bus of node `node`.
pub fn listen<T, E: From<BusError>>(
    bus: &mut dyn Bus,
    interrupt: &Interrupt,
    node: u8,
    deadline_s: f64,
    take: impl FnMut(&mut dyn Bus, &TimedFrame) -> Result<Option<T>, E>,
) -> Result<Option<T>, E> {
    let on_bus = bus.bus_index_of(node);
    listen_on(bus, interrupt, Some(on_bus), deadline_s, take)
}
