//! The control loop body allocates nothing: a counting global allocator, counting only on the
//! thread that runs the loop, over periods that start a sequence, run it, hold, e-stop and
//! reset, with the reports queued. (One test in this binary, so no other test allocates on
//! the counted thread.)

mod common;

use common::*;
use robot::Side;
use shared_types::{ArmMode, CommandKind};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn counted() {
    if COUNTING.try_with(|c| c.get()).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: every call is forwarded unchanged to the system allocator; the counter is an atomic
// and the flag a const-initialised thread-local, neither of which allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        counted();
        // SAFETY: the caller's contract is passed on as is.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        counted();
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        counted();
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Runs `n` loop periods with the counter on; returns the allocations seen.
fn loop_periods(rig: &mut Rig, n: usize) -> u64 {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    COUNTING.with(|c| c.set(true));
    for _ in 0..n {
        rig.now += rig.period;
        rig.lp.tick(rig.now);
    }
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

#[test]
fn the_loop_body_does_not_allocate() {
    let mut settings = settings();
    settings.sim.object = None;
    let mut rig = Rig::new(settings);

    // the counter counts: a Vec on this thread is seen
    COUNTING.with(|c| c.set(true));
    let v = std::hint::black_box(vec![1u8; 16]);
    drop(v);
    COUNTING.with(|c| c.set(false));
    assert!(
        ALLOCATIONS.load(Ordering::Relaxed) >= 2,
        "the allocator counts"
    );

    let home = rig.home(Side::Right);
    let mut to = home;
    to[0] += 0.3;
    to[3] -= 0.3;
    let c = single_move(&rig.model, Side::Right, home, to, 5);
    // checked and queued on the command side (which allocates), then run by the loop
    rig.send(&[c]);
    assert_eq!(loop_periods(&mut rig, 1), 0, "starting a sequence");
    assert_eq!(rig.mode(), ArmMode::Executing);
    assert_eq!(loop_periods(&mut rig, 400), 0, "running it");
    rig.send(&[request(CommandKind::Hold)]);
    assert_eq!(loop_periods(&mut rig, 600), 0, "holding");
    assert_eq!(rig.mode(), ArmMode::Holding);
    rig.send(&[request(CommandKind::EStop)]);
    assert_eq!(loop_periods(&mut rig, 10), 0, "an e-stop");
    assert_eq!(rig.mode(), ArmMode::Fault);
    rig.send(&[request(CommandKind::Reset)]);
    assert_eq!(loop_periods(&mut rig, 10), 0, "a reset");
    assert_eq!(rig.mode(), ArmMode::Ready);
    // the sequence the loop retired was freed on the command side, not in the loop
    rig.adapter.drain(|_, _| {});
    assert!(rig.adapter.status().is_some());
}
