//! The serial line (Linux tty, through libc) and a blocking configuration helper.
//!
//! The port is opened non-blocking, raw 8N1, no flow control, with `VMIN = 1,
//! VTIME = 0`: then a read with nothing to read fails with `EAGAIN` and a read
//! returning 0 means hang-up. (With `VMIN = 0` Linux returns 0 for "no data" too, and
//! an unplugged adapter would look like a quiet line.) `EINTR` is never an error: every
//! call is retried, polls with the time left.
//!
//! A pseudo-terminal accepts any baud rate, and a real line at the wrong rate still
//! delivers bytes: termios cannot tell. [`configure_device`] detects it instead: no
//! valid frame within the config timeout is [`DriverError::NoValidFrame`].
//!
//! A Unix stream socket at the port's path (`kestrel mti-emulator --socket`) is
//! connected instead of opened: the same byte stream, with no line settings to apply.
//! A pty hands the device's bytes to the reader through a kernel worker at normal
//! priority, which a loaded machine can hold back for milliseconds; a socket's write
//! wakes the reader itself. The emulated HILS topology uses one for that reason, and a
//! real MTi is always a tty.

use std::ffi::CString;
use std::fmt;
use std::io;
use std::os::fd::{AsFd, AsRawFd, BorrowedFd, FromRawFd, OwnedFd};
use std::time::Instant;

use crate::command::{Action, ConfigError, ConfigSequence, OutputConfig};
use crate::frame::FrameDecoder;

/// Baud rates [`SerialPort::open`] accepts (the MTi-300's range up to 921600).
pub const SUPPORTED_BAUDS: [u32; 8] = [9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600];

fn baud_constant(baud: u32) -> Option<libc::speed_t> {
    Some(match baud {
        9600 => libc::B9600,
        19200 => libc::B19200,
        38400 => libc::B38400,
        57600 => libc::B57600,
        115200 => libc::B115200,
        230400 => libc::B230400,
        460800 => libc::B460800,
        921600 => libc::B921600,
        _ => return None,
    })
}

/// A serial line failure.
#[derive(Debug)]
pub enum SerialError {
    /// The device could not be opened (missing, no permission…).
    Open {
        /// The path asked for.
        path: String,
        /// The OS error.
        source: io::Error,
    },
    /// The path is not a terminal device.
    NotATty {
        /// The path asked for.
        path: String,
    },
    /// termios could not be set as asked.
    Configure {
        /// The device path.
        path: String,
        /// The OS error.
        source: io::Error,
    },
    /// A baud rate not in [`SUPPORTED_BAUDS`].
    UnsupportedBaud {
        /// The rate asked for.
        baud: u32,
    },
    /// The device went away: hang-up, unplugged adapter, or the pty master closed.
    Disconnected,
    /// `write_all` could not write everything within its timeout.
    WriteTimeout {
        /// Bytes written before the timeout.
        written: usize,
    },
    /// Any other OS error of read, write or poll.
    Io(io::Error),
}

impl fmt::Display for SerialError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SerialError::Open { path, source } => {
                write!(f, "cannot open serial device {path}: {source}")
            }
            SerialError::NotATty { path } => write!(f, "{path} is not a serial (tty) device"),
            SerialError::Configure { path, source } => {
                write!(f, "cannot configure serial device {path}: {source}")
            }
            SerialError::UnsupportedBaud { baud } => {
                write!(
                    f,
                    "unsupported baud rate {baud} (supported: {SUPPORTED_BAUDS:?})"
                )
            }
            SerialError::Disconnected => write!(f, "serial device disconnected"),
            SerialError::WriteTimeout { written } => {
                write!(f, "serial write timed out after {written} bytes")
            }
            SerialError::Io(e) => write!(f, "serial I/O error: {e}"),
        }
    }
}

impl std::error::Error for SerialError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SerialError::Open { source, .. } | SerialError::Configure { source, .. } => {
                Some(source)
            }
            SerialError::Io(e) => Some(e),
            _ => None,
        }
    }
}

/// Errno values meaning the device is gone rather than failing (a tty's, and a
/// socket's whose peer closed).
fn is_disconnect(e: &io::Error) -> bool {
    matches!(
        e.raw_os_error(),
        Some(libc::EIO | libc::ENXIO | libc::ENODEV | libc::ECONNRESET | libc::EPIPE | libc::ENOTCONN)
    )
}

