//! A long run's timing statistics live in constant memory: recording a cycle allocates
//! nothing, whatever the values, so a server that runs for days does not grow.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use canjoint_gateway::server::TimingRecorder;

/// Counts the allocations of the thread that recorded its interest: the test harness's
/// own threads (its progress and slow-test messages) allocate whenever they like.
struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTED.try_with(Cell::get).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: every call is passed on to the system allocator unchanged; the counter is atomic.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: the caller's contract for `alloc` is the system allocator's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `alloc` above with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: as for `alloc` and `dealloc`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn ten_million_cycles_allocate_nothing() {
    let mut timing = TimingRecorder::new(1000.0);
    // Warm up: the first report builds its strings and structures.
    timing.command_sent(0.0, 0.0, 1e-5);
    let _ = timing.report("wall", 1.0, 1e6);
    COUNTED.with(|counted| counted.set(true));
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let mut t_s = 0.0;
    for k in 0..10_000_000_u64 {
        t_s += 1e-3;
        // Latencies over six decades, a few absurd values among them.
        let latency_s = match k % 1000 {
            0 => 5.0,
            1 => f64::NAN,
            2 => -1.0,
            n => 1e-6 * (n as f64),
        };
        timing.command_sent(t_s - latency_s, t_s - latency_s / 2.0, t_s);
        timing.frame_on_bus(0, 135.0);
        if k % 97 == 0 {
            timing.late();
            timing.lost(1);
            timing.stale();
        }
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    COUNTED.with(|counted| counted.set(false));
    assert_eq!(after - before, 0, "allocations while recording");
    let report = timing.report("wall", t_s, 1e6);
    assert_eq!(report.cycles, 10_000_001);
    assert!(
        report.feedback_to_command_latency.p99_us < 1_000.0,
        "{report:?}"
    );
}
