//! 10 000 ticks of the step functions (plant and its wind, IMU, every law, metrics)
//! allocate nothing. A counting global allocator counts this thread's allocations.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: every method forwards to the system allocator with the caller's arguments
// unchanged (so its contract is met exactly as the caller met ours); the counting
// beside it touches only an atomic or a thread-local, never the memory handed out.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: the caller's GlobalAlloc contract, passed on unchanged.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: the caller's GlobalAlloc contract, passed on unchanged.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: the caller's GlobalAlloc contract, passed on unchanged.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Counting = Counting;

fn allocs() -> u64 {
    ALLOCS.with(|c| c.get())
}

#[test]
fn ten_thousand_ticks_allocate_nothing() {
    for (name, ticks) in [("case1", 10_000u64), ("case2_pd", 10_000), ("case3", 10_000), ("case1_px4", 10_000), ("case1_geometric", 10_000), ("figure8_wind", 10_000)] {
        let cfg = kestrel_tests::config(name);
        let mut sim = kestrel_tools::sim::Simulation::new(&cfg);
        // The counter works: building the simulation allocated.
        let before_build = allocs();
        assert!(before_build > 0);
        let start = allocs();
        let mut z = 0.0;
        for k in 0..ticks {
            let t = sim.tick();
            // Every sample of one tick belongs to it, the truth (sent with the
            // decision on the tick's actuator) too.
            if t.plant.truth.header.seq != k || t.actuator.header.seq != k {
                panic!("{name}: tick {k} returned truth {} and actuator {}", t.plant.truth.header.seq, t.actuator.header.seq);
            }
            z += t.plant.truth.pos_m[2];
        }
        let n = allocs() - start;
        assert!(z > 0.0, "the vehicle never lifted off");
        assert_eq!(n, 0, "{name}: {n} allocations in {ticks} ticks");
    }
}
