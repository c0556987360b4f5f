//! Test support: a pseudo-terminal pair standing in for a serial line.
//!
//! The host opens [`Pty::slave_path`] with [`crate::serial::SerialPort::open`] like a
//! real device; the emulated device reads and writes [`Pty::master`]. Closing the
//! master is an unplug: the slave's reads then fail with `EIO`
//! ([`crate::serial::SerialError::Disconnected`]).

use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};

/// A pty pair. The pair holds the slave open too until [`Pty::release_slave`], so the
/// master does not read `EIO` before the host has opened the slave path.
#[derive(Debug)]
pub struct Pty {
    /// The master side (raw mode), for the emulated device.
    pub master: OwnedFd,
    /// Path of the slave side, e.g. `/dev/pts/3`, for the host.
    pub slave_path: String,
    slave: Option<OwnedFd>,
}

impl Pty {
    /// Closes the pair's own slave fd (the host's open of the path keeps it alive).
    pub fn release_slave(&mut self) {
        self.slave = None;
    }
}

fn check(rc: libc::c_int) -> io::Result<libc::c_int> {
    if rc < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(rc)
    }
}

fn set_cloexec(fd: &OwnedFd) -> io::Result<()> {
    // SAFETY: valid fd; F_SETFD with a flag value.
    check(unsafe { libc::fcntl(fd.as_raw_fd(), libc::F_SETFD, libc::FD_CLOEXEC) }).map(drop)
}

/// Opens a pty pair with `openpty`, close-on-exec, raw (no echo, no line editing, no
/// CR/LF translation), so bytes pass through unchanged.
pub fn open_pty() -> io::Result<Pty> {
    let mut master: libc::c_int = -1;
    let mut slave: libc::c_int = -1;
    // SAFETY: out-pointers to ints; no name buffer, default termios and window size.
    check(unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            std::ptr::null(),
        )
    })?;
    // SAFETY: openpty returned two fresh fds that nobody else owns.
    let (master, slave) = unsafe { (OwnedFd::from_raw_fd(master), OwnedFd::from_raw_fd(slave)) };
    set_cloexec(&master)?;
    set_cloexec(&slave)?;

    let mut name = [0 as libc::c_char; 128];
    // SAFETY: the buffer is valid for its length.
    let rc = unsafe { libc::ptsname_r(master.as_raw_fd(), name.as_mut_ptr(), name.len()) };
    if rc != 0 {
        return Err(io::Error::from_raw_os_error(rc));
    }
    // SAFETY: ptsname_r wrote a NUL-terminated string into `name`.
    let slave_path = unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }
        .to_string_lossy()
        .into_owned();

    // SAFETY: plain-data termios filled by tcgetattr, then made raw and applied.
    unsafe {
        let mut tio: libc::termios = std::mem::zeroed();
        check(libc::tcgetattr(master.as_raw_fd(), &mut tio))?;
        libc::cfmakeraw(&mut tio);
        check(libc::tcsetattr(master.as_raw_fd(), libc::TCSANOW, &tio))?;
    }
    Ok(Pty {
        master,
        slave_path,
        slave: Some(slave),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs::File;
    use std::io::{Read, Write};

    #[test]
    fn bytes_pass_through_unchanged_both_ways() {
        let pty = open_pty().unwrap();
        assert!(
            pty.slave_path.starts_with("/dev/pts/"),
            "{}",
            pty.slave_path
        );
        let mut master = File::from(pty.master.try_clone().unwrap());
        let mut slave = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&pty.slave_path)
            .unwrap();
        // Bytes a cooked tty would eat or translate: CR, LF, ^C, ^D, 0xFF.
        let bytes = [0xFA, 0xFF, b'\r', b'\n', 0x03, 0x04, 0x00, 0x7F];
        master.write_all(&bytes).unwrap();
        let mut got = [0u8; 8];
        slave.read_exact(&mut got).unwrap();
        assert_eq!(got, bytes);
        // Different bytes back: an echo of the first ones would show up here instead.
        let mut reply = bytes;
        reply.reverse();
        slave.write_all(&reply).unwrap();
        master.read_exact(&mut got).unwrap();
        assert_eq!(got, reply, "no echo, no translation");
    }
}
