//! A counting global allocator for the service binaries: counts the heap allocations
//! a process makes, so a service can report how many its steady-state loop made
//! (docs/design.md §3: none). One relaxed atomic increment per allocation, on the
//! threads that count (the loop's; not the diagnostics thread's).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
/// Developer aid: with KESTREL_ALLOC_TRACE set, the first few steady-state
/// allocations print a backtrace (to find who allocates in a loop).
static TRACE_LEFT: AtomicU64 = AtomicU64::new(0);
thread_local! {
    static IN_TRACE: core::cell::Cell<bool> = const { core::cell::Cell::new(false) };
    /// This thread's allocations are not the loop's (the diagnostics thread's, see
    /// [`exclude_this_thread`]).
    static EXCLUDED: core::cell::Cell<bool> = const { core::cell::Cell::new(false) };
}

/// Leave this thread's allocations (and its iceoryx2 loans) out of the counts: a
/// helper thread beside the loop (`crate::diag`), whose work is not the loop's.
pub fn exclude_this_thread() {
    EXCLUDED.with(|e| e.set(true));
}

/// Whether this thread's allocations count (false on an excluded thread, and while
/// a thread's locals are being torn down).
#[inline]
pub fn counted_thread() -> bool {
    EXCLUDED.try_with(|e| !e.get()).unwrap_or(false)
}

#[inline]
fn count() {
    if counted_thread() {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

fn trace(size: usize) {
    if TRACE_LEFT.load(Ordering::Relaxed) == 0 || !counted_thread() {
        return;
    }
    let _ = IN_TRACE.try_with(|t| {
        // Taken only while some are left (two threads may both look at the last one).
        if !t.get() && TRACE_LEFT.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |n| n.checked_sub(1)).is_ok() {
            t.set(true);
            eprintln!("allocation of {size} B in steady state:\n{}", std::backtrace::Backtrace::force_capture());
            t.set(false);
        }
    });
}

pub struct CountingAllocator;

// SAFETY: every method forwards to the system allocator with the caller's arguments
// unchanged (so its contract is met exactly as the caller met ours); the counting
// beside it (and the opt-in trace, guarded against re-entry) never touches the memory
// handed out.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        trace(l.size());
        // SAFETY: the caller's GlobalAlloc contract, passed on unchanged.
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        count();
        // SAFETY: the caller's GlobalAlloc contract, passed on unchanged.
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: the caller's GlobalAlloc contract, passed on unchanged.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        // SAFETY: the caller's GlobalAlloc contract, passed on unchanged.
        unsafe { System.realloc(p, l, n) }
    }
}

/// Allocations so far in this process (0 forever if the binary does not install
/// [`CountingAllocator`]).
pub fn allocations() -> u64 {
    ALLOCATIONS.load(Ordering::Relaxed)
}

/// Counts allocations between two points of a loop: `arm` at cycle `from`, read at
/// the end.
#[derive(Debug, Clone, Copy, Default)]
pub struct SteadyStateAllocs {
    start: Option<(u64, u64)>,
    end: Option<(u64, u64, u64)>,
    armed_at_cycle: u64,
}

/// What a steady-state loop allocated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AllocReport {
    pub allocations: u64,
    /// iceoryx2 loans in the same span (one upstream allocation each).
    pub iceoryx2_loans: u64,
    pub cycles: u64,
}

impl AllocReport {
    /// Allocations the loop made beyond iceoryx2's one per loan: ours. Must be 0.
    pub fn own(&self) -> i64 {
        self.allocations as i64 - self.iceoryx2_loans as i64
    }
}

/// Cycles a loop runs before it counts as steady (connections, first-use caches).
pub const WARMUP_CYCLES: u64 = 1000;

impl SteadyStateAllocs {
    #[inline]
    pub fn on_cycle(&mut self, cycle: u64) {
        if self.start.is_none() && cycle >= WARMUP_CYCLES {
            self.start = Some((allocations(), crate::ipc::loans()));
            self.armed_at_cycle = cycle;
            if std::env::var_os("KESTREL_ALLOC_TRACE").is_some() {
                TRACE_LEFT.store(8, Ordering::Relaxed);
            }
        }
    }

    /// The loop has ended: what follows (teardown, results) is not steady state.
    pub fn freeze(&mut self, cycle: u64) {
        if self.start.is_some() && self.end.is_none() {
            self.end = Some((allocations(), crate::ipc::loans(), cycle));
        }
    }

    /// From armed to frozen (or now); None if the loop never reached steady state.
    pub fn report(&self, cycle: u64) -> Option<AllocReport> {
        let (a1, l1, c1) = self.end.unwrap_or((allocations(), crate::ipc::loans(), cycle));
        self.start.map(|(a, l)| AllocReport {
            allocations: a1 - a,
            iceoryx2_loans: l1 - l,
            cycles: c1 - self.armed_at_cycle,
        })
    }
}
