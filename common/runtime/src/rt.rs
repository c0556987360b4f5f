//! Real-time scheduling helpers for a service's loop thread (Linux only).
//!
//! A service calls [`apply`] once, from the thread that runs its loop, to pin
//! it to a CPU, raise it to `SCHED_FIFO`, lock memory and pre-fault the stack.
//! The OS may refuse any of these (no `CAP_SYS_NICE`, `RLIMIT_MEMLOCK`, a CPU
//! that does not exist); a refusal is recorded in [`SchedReport::problems`]
//! rather than aborting, so the service still runs — only with weaker timing —
//! and the launcher can say why. The report always describes what is really in
//! effect afterwards, read back from the kernel, never what was asked for.

use std::io;
use std::mem;
use std::ptr;

/// What a service asks of the OS for its loop thread.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SchedRequest {
    /// Pin the calling thread to this CPU only.
    pub cpu: Option<usize>,
    /// Switch the calling thread to `SCHED_FIFO` with this priority (1..=99).
    pub fifo_priority: Option<i32>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`: no page faults to disk in the loop.
    /// Process-wide, not per thread.
    pub mlockall: bool,
    /// Touch this many bytes of stack now so the loop never faults on it.
    /// Capped at [`PREFAULT_STACK_CAP`].
    pub prefault_stack_bytes: usize,
}

/// The scheduling state actually in effect for a thread, plus any refusals.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SchedReport {
    /// The `libc::SCHED_*` policy in effect.
    pub policy: i32,
    /// The real-time priority (0 for the non-real-time policies).
    pub priority: i32,
    /// The CPU the thread is pinned to, if its affinity mask has exactly one CPU.
    pub cpu: Option<usize>,
    /// Whether the process has locked memory (`VmLck` > 0 in `/proc/self/status`).
    pub locked: bool,
    /// Each refusal, human readable, e.g.
    /// `"SCHED_FIFO priority 80 refused: Operation not permitted (EPERM)"`.
    pub problems: Vec<String>,
}

impl SchedReport {
    /// The name of [`SchedReport::policy`], for logs.
    pub fn policy_name(&self) -> &'static str {
        policy_name(self.policy)
    }
}

/// A new private directory `<base>/<tag>-XXXXXX` made by mkdtemp(3): a unique,
/// unpredictable name, mode 0700, created atomically (an existing path or link there
/// is never used). The base is `$XDG_RUNTIME_DIR` when set, else the temp directory.
pub fn private_dir(tag: &str) -> io::Result<std::path::PathBuf> {
    let base = std::env::var_os("XDG_RUNTIME_DIR")
        .map(std::path::PathBuf::from)
        .filter(|p| p.is_dir())
        .unwrap_or_else(std::env::temp_dir);
    private_dir_in(&base, tag)
}

/// [`private_dir`] under a given base directory.
pub fn private_dir_in(base: &std::path::Path, tag: &str) -> io::Result<std::path::PathBuf> {
    use std::os::unix::ffi::OsStringExt;
    let template = base.join(format!("{tag}-XXXXXX"));
    let mut bytes = template.into_os_string().into_vec();
    bytes.push(0);
    // SAFETY: a NUL-terminated, writable buffer that mkdtemp fills in place.
    let p = unsafe { libc::mkdtemp(bytes.as_mut_ptr() as *mut libc::c_char) };
    if p.is_null() {
        return Err(io::Error::last_os_error());
    }
    bytes.pop();
    Ok(std::path::PathBuf::from(std::ffi::OsString::from_vec(bytes)))
}

/// This user's own runtime directory, `<temp>/kestrel-<uid>` (mode 0700): it holds
/// the instance locks and iceoryx2's node and service records. Created if missing;
/// an existing path is used only if it is a real directory (not a link) owned by this
/// user and closed to everyone else, so another user can neither squat nor read it.
pub fn user_runtime_dir() -> io::Result<std::path::PathBuf> {
    // SAFETY: getuid has no preconditions.
    let uid = unsafe { libc::getuid() };
    private_subdir(&std::env::temp_dir().join(format!("kestrel-{uid}")))
}

/// `dir`, created with mode 0700 if missing, and checked to be this user's own
/// private directory (not a link, owner = uid, no group/other bits).
pub fn private_subdir(dir: &std::path::Path) -> io::Result<std::path::PathBuf> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    // SAFETY: getuid has no preconditions.
    let uid = unsafe { libc::getuid() };
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => {}
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(e),
    }
    let m = std::fs::symlink_metadata(dir)?;
    // What is wrong with it, said plainly: nothing in it is used.
    let wrong = if m.file_type().is_symlink() {
        Some("it is a symbolic link".to_string())
    } else if !m.is_dir() {
        Some("it is not a directory".to_string())
    } else if m.uid() != uid {
        Some(format!("it belongs to uid {}, not to this user (uid {uid})", m.uid()))
    } else if m.permissions().mode() & 0o077 != 0 {
        Some(format!("its mode is {:04o}: other users may write or read it (it must be 0700)", m.permissions().mode() & 0o7777))
    } else {
        None
    };
    if let Some(w) = wrong {
        return Err(io::Error::new(
            io::ErrorKind::PermissionDenied,
            format!(
                "{} is not this user's private directory: {w}. Remove it (if it is not yours, ask whoever made it), or set TMPDIR to a directory of your own",
                dir.display()
            ),
        ));
    }
    Ok(dir.to_path_buf())
}

/// An exclusive lock on a name, held while the returned file is open: `flock` on
/// `<temp>/kestrel-<uid>/<name>.lock` in [`user_runtime_dir`], so another user can
/// neither take the lock nor squat its path. The kernel drops the lock when the
/// holder dies, however it dies, so a killed holder never blocks the next one.
pub fn lock_exclusive(name: &str) -> io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    use std::os::unix::io::AsRawFd;
    let dir = user_runtime_dir()?;
    let path = dir.join(format!("{name}.lock"));
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .mode(0o600)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .open(&path)?;
    // SAFETY: flock on a descriptor we own.
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(file)
}

/// Where the kernel takes PM QoS requests on the CPUs' idle exit latency.
pub const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

/// A PM QoS request on [`CPU_DMA_LATENCY`]: while it is held, no CPU enters an idle
/// state whose exit latency is above its µs (0: idle CPUs poll rather than halt). The
/// kernel keeps the lowest of all requests and drops this one when its file closes,
/// however the holder ends, so a killed launcher leaves nothing behind.
#[derive(Debug)]
pub struct CpuDmaLatencyRequest {
    _file: std::fs::File,
    us: u32,
}

impl CpuDmaLatencyRequest {
    /// Opens the device and writes the request (a native-endian s32, as the kernel
    /// reads it). Root or write access to the device is needed.
    pub fn hold(us: u32) -> io::Result<Self> {
        use std::io::Write;
        use std::os::unix::fs::OpenOptionsExt;
        let value = i32::try_from(us).map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "above the kernel's s32"))?;
        let named = |e: io::Error| io::Error::new(e.kind(), format!("{CPU_DMA_LATENCY}: {e}"));
        let mut file = std::fs::OpenOptions::new().write(true).custom_flags(libc::O_CLOEXEC).open(CPU_DMA_LATENCY).map_err(named)?;
        // write_all retries EINTR.
        file.write_all(&value.to_ne_bytes()).map_err(named)?;
        Ok(Self { _file: file, us })
    }

    /// The µs this request holds.
    pub fn us(&self) -> u32 {
        self.us
    }
}

/// The name of a libc SCHED_* policy.
pub fn policy_name(policy: i32) -> &'static str {
    match policy {
        libc::SCHED_OTHER => "SCHED_OTHER",
        libc::SCHED_FIFO => "SCHED_FIFO",
        libc::SCHED_RR => "SCHED_RR",
        libc::SCHED_BATCH => "SCHED_BATCH",
        libc::SCHED_IDLE => "SCHED_IDLE",
        _ => "other",
    }
}

/// The most stack [`apply`] will pre-fault. A spawned Rust thread gets 2 MiB
/// by default and the main thread 8 MiB; 512 KiB leaves ample headroom in both
/// so pre-faulting can never be what overflows the stack.
pub const PREFAULT_STACK_CAP: usize = 512 * 1024;

/// Stack bytes touched per recursion level of [`prefault_stack`].
const PREFAULT_CHUNK: usize = 32 * 1024;

/// Applies `req` to the CALLING thread, then returns what is really in effect.
///
/// Order: pin first (so the thread is already on its CPU when it becomes
/// FIFO), then FIFO, then `mlockall`, then pre-fault the stack (after
/// `mlockall` so the touched pages are locked too). Never panics on an OS
/// refusal; each one is appended to the report's `problems`.
pub fn apply(req: &SchedRequest) -> SchedReport {
    let mut problems = Vec::new();

    if let Some(cpu) = req.cpu {
        if let Err(p) = pin_current(cpu) {
            problems.push(p.to_string());
        }
    }

    if let Some(prio) = req.fifo_priority {
        let param = libc::sched_param {
            sched_priority: prio,
        };
        // SAFETY: pthread_self() is always a valid handle for the calling
        // thread and `param` outlives the call.
        let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
        if rc != 0 {
            problems.push(format!("SCHED_FIFO priority {prio} refused: {}", describe_errno(rc)));
        }
    }

    if req.mlockall {
        // SAFETY: plain syscall wrapper, no pointers.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if rc != 0 {
            problems.push(format!("mlockall refused: {}", describe_errno(last_errno())));
        }
    }

    if req.prefault_stack_bytes > 0 {
        let bytes = req.prefault_stack_bytes.min(PREFAULT_STACK_CAP);
        if bytes < req.prefault_stack_bytes {
            problems.push(format!(
                "stack prefault of {} bytes capped at {PREFAULT_STACK_CAP}",
                req.prefault_stack_bytes
            ));
        }
        prefault_stack(bytes);
    }

    let mut report = read_back();
    problems.append(&mut report.problems);
    report.problems = problems;
    report
}

/// Why a thread was not pinned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PinError {
    NoSuchCpu { cpu: usize, have: usize },
    Refused { cpu: usize, why: String },
}

impl core::fmt::Display for PinError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PinError::NoSuchCpu { cpu, have } => write!(f, "no CPU {cpu} on this machine (have {have})"),
            PinError::Refused { cpu, why } => write!(f, "pinning to CPU {cpu} refused: {why}"),
        }
    }
}

impl std::error::Error for PinError {}

/// Pins the calling thread to `cpu`, or says why not.
fn pin_current(cpu: usize) -> Result<(), PinError> {
    // SAFETY: sysconf has no preconditions.
    let configured = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_CONF) };
    let have = usize::try_from(configured).unwrap_or(0);
    // Checked before core_affinity: libc's CPU_SET indexes a fixed-size array
    // and would panic on an id at or beyond CPU_SETSIZE.
    if cpu >= have || cpu >= libc::CPU_SETSIZE as usize {
        return Err(PinError::NoSuchCpu { cpu, have });
    }
    if core_affinity::set_for_current(core_affinity::CoreId { id: cpu }) {
        Ok(())
    } else {
        // core_affinity's Linux path is one sched_setaffinity call, so errno
        // is still that call's.
        Err(PinError::Refused { cpu, why: describe_errno(last_errno()) })
    }
}

/// Touches `bytes` of stack below the caller, one 32 KiB frame per level, so
/// the pages are mapped (and, after `mlockall`, locked) before the loop runs.
/// Recursion rather than one big array keeps each frame small; `black_box`
/// after the recursive call keeps each frame alive and un-elided.
#[inline(never)]
fn prefault_stack(bytes: usize) {
    let mut buf = [0u8; PREFAULT_CHUNK];
    let touched = bytes.min(PREFAULT_CHUNK);
    for i in (0..touched).step_by(4096) {
        // SAFETY: i < PREFAULT_CHUNK, so the pointer is inside `buf`.
        unsafe { ptr::write_volatile(buf.as_mut_ptr().add(i), 1) };
    }
    if bytes > PREFAULT_CHUNK {
        prefault_stack(bytes - PREFAULT_CHUNK);
    }
    std::hint::black_box(&buf);
}

/// Reads the calling thread's policy, priority and affinity from the kernel,
/// and whether the process has locked memory.
pub fn read_back() -> SchedReport {
    let mut report = SchedReport::default();

    let mut policy: libc::c_int = 0;
    // SAFETY: sched_param is plain data; zero is a valid value.
    let mut param: libc::sched_param = unsafe { mem::zeroed() };
    // SAFETY: valid thread handle and out-pointers to live locals.
    let rc = unsafe { libc::pthread_getschedparam(libc::pthread_self(), &mut policy, &mut param) };
    if rc == 0 {
        report.policy = policy & !libc::SCHED_RESET_ON_FORK;
        report.priority = param.sched_priority;
    } else {
        report.problems.push(format!("pthread_getschedparam failed: {}", describe_errno(rc)));
    }

    // SAFETY: cpu_set_t is plain data; all-zero is the empty set.
    let mut set: libc::cpu_set_t = unsafe { mem::zeroed() };
    // SAFETY: pid 0 is the calling thread; the size matches `set`.
    let rc = unsafe { libc::sched_getaffinity(0, mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if rc == 0 {
        let mut only = None;
        let mut count = 0usize;
        for i in 0..libc::CPU_SETSIZE as usize {
            // SAFETY: i < CPU_SETSIZE.
            if unsafe { libc::CPU_ISSET(i, &set) } {
                count += 1;
                only = Some(i);
            }
        }
        report.cpu = if count == 1 { only } else { None };
    } else {
        report.problems.push(format!("sched_getaffinity failed: {}", describe_errno(last_errno())));
    }

    match std::fs::read_to_string("/proc/self/status") {
        Ok(status) => report.locked = vm_lck_kb(&status).is_some_and(|kb| kb > 0),
        Err(e) => report.problems.push(format!("reading /proc/self/status failed: {e}")),
    }

    report
}

/// `VmLck` in kB from a `/proc/*/status` text.
fn vm_lck_kb(status: &str) -> Option<u64> {
    let line = status.lines().find_map(|l| l.strip_prefix("VmLck:"))?;
    line.split_whitespace().next()?.parse().ok()
}

/// Reads `(policy, rt_priority, cpu if pinned to exactly one)` of another
/// process or thread from `/proc`, so a test can check a child from outside.
///
/// With `tid` the thread's `/proc/<pid>/task/<tid>/{stat,status}` are read;
/// without, the process's `/proc/<pid>/{stat,status}` (its main thread).
pub fn read_proc_sched(pid: i32, tid: Option<i32>) -> io::Result<(i32, i32, Option<usize>)> {
    let dir = match tid {
        Some(tid) => format!("/proc/{pid}/task/{tid}"),
        None => format!("/proc/{pid}"),
    };
    let stat = std::fs::read_to_string(format!("{dir}/stat"))?;
    let (policy, prio) = parse_stat_sched(&stat)?;
    let status = std::fs::read_to_string(format!("{dir}/status"))?;
    let list = status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .ok_or_else(|| invalid("no Cpus_allowed_list in status"))?;
    let cpus = parse_cpu_list(list.trim())?;
    let cpu = if cpus.len() == 1 { Some(cpus[0]) } else { None };
    Ok((policy, prio, cpu))
}

/// `(policy, rt_priority)` = fields 41 and 40 (1-based) of a `stat` line.
/// The comm field (2) is parenthesised and may hold spaces or `)`, so fields
/// are counted after the LAST `)`; the first field after it is field 3.
fn parse_stat_sched(stat: &str) -> io::Result<(i32, i32)> {
    let close = stat.rfind(')').ok_or_else(|| invalid("no ')' in stat"))?;
    let fields: Vec<&str> = stat[close + 1..].split_whitespace().collect();
    let field = |n: usize| -> io::Result<i32> {
        fields
            .get(n - 3)
            .ok_or_else(|| invalid("stat too short"))?
            .parse()
            .map_err(|_| invalid("stat field not a number"))
    };
    Ok((field(41)?, field(40)?))
}

/// A kernel CPU list such as `"0-1"`, `"1"` or `"0,2-3"` (common's parser).
fn parse_cpu_list(list: &str) -> io::Result<Vec<usize>> {
    kestrel_common::config::parse_cpu_list(list).ok_or_else(|| invalid("bad CPU list"))
}

fn invalid(msg: &str) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, msg.to_string())
}

/// The "auto" CPU for service `index` of `n_services`, for machines with few
/// cores. Over the N CPUs this process may run on (its affinity mask, e.g. a
/// systemd unit's `CPUAffinity=`), in order:
///
/// - N == 1: everything on that CPU — there is no choice.
/// - N == 2: everything on the second, leaving the first to the OS and launcher;
///   the services share one core rather than compete with housekeeping.
/// - N >= 3: the first stays with the OS and launcher; services go round-robin
///   over the others (`1 + index % (N - 1)`), each on its own core when
///   `n_services <= N - 1`.
///
/// Call it before anything is pinned: a pinned caller's mask has one CPU.
pub fn auto_cpu(index: usize, n_services: usize) -> usize {
    let allowed = allowed_cpus();
    allowed.get(auto_cpu_for(index, n_services, allowed.len())).copied().unwrap_or(0)
}

/// Let the calling thread run on `cpus` only (`sched_setaffinity`); the OS's
/// refusal, as text.
pub fn set_cpus(cpus: &[usize]) -> Result<(), String> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET writes within its bits.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus.iter().filter(|&&c| c < libc::CPU_SETSIZE as usize) {
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    // SAFETY: pid 0 is this thread; the size is that of the set we pass.
    if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) } != 0 {
        return Err(format!("CPUs {cpus:?}: {}", std::io::Error::last_os_error()));
    }
    Ok(())
}

/// The CPUs this thread may run on (`sched_getaffinity`), ascending.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; sched_getaffinity fills it.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: pid 0 is this thread; the size is that of the set we pass.
    let ok = unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) } == 0;
    let cpus: Vec<usize> = if ok {
        // SAFETY: CPU_ISSET reads the set within its CPU_SETSIZE bits.
        (0..libc::CPU_SETSIZE as usize).filter(|&c| unsafe { libc::CPU_ISSET(c, &set) }).collect()
    } else {
        Vec::new()
    };
    if cpus.is_empty() {
        (0..std::thread::available_parallelism().map_or(1, |n| n.get())).collect()
    } else {
        cpus
    }
}

/// The rule of [`auto_cpu`]: the position in the allowed list, with N given, so
/// the rule can be tested on any machine.
fn auto_cpu_for(index: usize, n_services: usize, n_cpus: usize) -> usize {
    debug_assert!(index < n_services.max(1), "service index {index} of {n_services}");
    match n_cpus {
        0 | 1 => 0,
        2 => 1,
        n => 1 + index % (n - 1),
    }
}

/// Sleeps until `deadline_mono_ns` on `CLOCK_MONOTONIC` (absolute, so a loop
/// does not drift by its own work time), resuming after signals.
pub fn sleep_until_ns(deadline_mono_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_mono_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_mono_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remainder pointer may be null
        // with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, ptr::null_mut())
        };
        // clock_nanosleep returns the error number rather than setting errno.
        if rc != libc::EINTR {
            return;
        }
    }
}

/// Now on `CLOCK_MONOTONIC`, in nanoseconds — the clock [`sleep_until_ns`] uses.
pub fn mono_now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid out-pointer. CLOCK_MONOTONIC cannot fail on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    debug_assert_eq!(rc, 0, "clock_gettime(CLOCK_MONOTONIC) failed");
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn last_errno() -> i32 {
    io::Error::last_os_error().raw_os_error().unwrap_or(0)
}

/// `"Operation not permitted (EPERM)"`: the OS message plus the symbolic name,
/// which is what one searches for when a deployment is refused.
fn describe_errno(code: i32) -> String {
    let msg = io::Error::from_raw_os_error(code).to_string();
    let msg = msg.strip_suffix(&format!(" (os error {code})")).unwrap_or(&msg).to_string();
    let name = match code {
        libc::EPERM => "EPERM",
        libc::EINVAL => "EINVAL",
        libc::ESRCH => "ESRCH",
        libc::ENOMEM => "ENOMEM",
        libc::EAGAIN => "EAGAIN",
        libc::EACCES => "EACCES",
        libc::ENOTSUP => "ENOTSUP",
        libc::EFAULT => "EFAULT",
        _ => return format!("{msg} (errno {code})"),
    };
    format!("{msg} ({name})")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The request in force now, the lowest of every holder's (the kernel's default,
    /// 2000 s, when none is held).
    fn cpu_dma_latency_in_force_us() -> io::Result<i32> {
        use std::io::Read;
        let mut b = [0u8; 4];
        std::fs::File::open(CPU_DMA_LATENCY)?.read_exact(&mut b)?;
        Ok(i32::from_ne_bytes(b))
    }

    #[test]
    fn a_held_cpu_dma_latency_request_is_in_force_while_held() {
        // Needs write access to the device (root, as CI runs); without it there is no
        // request to check, and holding one must fail naming the device.
        match CpuDmaLatencyRequest::hold(7) {
            Ok(r) => {
                assert_eq!(r.us(), 7);
                // The kernel keeps the lowest request: ours, or a lower one another
                // flight holds at the same moment.
                let now = cpu_dma_latency_in_force_us().unwrap();
                assert!(now <= 7, "in force {now} µs while 7 is held");
            }
            Err(e) => assert!(e.to_string().contains(CPU_DMA_LATENCY), "{e}"),
        }
        assert!(CpuDmaLatencyRequest::hold(u32::MAX).is_err(), "above an s32");
    }

    /// Runs `f` on a fresh thread so scheduling changes never touch the test
    /// harness's threads.
    fn on_thread<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> T {
        std::thread::spawn(f).join().unwrap()
    }

    #[test]
    fn mono_now_is_monotone() {
        let mut prev = mono_now_ns();
        for _ in 0..1000 {
            let now = mono_now_ns();
            assert!(now >= prev);
            prev = now;
        }
        assert!(prev > 0);
    }

    #[test]
    fn sleep_until_reaches_deadline() {
        for delay_ns in [0u64, 1_000_000, 5_000_000] {
            let deadline = mono_now_ns() + delay_ns;
            sleep_until_ns(deadline);
            assert!(mono_now_ns() >= deadline);
        }
        // A deadline in the past returns at once rather than hanging.
        sleep_until_ns(1);
    }

    #[test]
    fn pin_to_cpu0_without_fifo() {
        let r = on_thread(|| {
            apply(&SchedRequest {
                cpu: Some(0),
                prefault_stack_bytes: 256 * 1024,
                ..Default::default()
            })
        });
        assert_eq!(r.cpu, Some(0), "{r:?}");
        assert_eq!(r.policy, libc::SCHED_OTHER);
        assert_eq!(r.policy_name(), "SCHED_OTHER");
        assert_eq!(r.priority, 0);
        assert!(r.problems.is_empty(), "{:?}", r.problems);
    }

    #[test]
    fn missing_cpu_is_a_problem_not_a_panic() {
        let r = on_thread(|| {
            apply(&SchedRequest {
                cpu: Some(10_000),
                ..Default::default()
            })
        });
        assert_eq!(r.problems.len(), 1, "{:?}", r.problems);
        assert!(r.problems[0].starts_with("no CPU 10000 on this machine (have "), "{:?}", r.problems);
        assert_ne!(r.cpu, Some(10_000));
    }

    #[test]
    fn oversized_prefault_is_capped() {
        let r = on_thread(|| {
            apply(&SchedRequest {
                prefault_stack_bytes: 64 * 1024 * 1024,
                ..Default::default()
            })
        });
        assert_eq!(r.problems.len(), 1, "{:?}", r.problems);
        assert!(r.problems[0].contains("capped"));
    }

    #[test]
    fn proc_agrees_with_read_back() {
        let (proc_, back) = on_thread(|| {
            let back = apply(&SchedRequest {
                cpu: Some(0),
                ..Default::default()
            });
            // SAFETY: no preconditions.
            let (pid, tid) = unsafe { (libc::getpid(), libc::gettid()) };
            (read_proc_sched(pid, Some(tid)).unwrap(), back)
        });
        assert_eq!(proc_, (back.policy, back.priority, back.cpu));
        assert_eq!(proc_.2, Some(0));

        // The whole-process form parses too.
        // SAFETY: no preconditions.
        let pid = unsafe { libc::getpid() };
        let (policy, _, _) = read_proc_sched(pid, None).unwrap();
        assert_eq!(policy, libc::SCHED_OTHER);
    }

    #[test]
    fn fifo_granted_or_problem_recorded() {
        // The FIFO thread only reads back and exits: on a 2-core machine a
        // spinning FIFO thread could starve everything else.
        let r = on_thread(|| {
            apply(&SchedRequest {
                fifo_priority: Some(10),
                ..Default::default()
            })
        });
        if r.problems.is_empty() {
            assert_eq!(r.policy, libc::SCHED_FIFO);
            assert_eq!(r.policy_name(), "SCHED_FIFO");
            assert_eq!(r.priority, 10);
        } else {
            // SAFETY: no preconditions.
            let root = unsafe { libc::geteuid() } == 0;
            eprintln!("SCHED_FIFO refused (euid 0: {root}): {:?}", r.problems);
            assert!(r.problems[0].starts_with("SCHED_FIFO priority 10 refused: "), "{:?}", r.problems);
            assert_eq!(r.policy, libc::SCHED_OTHER);
        }
    }

    #[test]
    fn bad_fifo_priority_is_a_problem() {
        let r = on_thread(|| {
            apply(&SchedRequest {
                fifo_priority: Some(1000),
                ..Default::default()
            })
        });
        assert_eq!(r.problems.len(), 1);
        assert!(r.problems[0].starts_with("SCHED_FIFO priority 1000 refused: "), "{:?}", r.problems);
        assert!(r.problems[0].ends_with(")"));
        assert_eq!(r.policy, libc::SCHED_OTHER);
    }

    #[test]
    fn private_dirs_are_unique_and_owner_only() {
        use std::os::unix::fs::PermissionsExt;
        let a = private_dir("kestrel-rt-test").unwrap();
        let b = private_dir("kestrel-rt-test").unwrap();
        assert_ne!(a, b);
        for d in [&a, &b] {
            let m = std::fs::symlink_metadata(d).unwrap();
            assert!(m.is_dir());
            assert_eq!(m.permissions().mode() & 0o777, 0o700, "{}", d.display());
            std::fs::remove_dir(d).unwrap();
        }
    }

    #[test]
    fn a_lock_is_held_once_and_freed_with_its_file() {
        let name = format!("rt-test-{}", std::process::id());
        let first = lock_exclusive(&name).expect("free");
        let second = lock_exclusive(&name);
        assert_eq!(second.err().map(|e| e.raw_os_error()), Some(Some(libc::EWOULDBLOCK)));
        drop(first);
        assert!(lock_exclusive(&name).is_ok(), "freed when the holder closed it");
    }

    #[test]
    fn auto_cpu_rule() {
        assert_eq!(auto_cpu_for(0, 4, 1), 0);
        assert_eq!(auto_cpu_for(3, 4, 1), 0);
        assert_eq!((0..4).map(|i| auto_cpu_for(i, 4, 2)).collect::<Vec<_>>(), [1, 1, 1, 1]);
        assert_eq!((0..4).map(|i| auto_cpu_for(i, 4, 3)).collect::<Vec<_>>(), [1, 2, 1, 2]);
        assert_eq!((0..4).map(|i| auto_cpu_for(i, 4, 8)).collect::<Vec<_>>(), [1, 2, 3, 4]);
        assert_eq!((0..5).map(|i| auto_cpu_for(i, 5, 4)).collect::<Vec<_>>(), [1, 2, 3, 1, 2]);

        let allowed = allowed_cpus();
        for i in 0..5 {
            let c = auto_cpu(i, 5);
            assert!(allowed.contains(&c), "{c} in {allowed:?}");
            assert_eq!(c == allowed[0], allowed.len() == 1);
        }
    }

    #[test]
    fn parsers() {
        // comm with spaces and a ')' inside; fields 3.. are 3,4,5,... so
        // field 40 reads 40 and field 41 reads 41.
        let tail: Vec<String> = (3..=52).map(|n| n.to_string()).collect();
        let stat = format!("1234 (a b) c) {}\n", tail.join(" "));
        assert_eq!(parse_stat_sched(&stat).unwrap(), (41, 40));
        assert!(parse_stat_sched("1 (x) R 1 2").is_err());

        assert_eq!(parse_cpu_list("1").unwrap(), [1]);
        assert_eq!(parse_cpu_list("0-1").unwrap(), [0, 1]);
        assert_eq!(parse_cpu_list("0,2-3").unwrap(), [0, 2, 3]);
        assert!(parse_cpu_list("x").is_err());

        assert_eq!(vm_lck_kb("Name:\tx\nVmLck:\t       0 kB\n"), Some(0));
        assert_eq!(vm_lck_kb("VmLck:\t  12 kB\n"), Some(12));
        assert_eq!(describe_errno(libc::EPERM), "Operation not permitted (EPERM)");
    }
}

// ---------------------------------------------------------------------------
// Termination requests
// ---------------------------------------------------------------------------

static STOP: core::sync::atomic::AtomicBool = core::sync::atomic::AtomicBool::new(false);

extern "C" fn on_termination(_: libc::c_int) {
    // Async-signal-safe: one atomic store.
    STOP.store(true, core::sync::atomic::Ordering::SeqCst);
}

/// Route SIGTERM and SIGINT to a flag the loops check after every bounded wait.
pub fn install_termination_handler() {
    // SAFETY: installing a handler that only stores to an atomic.
    unsafe {
        let mut sa: libc::sigaction = core::mem::zeroed();
        sa.sa_sigaction = on_termination as *const () as usize;
        libc::sigemptyset(&mut sa.sa_mask);
        sa.sa_flags = 0;
        libc::sigaction(libc::SIGTERM, &sa, core::ptr::null_mut());
        libc::sigaction(libc::SIGINT, &sa, core::ptr::null_mut());
    }
}

pub fn termination_requested() -> bool {
    STOP.load(core::sync::atomic::Ordering::SeqCst)
}

/// Where a parent that spawns a child calling [`die_with_parent`] writes its pid
/// ([`spawned_by_us`]).
pub const PARENT_PID_ENV: &str = "KESTREL_PARENT_PID";

/// Tell the child `cmd` starts who its parent is, for [`die_with_parent`].
pub fn spawned_by_us(cmd: &mut std::process::Command) -> &mut std::process::Command {
    cmd.env(PARENT_PID_ENV, std::process::id().to_string())
}

/// Ask the kernel to send SIGTERM to this process when its parent dies, so a
/// SIGKILLed launcher never leaves a topology flying on its own. A parent that died
/// before the ask sends no signal: when the parent that spawned us said its pid
/// ([`spawned_by_us`]) and ours is another now, we were orphaned already, and end
/// here, before anything is opened (called first thing, as the services do).
pub fn die_with_parent() {
    // SAFETY: plain prctl.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
    }
    let parent = std::env::var(PARENT_PID_ENV).ok().and_then(|p| p.parse::<i32>().ok());
    // SAFETY: getppid has no preconditions.
    let ppid = unsafe { libc::getppid() };
    if let Some(p) = parent.filter(|p| *p != ppid) {
        eprintln!("the process that started this one ({p}) is gone: not starting");
        std::process::exit(0);
    }
}

/// The calling thread's Linux tid.
pub fn gettid() -> i32 {
    // SAFETY: gettid has no preconditions.
    unsafe { libc::gettid() }
}
