//! The receive loop of the maintenance commands (`status`, `clear`, `reboot`, `enumerate`):
//! one node's frames, from its own bus (or a whole bus's), until an exchange is done or its time is up, honouring Ctrl-C.

use canjoint_gateway::bus::Bus;
use canjoint_gateway::experiment::Bench;
use canjoint_protocol::TimedFrame;

use crate::exit::ExitError;

/// Longest wait between two looks at the interrupt flag, s.
const SLICE_S: f64 = 0.05;

/// Hands each frame from `node`'s bus to `take` (with the bus, to send on) until it returns
/// a value; `None` at `deadline_s`. Ctrl-C ends the wait with exit 130.
pub fn listen<T>(
    bench: &Bench,
    bus: &mut dyn Bus,
    node: u8,
    deadline_s: f64,
    take: impl FnMut(&mut dyn Bus, &TimedFrame) -> anyhow::Result<Option<T>>,
) -> anyhow::Result<Option<T>> {
    let on_bus = bus.bus_index_of(node);
    listen_on(bench, bus, Some(on_bus), deadline_s, take)
}

/// [`listen`] to the frames of bus `on_bus` of a joined bus, or of every bus.
pub fn listen_on<T>(
    bench: &Bench,
    bus: &mut dyn Bus,
    on_bus: Option<u8>,
    deadline_s: f64,
    mut take: impl FnMut(&mut dyn Bus, &TimedFrame) -> anyhow::Result<Option<T>>,
) -> anyhow::Result<Option<T>> {
    loop {
        if let Some(signal) = bench.interrupt.raised() {
            return Err(ExitError {
                code: 130,
                message: format!("interrupted ({signal})"),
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