/// Polls `fd` for `events` up to `timeout_ns`, retrying `EINTR` with the time left.
/// Returns the `revents`, 0 on timeout.
fn poll_fd(
    fd: BorrowedFd<'_>,
    events: libc::c_short,
    timeout_ns: u64,
) -> io::Result<libc::c_short> {
    let start = Instant::now();
    loop {
        let left_ns = timeout_ns.saturating_sub(start.elapsed().as_nanos() as u64);
        let ts = libc::timespec {
            tv_sec: (left_ns / 1_000_000_000) as libc::time_t,
            tv_nsec: (left_ns % 1_000_000_000) as libc::c_long,
        };
        let mut pfd = libc::pollfd {
            fd: fd.as_raw_fd(),
            events,
            revents: 0,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
        let rc = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
        if rc >= 0 {
            return Ok(if rc == 0 { 0 } else { pfd.revents });
        }
        let e = io::Error::last_os_error();
        if e.kind() != io::ErrorKind::Interrupted {
            return Err(e);
        }
    }
}

/// Waits up to `timeout_ns` for `fd` to be readable (or hung up, so that a read
/// reports it). `EINTR` is retried.
pub fn wait_fd_readable(fd: BorrowedFd<'_>, timeout_ns: u64) -> io::Result<bool> {
    Ok(poll_fd(fd, libc::POLLIN, timeout_ns)? != 0)
}

/// An open, configured serial line.
#[derive(Debug)]
pub struct SerialPort {
    fd: OwnedFd,
    path: String,
    /// A Unix stream socket, not a tty: no termios.
    socket: bool,
}

impl AsFd for SerialPort {
    fn as_fd(&self) -> BorrowedFd<'_> {
        self.fd.as_fd()
    }
}

impl SerialPort {
    /// Opens `path` raw 8N1 at `baud`, no flow control, and drops stale input. A Unix
    /// socket at `path` is connected instead (the module doc), `baud` only checked.
    pub fn open(path: &str, baud: u32) -> Result<Self, SerialError> {
        let speed = baud_constant(baud).ok_or(SerialError::UnsupportedBaud { baud })?;
        let open_err = |source| SerialError::Open {
            path: path.to_owned(),
            source,
        };
        use std::os::unix::fs::FileTypeExt;
        if std::fs::metadata(path).is_ok_and(|m| m.file_type().is_socket()) {
            let stream = std::os::unix::net::UnixStream::connect(path).map_err(open_err)?;
            stream.set_nonblocking(true).map_err(open_err)?;
            return Ok(SerialPort {
                fd: OwnedFd::from(stream),
                path: path.to_owned(),
                socket: true,
            });
        }
        let cpath = CString::new(path)
            .map_err(|_| open_err(io::Error::from(io::ErrorKind::InvalidInput)))?;
        let flags = libc::O_RDWR | libc::O_NOCTTY | libc::O_NONBLOCK | libc::O_CLOEXEC;
        let fd = loop {
            // SAFETY: a NUL-terminated path; the returned fd is owned below.
            let raw = unsafe { libc::open(cpath.as_ptr(), flags) };
            if raw >= 0 {
                // SAFETY: `raw` is a fresh fd nobody else owns.
                break unsafe { OwnedFd::from_raw_fd(raw) };
            }
            let e = io::Error::last_os_error();
            if e.kind() != io::ErrorKind::Interrupted {
                return Err(open_err(e));
            }
        };
        let port = SerialPort {
            fd,
            path: path.to_owned(),
            socket: false,
        };
        port.configure(speed)?;
        Ok(port)
    }

