//! Futex wake-ups: the `ipc.events = "futex"` inboxes.
//!
//! One page of shared memory per service inbox (`/dev/shm/kst_<instance>_wake_<service>.futex`,
//! mode 0600, created by the launcher before any service starts) holds two words:
//! a generation counter that every notify advances, and the number of waiters. A
//! notify is one atomic add and, only when someone sleeps, one `FUTEX_WAKE`; a wait
//! is a `FUTEX_WAIT` on the generation it last saw, with a relative CLOCK_MONOTONIC
//! timeout (an hrtimer: no jiffy rounding); in lockstep, one `sched_yield` and a look
//! first ([`FutexInbox::set_yield`]). This is what a POSIX semaphore is made
//! of, without iceoryx2's semaphore wait, which polls with an adaptive
//! spin/yield/sleep loop when asked for a timeout (bad for a SCHED_FIFO thread on a
//! shared CPU).
//!
//! Why it cannot wedge: a waiter always waits with a timeout (the runtime's slice),
//! so a notifier that died only leaves it on its watchdog; a waiter that died
//! leaves a waiter count behind, which costs later notifies a harmless
//! `FUTEX_WAKE` until the inbox's owner opens it again and resets it. EINTR (a
//! SIGSTOP/SIGCONT, a debugger) is an early return, never an error.

use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

/// The shared page: [generation, waiters, wake_at].
const LEN: usize = 4096;

/// Where an instance's futex inbox for `service` lives.
pub fn path_of(instance: &str, service: &str) -> PathBuf {
    PathBuf::from(format!("/dev/shm/kst_{instance}_wake_{service}.futex"))
}

struct Mapping {
    ptr: *mut u8,
}

// SAFETY: the mapping is shared memory accessed only through atomics.
unsafe impl Send for Mapping {}

impl Mapping {
    fn open(path: &Path, create: bool) -> io::Result<Mapping> {
        use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
        let mut o = std::fs::OpenOptions::new();
        o.read(true).write(true).mode(0o600).custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC);
        if create {
            // Exclusive: a file planted under our name is refused, never reused.
            o.create_new(true);
        }
        let f: File = o.open(path).map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
        let m = f.metadata()?;
        // SAFETY: geteuid has no preconditions.
        let me = unsafe { libc::geteuid() };
        if m.uid() != me || m.mode() & 0o077 != 0 {
            return Err(io::Error::new(
                io::ErrorKind::PermissionDenied,
                format!("{}: owned by uid {} with mode {:o}; refusing a wake-up anyone else can touch", path.display(), m.uid(), m.mode() & 0o777),
            ));
        }
        if create {
            f.set_len(LEN as u64)?;
        } else if m.len() < LEN as u64 {
            return Err(io::Error::new(io::ErrorKind::InvalidData, format!("{}: shorter than a page", path.display())));
        }
        // SAFETY: a fresh shared mapping of a file we hold open, of its length.
        let ptr = unsafe {
            libc::mmap(core::ptr::null_mut(), LEN, libc::PROT_READ | libc::PROT_WRITE, libc::MAP_SHARED, std::os::fd::AsRawFd::as_raw_fd(&f), 0)
        };
        if ptr == libc::MAP_FAILED {
            return Err(io::Error::last_os_error());
        }
        Ok(Mapping { ptr: ptr.cast() })
    }

    fn generation(&self) -> &AtomicU32 {
        // SAFETY: the page is mapped for our lifetime; offset 0 is 4-aligned.
        unsafe { &*(self.ptr as *const AtomicU32) }
    }

    fn waiters(&self) -> &AtomicU32 {
        // SAFETY: as above, offset 4.
        unsafe { &*(self.ptr.add(4) as *const AtomicU32) }
    }

    /// The generation at which the sleeping waiter wants to be woken (see
    /// [`FutexInbox::wait_for`]).
    fn wake_at(&self) -> &AtomicU32 {
        // SAFETY: as above, offset 8.
        unsafe { &*(self.ptr.add(8) as *const AtomicU32) }
    }
}

impl Drop for Mapping {
    fn drop(&mut self) {
        // SAFETY: unmapping exactly what `open` mapped.
        unsafe { libc::munmap(self.ptr.cast(), LEN) };
    }
}

