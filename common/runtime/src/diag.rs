//! A service's timing samples leave its loop without an IPC publish on the chain's
//! critical path.
//!
//! On a CPU the chain's services share, everything one of them does between its
//! output and its next wait delays the next one. The trace of docs/design.md §3.6
//! found the timing publish (a loan and a send on memory the other services had just
//! evicted), with the look at the launcher's topic, a third of the time from one
//! service's output to the next one's wake. So the loop only copies each
//! [`TimingSample`] into a wait-free single-producer ring ([`rtrb`]: a push is an
//! atomic load and store on memory the loop owns, no syscall, no allocation), and a thread of
//! the service's own, at normal priority and kept off the chain's CPUs (it is started
//! before the loop thread is pinned and raised, so it inherits neither, and it wakes
//! where its wake-ups evict nothing of the chain's), publishes what the ring holds
//! every [`DIAG_PERIOD`]: the pattern of ROS 2's `realtime_tools::RealtimePublisher`
//! and of PX4's logger, the real-time side never waiting on the non-real-time one.
//!
//! The samples are the same, in the same order, on the same topic; they reach a
//! reader up to a period later. A full ring drops the newest and counts it (a
//! diagnostic never stops a loop). The thread blocks every signal, so a SIGTERM
//! still cuts the loop thread's wait short, and its allocations and loans are left
//! out of the loop's steady-state count.

use crate::ipc::{Bus, IpcError, Pub};
use kestrel_common::config::Mode;
use kestrel_common::samples::{ServiceKind, TimingSample};
use kestrel_common::topology;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// How often the diagnostics thread publishes what the ring holds, in realtime.
pub const DIAG_PERIOD: Duration = Duration::from_millis(10);

/// In lockstep, where a chain at about 45 000 cycles a second fills a period of 10 ms
/// with 450 samples, near the logger's buffer of 512 on the topic: 2 ms, so a burst
/// is a fifth of it.
pub const LOCKSTEP_DIAG_PERIOD: Duration = Duration::from_millis(2);

/// Timing samples the ring holds: 4 s of a 500 Hz loop, and more than a lockstep
/// chain (about 45 000 cycles a second) fills in four periods.
pub const TIMING_RING: usize = 2048;

/// The diagnostics thread's stack (iceoryx2's node and publisher creation need
/// some tens of KiB).
const DIAG_STACK_BYTES: usize = 256 * 1024;