    fn configure(&self, speed: libc::speed_t) -> Result<(), SerialError> {
        let fd = self.fd.as_raw_fd();
        let cfg_err = |source| SerialError::Configure {
            path: self.path.clone(),
            source,
        };
        // SAFETY: termios is plain data; tcgetattr fills it.
        let mut tio: libc::termios = unsafe { std::mem::zeroed() };
        // SAFETY: valid fd and pointer.
        if unsafe { libc::tcgetattr(fd, &mut tio) } != 0 {
            let e = io::Error::last_os_error();
            return Err(if e.raw_os_error() == Some(libc::ENOTTY) {
                SerialError::NotATty {
                    path: self.path.clone(),
                }
            } else {
                cfg_err(e)
            });
        }
        // SAFETY: `tio` is a valid termios.
        unsafe { libc::cfmakeraw(&mut tio) };
        tio.c_cflag |= libc::CLOCAL | libc::CREAD | libc::CS8;
        tio.c_cflag &= !(libc::CRTSCTS | libc::CSTOPB | libc::PARENB);
        tio.c_iflag &= !(libc::IXON | libc::IXOFF | libc::IXANY);
        // See the module doc: EAGAIN for "nothing yet", 0 only for hang-up.
        tio.c_cc[libc::VMIN] = 1;
        tio.c_cc[libc::VTIME] = 0;
        // SAFETY: valid termios pointer, a speed constant from `baud_constant`.
        let speed_set = unsafe {
            libc::cfsetispeed(&mut tio, speed) == 0 && libc::cfsetospeed(&mut tio, speed) == 0
        };
        if !speed_set {
            return Err(cfg_err(io::Error::last_os_error()));
        }
        loop {
            // SAFETY: valid fd and termios.
            if unsafe { libc::tcsetattr(fd, libc::TCSANOW, &tio) } == 0 {
                break;
            }
            let e = io::Error::last_os_error();
            if e.kind() != io::ErrorKind::Interrupted {
                return Err(cfg_err(e));
            }
        }
        // tcsetattr succeeds if any change applied: check the speed actually took.
        // SAFETY: plain data, filled by tcgetattr on a valid fd.
        let mut applied: libc::termios = unsafe { std::mem::zeroed() };
        // SAFETY: valid fd and pointer.
        if unsafe { libc::tcgetattr(fd, &mut applied) } != 0 {
            return Err(cfg_err(io::Error::last_os_error()));
        }
        // SAFETY: valid termios.
        if unsafe { libc::cfgetospeed(&applied) } != speed {
            return Err(cfg_err(io::Error::new(
                io::ErrorKind::Unsupported,
                "the driver did not accept the baud rate",
            )));
        }
        // SAFETY: valid fd. Bytes from before the open are of no use to the decoder.
        unsafe { libc::tcflush(fd, libc::TCIFLUSH) };
        Ok(())
    }

    /// Drops every byte received and not yet read (`tcflush(TCIFLUSH)`, or reading a
    /// socket dry): a reader that was away while the device streamed starts from
    /// fresh samples.
    pub fn discard_input(&self) {
        if !self.socket {
            // SAFETY: valid fd; discarding queued input has no other effect.
            unsafe { libc::tcflush(self.fd.as_raw_fd(), libc::TCIFLUSH) };
            return;
        }
        let mut sink = [0u8; 512];
        loop {
            // SAFETY: `sink` is valid for its length.
            let n = unsafe { libc::read(self.fd.as_raw_fd(), sink.as_mut_ptr().cast(), sink.len()) };
            if n > 0 || (n < 0 && io::Error::last_os_error().kind() == io::ErrorKind::Interrupted) {
                continue;
            }
            // Nothing left (EAGAIN), or the peer closed: the next read reports that.
            return;
        }
    }

    /// The device path.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Reads what is available now, without blocking: `Ok(0)` when nothing is.
    /// Hang-up or a vanished device is [`SerialError::Disconnected`].
    pub fn read_available(&mut self, buf: &mut [u8]) -> Result<usize, SerialError> {
        if buf.is_empty() {
            return Ok(0);
        }
        loop {
            // SAFETY: `buf` is valid for `buf.len()` bytes.
            let n = unsafe { libc::read(self.fd.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len()) };
            if n > 0 {
                return Ok(n as usize);
            }
            if n == 0 {
                return Err(SerialError::Disconnected);
            }
            let e = io::Error::last_os_error();
            match e.kind() {
                io::ErrorKind::Interrupted => continue,
                io::ErrorKind::WouldBlock => return Ok(0),
                _ if is_disconnect(&e) => return Err(SerialError::Disconnected),
                _ => return Err(SerialError::Io(e)),
            }
        }
    }