/// Creates the inbox file (the launcher, before any service starts). Fails if it
/// exists.
pub fn create(path: &Path) -> io::Result<()> {
    Mapping::open(path, true).map(drop)
}

fn futex(word: &AtomicU32, op: libc::c_int, val: u32, timeout: Option<&libc::timespec>) -> libc::c_long {
    // SAFETY: a futex syscall on a word of a shared mapping we keep mapped; the
    // timespec, if any, outlives the call. Shared (not FUTEX_PRIVATE): the word is
    // in another process's mapping too.
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            op,
            val,
            timeout.map_or(core::ptr::null(), |t| t as *const libc::timespec),
            core::ptr::null::<u32>(),
            0u32,
        )
    }
}

/// The consumer's end: one per service.
pub struct FutexInbox {
    map: Mapping,
    /// The generation the last wait returned at (a cell: waits take `&self`).
    seen: core::cell::Cell<u32>,
    /// Whether a wait yields the CPU once and looks again before it sleeps.
    yield_first: bool,
}

impl FutexInbox {
    /// Opens the service's inbox (created by the launcher) and resets its waiter
    /// count: only its owner waits on it.
    pub fn open(path: &Path) -> io::Result<FutexInbox> {
        let map = Mapping::open(path, false)?;
        map.waiters().store(0, Ordering::SeqCst);
        let seen = core::cell::Cell::new(map.generation().load(Ordering::SeqCst));
        Ok(FutexInbox { map, seen, yield_first: false })
    }

    /// Waits first give the CPU away once with `sched_yield` and look again before
    /// they sleep (see [`Self::wait_for`]). Only for a thread at normal priority: a
    /// SCHED_FIFO thread's yield passes its CPU to no lower one.
    pub fn set_yield(&mut self, on: bool) {
        self.yield_first = on;
    }

    /// The notify count (the generation) where the last wait left it.
    #[inline]
    pub fn notifies_seen(&self) -> u32 {
        self.seen.get()
    }

    /// No notify since the last wait returned (or since the inbox was opened).
    #[inline]
    pub fn quiet_since_wait(&self) -> bool {
        self.map.generation().load(Ordering::SeqCst) == self.seen.get()
    }

    /// Blocks until notified or `timeout`; true when notified since the last call.
    pub fn wait(&self, timeout: Duration) -> bool {
        self.wait_for(1, timeout)
    }

    /// Blocks until `n` notifies have come since the last call, or `timeout`, or a
    /// signal; true when notified at all since the last call. A consumer that needs
    /// both of its inputs asks for 2 and sleeps through the first: the notifier only
    /// wakes it once the generation reaches its `wake_at`. Fewer come in time: the
    /// timeout, as for one.
    ///
    /// With [`Self::set_yield`], the wait first gives the CPU away once and looks
    /// again, without telling the notifiers it waits. On the CPU a lockstep chain
    /// shares, the processes then take turns in the chain's order: each finds its
    /// input there when its turn comes, and a notify is one atomic add, with no
    /// FUTEX_WAKE and no sleep and wake-up in the scheduler. A wait whose input is
    /// not there after its turn sleeps as without; its wake-up puts it back in the
    /// order. Never a busy loop: one yield, then the futex.
    pub fn wait_for(&self, n: u32, timeout: Duration) -> bool {
        let g = self.map.generation();
        let seen = self.seen.get();
        let reached = |now: u32| now.wrapping_sub(seen) >= n.max(1);
        let now = g.load(Ordering::SeqCst);
        if reached(now) {
            self.seen.set(now);
            return true;
        }
        if self.yield_first {
            // SAFETY: sched_yield has no preconditions.
            unsafe { libc::sched_yield() };
            let now = g.load(Ordering::SeqCst);
            if reached(now) {
                self.seen.set(now);
                return true;
            }
            // A termination signal that came in the yield would not cut the sleep
            // short: return now, as a signal in the sleep does.
            if crate::rt::termination_requested() {
                self.seen.set(now);
                return now != seen;
            }
        }
        // Taken after the yield, so a turn that brings the input reads no clock; only
        // lockstep yields, whose timeout is the runtime's 100 ms slice, against the
        // microseconds of a yield.
        let deadline = std::time::Instant::now() + timeout;
        // Published before the waiter count (all SeqCst, as the notifier's add and
        // its looks at the count and at wake_at): one of us sees the other.
        self.map.wake_at().store(seen.wrapping_add(n.max(1)), Ordering::SeqCst);
        self.map.waiters().fetch_add(1, Ordering::SeqCst);
        loop {
            let cur = g.load(Ordering::SeqCst);
            if reached(cur) {
                break;
            }
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                break;
            }
            let ts = libc::timespec { tv_sec: left.as_secs() as libc::time_t, tv_nsec: left.subsec_nanos() as libc::c_long };
            // 0: woken; EAGAIN: it moved before we slept (look again); ETIMEDOUT;
            // EINTR: a signal, an early return.
            let rc = futex(g, libc::FUTEX_WAIT, cur, Some(&ts));
            if rc != 0 && std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR) {
                break;
            }
        }
        self.map.waiters().fetch_sub(1, Ordering::SeqCst);
        let now = g.load(Ordering::SeqCst);
        self.seen.set(now);
        now != seen
    }
}