/// The loop's end of its timing topic.
pub struct TimingOutbox {
    tx: rtrb::Producer<TimingSample>,
    dropped: u64,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl TimingOutbox {
    /// Start `kind`'s diagnostics thread on `instance`'s bus (a node of its own,
    /// `<service>-diag`), once its publisher is open, on the CPUs `cpus` (none: the
    /// kernel's choice). Call it before the loop thread's scheduling is applied.
    pub fn open(instance: &str, kind: ServiceKind, mode: Mode, cpus: Vec<usize>) -> Result<Self, IpcError> {
        one_malloc_arena();
        let (tx, rx) = rtrb::RingBuffer::new(TIMING_RING);
        let stop = Arc::new(AtomicBool::new(false));
        let (opened_tx, opened) = std::sync::mpsc::sync_channel(1);
        let (inst, flag) = (instance.to_string(), stop.clone());
        let thread = with_signals_blocked(|| {
            // A small stack: mlockall locks all of it, and the thread needs little.
            std::thread::Builder::new().name(format!("{}-diag", kind.name())).stack_size(DIAG_STACK_BYTES).spawn(move || {
                crate::alloc_count::exclude_this_thread();
                if !cpus.is_empty() {
                    if let Err(e) = crate::rt::set_cpus(&cpus) {
                        eprintln!("{}: diagnostics thread: scheduling: {e}", kind.name());
                    }
                }
                let port = Bus::open(&inst, &format!("{}-diag", kind.name()), mode)
                    .and_then(|bus| bus.publisher(topology::timing(kind)).map(|p| (bus, p)));
                match port {
                    Ok((_bus, publisher)) => {
                        let _ = opened_tx.send(Ok(()));
                        let period = if mode == Mode::Lockstep { LOCKSTEP_DIAG_PERIOD } else { DIAG_PERIOD };
                        publish_until_stopped(&publisher, rx, &flag, period);
                    }
                    Err(e) => {
                        let _ = opened_tx.send(Err(e));
                    }
                }
            })
        })
        .map_err(|e| IpcError::Io { op: "diagnostics thread", cause: e.to_string() })?;
        let ready = opened.recv().unwrap_or_else(|_| Err(IpcError::Io { op: "diagnostics thread", cause: "it ended before its port opened".into() }));
        if let Err(e) = ready {
            let _ = thread.join();
            return Err(e);
        }
        Ok(Self { tx, dropped: 0, stop, thread: Some(thread) })
    }

    /// Hand one sample to the diagnostics thread; a full ring drops it, counted.
    #[inline]
    pub fn push(&mut self, t: TimingSample) {
        if self.tx.push(t).is_err() {
            self.dropped += 1;
        }
    }

    /// Samples a full ring dropped.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Publish what is left and end the thread (the run is over).
    pub fn close(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for TimingOutbox {
    fn drop(&mut self) {
        self.close();
    }
}

/// Every period, everything in the ring to the topic; at stop (or once the loop's
/// end is gone), what is left, then return.
fn publish_until_stopped(publisher: &Pub<TimingSample>, mut rx: rtrb::Consumer<TimingSample>, stop: &AtomicBool, period: Duration) {
    loop {
        // Looked at before the drain, so what was pushed before the stop goes out.
        let last = stop.load(Ordering::Acquire) || rx.is_abandoned();
        while let Ok(t) = rx.pop() {
            // A diagnostic: a failed send is dropped (the topic overflows, never blocks).
            let _ = publisher.send(t);
        }
        if last {
            return;
        }
        // std's sleep resumes after a signal; this thread blocks them all anyway.
        std::thread::sleep(period);
    }
}

/// Keep every thread of the process on glibc's main malloc arena. A second thread
/// would get an arena of its own, a 64 MiB reservation that `mlockall` counts as
/// locked (VmLck) though it is never resident: 64 MiB "locked" per service. Sharing
/// the arena costs the loop no lock in steady state: its one allocation per loan
/// (iceoryx2's 48 bytes), freed at the send and made again at the next, stays in
/// the thread's own cache (glibc's tcache, per size up to 1 KiB), which takes no
/// lock. Only a loop that held more than tcache's seven blocks of one size at once
/// would take the arena's lock, which the diagnostics thread may hold (unboosted).
fn one_malloc_arena() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets an allocator parameter; called before the second
    // thread exists.
    unsafe {
        libc::mallopt(libc::M_ARENA_MAX, 1);
    }
}

/// Run `f` (a thread spawn) with every signal blocked, so the new thread inherits a
/// full mask: a signal meant for the process then goes to the loop thread, whose
/// wait it cuts short.
fn with_signals_blocked<R>(f: impl FnOnce() -> R) -> R {
    // SAFETY: sigfillset and pthread_sigmask on locals of this frame; the old mask is
    // restored before returning.
    unsafe {
        let mut all: libc::sigset_t = core::mem::zeroed();
        let mut old: libc::sigset_t = core::mem::zeroed();
        libc::sigfillset(&mut all);
        libc::pthread_sigmask(libc::SIG_BLOCK, &all, &mut old);
        let r = f();
        libc::pthread_sigmask(libc::SIG_SETMASK, &old, core::ptr::null_mut());
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_common::samples::Header;

    #[test]
    fn every_pushed_sample_is_published_in_order_by_the_thread_and_the_close_flushes_the_rest() {
        let inst = format!("diagt{}", std::process::id());
        let bus = Bus::open(&inst, "reader", Mode::Realtime).unwrap();
        let mut out = TimingOutbox::open(&inst, ServiceKind::Rig, Mode::Realtime, vec![]).unwrap();
        let (sub, publishers) = bus.observer(topology::timing(ServiceKind::Rig)).unwrap();
        assert_eq!(publishers, 1, "the thread's publisher is open once open returns");
        for k in 0..200 {
            out.push(TimingSample { header: Header { seq: k, ..Default::default() }, ..Default::default() });
        }
        out.close();
        let mut seen = Vec::new();
        while let Some(s) = sub.try_recv().unwrap() {
            seen.push(s.header.seq);
        }
        assert_eq!(seen, (0..200).collect::<Vec<_>>());
        assert_eq!(out.dropped(), 0);
        drop((sub, bus, out));
        Bus::remove_stale(&inst);
    }

    #[test]
    fn a_full_ring_drops_and_counts_instead_of_waiting() {
        let inst = format!("diagf{}", std::process::id());
        let mut out = TimingOutbox::open(&inst, ServiceKind::Position, Mode::Realtime, vec![]).unwrap();
        // The thread sleeps between drains: far more than the ring, at once.
        for _ in 0..TIMING_RING * 64 {
            out.push(TimingSample::default());
        }
        assert!(out.dropped() > 0, "a full ring drops");
        out.close();
        drop(out);
        Bus::remove_stale(&inst);
    }

    #[test]
    fn the_diagnostics_thread_takes_no_signal() {
        let inst = format!("diags{}", std::process::id());
        let out = TimingOutbox::open(&inst, ServiceKind::Attitude, Mode::Realtime, vec![]).unwrap();
        // The thread's mask as the kernel sees it: SigBlk in its status, found by its name.
        let task = std::fs::read_dir("/proc/self/task").unwrap().flatten().find_map(|e| {
            let comm = std::fs::read_to_string(e.path().join("comm")).ok()?;
            (comm.trim() == "attitude-diag").then(|| e.path())
        });
        let status = std::fs::read_to_string(task.expect("the thread is listed by its name").join("status")).unwrap();
        let blk = status.lines().find_map(|l| l.strip_prefix("SigBlk:")).unwrap().trim();
        let mask = u64::from_str_radix(blk, 16).unwrap();
        for sig in [libc::SIGTERM, libc::SIGINT, libc::SIGUSR1] {
            assert!(mask >> (sig - 1) & 1 == 1, "signal {sig} not blocked: SigBlk {blk}");
        }
        drop(out);
        Bus::remove_stale(&inst);
    }
}