    /// Writes all of `data`, waiting for room (poll) up to `timeout_ns` overall.
    pub fn write_all(&mut self, data: &[u8], timeout_ns: u64) -> Result<(), SerialError> {
        let start = Instant::now();
        let mut written = 0;
        while written < data.len() {
            let rest = &data[written..];
            // SAFETY: `rest` is valid for `rest.len()` bytes. A socket whose peer is
            // gone answers EPIPE, never SIGPIPE (MSG_NOSIGNAL).
            let n = unsafe {
                if self.socket {
                    libc::send(self.fd.as_raw_fd(), rest.as_ptr().cast(), rest.len(), libc::MSG_NOSIGNAL)
                } else {
                    libc::write(self.fd.as_raw_fd(), rest.as_ptr().cast(), rest.len())
                }
            };
            if n > 0 {
                written += n as usize;
                continue;
            }
            if n < 0 {
                let e = io::Error::last_os_error();
                match e.kind() {
                    io::ErrorKind::Interrupted => continue,
                    io::ErrorKind::WouldBlock => {}
                    _ if is_disconnect(&e) => return Err(SerialError::Disconnected),
                    _ => return Err(SerialError::Io(e)),
                }
            }
            let left_ns = timeout_ns.saturating_sub(start.elapsed().as_nanos() as u64);
            let revents =
                poll_fd(self.fd.as_fd(), libc::POLLOUT, left_ns).map_err(SerialError::Io)?;
            if revents & (libc::POLLHUP | libc::POLLERR) != 0 {
                return Err(SerialError::Disconnected);
            }
            if revents == 0 {
                return Err(SerialError::WriteTimeout { written });
            }
        }
        Ok(())
    }

    /// Waits up to `timeout_ns` for bytes (or a hang-up, which the next read reports).
    /// `false` on timeout.
    pub fn wait_readable(&self, timeout_ns: u64) -> Result<bool, SerialError> {
        wait_fd_readable(self.fd.as_fd(), timeout_ns).map_err(SerialError::Io)
    }
}

/// Failure of [`configure_device`].
#[derive(Debug)]
pub enum DriverError {
    /// The serial line failed.
    Serial(SerialError),
    /// Frames arrived but the configuration sequence failed.
    Config(ConfigError),
    /// Not one valid frame arrived before the configuration timed out: most likely a
    /// wrong baud rate (or wrong port, or an unpowered device).
    NoValidFrame {
        /// Time waited, ns.
        waited_ns: u64,
        /// Bytes received that were no frame.
        garbage_bytes: u64,
    },
}

impl fmt::Display for DriverError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DriverError::Serial(e) => write!(f, "{e}"),
            DriverError::Config(e) => write!(f, "MTi configuration failed: {e}"),
            DriverError::NoValidFrame {
                waited_ns,
                garbage_bytes,
            } => write!(
                f,
                "no valid XBus frame from the MTi within {} ms ({garbage_bytes} bytes of noise): \
                 wrong baud rate, wrong port, or device not powered",
                waited_ns / 1_000_000
            ),
        }
    }
}

impl std::error::Error for DriverError {}

impl From<SerialError> for DriverError {
    fn from(e: SerialError) -> Self {
        DriverError::Serial(e)
    }
}