/// The producer's end: one per (publisher, consumer).
pub struct FutexWake {
    map: Mapping,
}

impl FutexWake {
    pub fn open(path: &Path) -> io::Result<FutexWake> {
        Ok(FutexWake { map: Mapping::open(path, false)? })
    }

    /// Advances the generation; wakes the waiter only if one sleeps and the
    /// generation reached the one it asked for.
    pub fn notify(&self) {
        let g = self.map.generation().fetch_add(1, Ordering::SeqCst).wrapping_add(1);
        if self.map.waiters().load(Ordering::SeqCst) > 0 {
            // Reached, on the wrapping counter: within half its range past wake_at.
            let due = g.wrapping_sub(self.map.wake_at().load(Ordering::SeqCst)) < 1 << 31;
            if due {
                let _ = futex(self.map.generation(), libc::FUTEX_WAKE, i32::MAX as u32, None);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    struct File_(PathBuf);
    impl Drop for File_ {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }

    fn fresh(tag: &str) -> File_ {
        let p = path_of(&format!("futextest{}{tag}", std::process::id()), "attitude");
        let _ = std::fs::remove_file(&p);
        create(&p).unwrap();
        File_(p)
    }

    #[test]
    fn a_notify_before_the_wait_is_not_lost_and_a_quiet_inbox_times_out() {
        let f = fresh("a");
        let inbox = FutexInbox::open(&f.0).unwrap();
        let wake = FutexWake::open(&f.0).unwrap();
        wake.notify();
        assert!(inbox.wait(Duration::from_secs(5)), "the notify before the wait counts");
        let t = Instant::now();
        assert!(!inbox.wait(Duration::from_millis(20)), "nothing since");
        assert!(t.elapsed() >= Duration::from_millis(20));
    }

    #[test]
    fn the_inbox_is_quiet_after_a_wait_until_the_next_notify() {
        let f = fresh("q");
        let inbox = FutexInbox::open(&f.0).unwrap();
        let wake = FutexWake::open(&f.0).unwrap();
        assert!(inbox.quiet_since_wait(), "nothing since it opened");
        wake.notify();
        assert!(!inbox.quiet_since_wait(), "a notify before the wait");
        assert!(inbox.wait(Duration::from_secs(5)));
        assert!(inbox.quiet_since_wait(), "the wait took it");
        wake.notify();
        assert!(!inbox.quiet_since_wait(), "a notify after the wait");
    }

    #[test]
    fn a_notify_from_another_thread_wakes_a_sleeping_waiter() {
        let f = fresh("b");
        let inbox = FutexInbox::open(&f.0).unwrap();
        let p = f.0.clone();
        let h = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(50));
            FutexWake::open(&p).unwrap().notify();
        });
        let t = Instant::now();
        assert!(inbox.wait(Duration::from_secs(5)));
        assert!(t.elapsed() < Duration::from_secs(4), "woken, not timed out");
        h.join().unwrap();
    }

    #[test]
    fn a_signal_during_the_wait_is_an_early_return_not_an_error() {
        extern "C" fn nothing(_: libc::c_int) {}
        // SAFETY: an empty handler for SIGUSR1, without SA_RESTART, so the wait
        // sees EINTR.
        unsafe {
            let mut sa: libc::sigaction = core::mem::zeroed();
            sa.sa_sigaction = nothing as *const () as usize;
            libc::sigaction(libc::SIGUSR1, &sa, core::ptr::null_mut());
        }
        let f = fresh("c");
        let inbox = FutexInbox::open(&f.0).unwrap();
        // SAFETY: pthread_self of the waiting thread, signalled from a helper.
        let me = unsafe { libc::pthread_self() };
        let h = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(50));
            unsafe { libc::pthread_kill(me, libc::SIGUSR1) };
        });
        let t = Instant::now();
        assert!(!inbox.wait(Duration::from_secs(5)), "interrupted, not notified");
        assert!(t.elapsed() < Duration::from_secs(4), "returned at the signal");
        h.join().unwrap();
    }

    #[test]
    fn a_waiter_for_two_sleeps_through_the_first_notify_and_wakes_at_the_second() {
        for_two(false);
    }

    #[test]
    fn so_does_a_waiter_that_yields_first() {
        for_two(true);
    }

    fn for_two(yield_first: bool) {
        let f = fresh(if yield_first { "ey" } else { "e" });
        let mut inbox = FutexInbox::open(&f.0).unwrap();
        inbox.set_yield(yield_first);
        let p = f.0.clone();
        let woke = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let w = woke.clone();
        let h = std::thread::spawn(move || {
            let wake = FutexWake::open(&p).unwrap();
            std::thread::sleep(Duration::from_millis(50));
            wake.notify();
            std::thread::sleep(Duration::from_millis(100));
            // Still asleep after the first notify.
            let early = w.load(std::sync::atomic::Ordering::SeqCst);
            wake.notify();
            early
        });
        let t = Instant::now();
        assert!(inbox.wait_for(2, Duration::from_secs(5)));
        woke.store(true, std::sync::atomic::Ordering::SeqCst);
        let waited = t.elapsed();
        assert!(!h.join().unwrap(), "woken by the first of two notifies");
        assert!(waited >= Duration::from_millis(140) && waited < Duration::from_secs(4), "{waited:?}");
        // One short of two within the timeout: the timeout, reporting the one.
        FutexWake::open(&f.0).unwrap().notify();
        let t = Instant::now();
        assert!(inbox.wait_for(2, Duration::from_millis(30)));
        assert!(t.elapsed() >= Duration::from_millis(30));
    }

    #[test]
    fn a_yield_that_sees_nothing_falls_asleep_and_a_notify_then_wakes_it() {
        let f = fresh("z");
        let mut inbox = FutexInbox::open(&f.0).unwrap();
        inbox.set_yield(true);
        let p = f.0.clone();
        let h = std::thread::spawn(move || {
            let wake = FutexWake::open(&p).unwrap();
            let t = Instant::now();
            while wake.map.waiters().load(Ordering::SeqCst) == 0 && t.elapsed() < Duration::from_secs(10) {
                std::thread::sleep(Duration::from_millis(1));
            }
            let asleep = wake.map.waiters().load(Ordering::SeqCst);
            wake.notify();
            asleep
        });
        assert!(inbox.wait(Duration::from_secs(30)));
        assert_eq!(h.join().unwrap(), 1, "past its one yield the waiter registers to sleep on the futex");
        // With nothing to come, the timeout still bounds the whole wait.
        let t = Instant::now();
        assert!(!inbox.wait(Duration::from_millis(30)));
        assert!(t.elapsed() >= Duration::from_millis(30));
    }

    #[test]
    fn a_planted_file_is_refused_and_create_never_reuses_one() {
        let f = fresh("d");
        assert!(create(&f.0).is_err(), "exclusive");
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&f.0, std::fs::Permissions::from_mode(0o666)).unwrap();
        let e = FutexInbox::open(&f.0).err().expect("refused");
        assert!(e.to_string().contains("refusing"), "{e}");
    }
}