/// Runs a [`ConfigSequence`] for `output` over `port`, blocking, each reply allowed
/// `step_timeout_ns`. Returns the device id; the device is then streaming, and bytes
/// read after the last reply are left in `decoder`, whose next `decode` returns them.
pub fn configure_device(
    port: &mut SerialPort,
    decoder: &mut FrameDecoder,
    output: OutputConfig,
    step_timeout_ns: u64,
) -> Result<u32, DriverError> {
    let mut seq = ConfigSequence::new(output, step_timeout_ns);
    let clock = Instant::now();
    let frames_before = decoder.stats().frames;
    let garbage_before = decoder.stats().garbage_bytes;
    let mut buf = [0u8; 1024];
    loop {
        let now_ns = clock.elapsed().as_nanos() as u64;
        match seq.poll(now_ns) {
            Action::Send(bytes) => port.write_all(bytes, step_timeout_ns)?,
            Action::Wait { deadline_ns } => {
                if port.wait_readable(deadline_ns.saturating_sub(now_ns))? {
                    let n = port.read_available(&mut buf)?;
                    let mut input = &buf[..n];
                    while let Some(frame) = decoder.decode(&mut input) {
                        seq.on_frame(frame);
                        if seq.is_finished() {
                            // The first MTData2 frames may follow in the same read:
                            // they are the caller's.
                            decoder.stash(&mut input);
                            break;
                        }
                    }
                }
            }
            Action::Done { device_id } => return Ok(device_id),
            Action::Failed(ConfigError::Timeout { .. })
                if decoder.stats().frames == frames_before =>
            {
                return Err(DriverError::NoValidFrame {
                    waited_ns: now_ns,
                    garbage_bytes: decoder.stats().garbage_bytes - garbage_before
                        + decoder.buffered() as u64,
                });
            }
            Action::Failed(e) => return Err(DriverError::Config(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pty::open_pty;
    use std::io::Read;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::time::Duration;

    static SIGNALS: AtomicUsize = AtomicUsize::new(0);

    extern "C" fn count_signal(_: libc::c_int) {
        SIGNALS.fetch_add(1, Ordering::Relaxed);
    }

    #[test]
    fn signals_during_a_wait_are_retried_not_errors() {
        // A handler without SA_RESTART: every signal makes ppoll fail with EINTR.
        // SAFETY: a zeroed sigaction with a plain handler is valid; SIGUSR1 is not used
        // elsewhere in this test binary.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = count_signal as extern "C" fn(libc::c_int) as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            assert_eq!(libc::sigaction(libc::SIGUSR1, &sa, std::ptr::null_mut()), 0);
        }
        let mut pty = open_pty().unwrap();
        let port = SerialPort::open(&pty.slave_path, 115_200).unwrap();
        pty.release_slave();
        // SAFETY: plain call; the id names this (joined-before-return) thread.
        let me = unsafe { libc::pthread_self() };
        let before = SIGNALS.load(Ordering::Relaxed);
        let kicker = std::thread::spawn(move || {
            for _ in 0..15 {
                std::thread::sleep(Duration::from_millis(10));
                // SAFETY: the target thread is alive: it joins this one.
                unsafe { libc::pthread_kill(me, libc::SIGUSR1) };
            }
        });
        let t0 = Instant::now();
        let readable = port.wait_readable(300_000_000);
        let waited = t0.elapsed();
        kicker.join().unwrap();
        assert!(
            !readable.expect("EINTR is not an error"),
            "nothing was written"
        );
        assert!(
            waited >= Duration::from_millis(300),
            "the full timeout, not cut short: {waited:?}"
        );
        assert!(
            SIGNALS.load(Ordering::Relaxed) - before >= 10,
            "the wait was interrupted"
        );
    }

    #[test]
    fn write_all_waits_for_room_and_times_out_when_none_comes() {
        let mut pty = open_pty().unwrap();
        let mut port = SerialPort::open(&pty.slave_path, 921_600).unwrap();
        pty.release_slave();
        // Nobody reads the master: the pty buffer fills and the write times out.
        let big = vec![0x55u8; 1 << 20];
        match port.write_all(&big, 50_000_000) {
            Err(SerialError::WriteTimeout { written }) => {
                assert!(written > 0 && written < big.len())
            }
            other => panic!("expected WriteTimeout, got {other:?}"),
        }
        // With a reader draining the master, a write larger than the buffer completes.
        let mut master = std::fs::File::from(pty.master);
        let reader = std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            let mut total = 0usize;
            while let Ok(n @ 1..) = master.read(&mut buf) {
                total += n;
            }
            total
        });
        port.write_all(&big[..256 * 1024], 5_000_000_000)
            .expect("written as the reader drains");
        drop(port);
        let total = reader.join().unwrap();
        assert!(total >= 256 * 1024, "reader got {total} bytes");
    }

    #[test]
    fn missing_device_is_an_open_error_naming_the_path() {
        let path = "/dev/kestrel-no-such-tty";
        match SerialPort::open(path, 921_600) {
            Err(SerialError::Open { path: p, source }) => {
                assert_eq!(p, path);
                assert_eq!(source.kind(), io::ErrorKind::NotFound);
                assert!(SerialError::Open { path: p, source }
                    .to_string()
                    .contains(path));
            }
            other => panic!("expected Open error, got {other:?}"),
        }
    }

    #[test]
    fn unsupported_baud_is_named() {
        match SerialPort::open("/dev/null", 1_000_000) {
            Err(e @ SerialError::UnsupportedBaud { baud: 1_000_000 }) => {
                assert!(e.to_string().contains("1000000"));
            }
            other => panic!("expected UnsupportedBaud, got {other:?}"),
        }
        for baud in SUPPORTED_BAUDS {
            assert!(baud_constant(baud).is_some(), "{baud}");
        }
    }

    #[test]
    fn a_file_that_is_not_a_tty_is_refused() {
        match SerialPort::open("/dev/null", 115_200) {
            Err(SerialError::NotATty { path }) => assert_eq!(path, "/dev/null"),
            other => panic!("expected NotATty, got {other:?}"),
        }
    }
}
