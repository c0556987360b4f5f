//! `SerialPort` on a Unix stream socket (what `kestrel mti-emulator --socket` serves):
//! connected instead of opened, the same reads and writes as a tty, stale input
//! discarded, and the peer's close a `Disconnected` on read and on write (EPIPE, not
//! SIGPIPE).

use std::io::Write;
use std::os::unix::ffi::OsStringExt;
use std::os::unix::net::UnixListener;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use kestrel_xsens::serial::{SerialError, SerialPort};

/// A private directory (mkdtemp, 0700), removed by its exact path on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> Self {
        let mut t = std::env::temp_dir().join("kestrel-xsens-sock-XXXXXX").into_os_string().into_vec();
        t.push(0);
        // SAFETY: a NUL-terminated template that mkdtemp rewrites in place.
        let p = unsafe { libc::mkdtemp(t.as_mut_ptr().cast()) };
        assert!(!p.is_null(), "mkdtemp: {}", std::io::Error::last_os_error());
        t.pop();
        TempDir(PathBuf::from(std::ffi::OsString::from_vec(t)))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Reads until `want` bytes arrived or 2 s passed.
fn read_n(port: &mut SerialPort, want: usize) -> Vec<u8> {
    let mut got = Vec::new();
    let mut buf = [0u8; 64];
    let t = Instant::now();
    while got.len() < want && t.elapsed() < Duration::from_secs(2) {
        if port.wait_readable(100_000_000).unwrap() {
            let n = port.read_available(&mut buf).unwrap();
            got.extend_from_slice(&buf[..n]);
        }
    }
    got
}

#[test]
fn a_socket_at_the_port_path_is_connected_and_carries_bytes_both_ways_until_the_device_closes() {
    let dir = TempDir::new();
    let path = dir.0.join("mti.sock");
    let listener = UnixListener::bind(&path).unwrap();
    // The baud rate is still checked: the scenario's field is validated the same way.
    assert!(matches!(SerialPort::open(path.to_str().unwrap(), 12345), Err(SerialError::UnsupportedBaud { baud: 12345 })));
    let mut port = SerialPort::open(path.to_str().unwrap(), 921_600).expect("a socket opens as a port");
    let (mut device, _) = listener.accept().unwrap();

    // Nothing yet: a non-blocking read says so, it does not block or fail.
    let mut buf = [0u8; 16];
    assert_eq!(port.read_available(&mut buf).unwrap(), 0);
    // Device → host.
    device.write_all(&[0xFA, 0xFF, 0x36, 0x00]).unwrap();
    assert_eq!(read_n(&mut port, 4), [0xFA, 0xFF, 0x36, 0x00]);
    // Host → device.
    port.write_all(&[0xFA, 0xFF, 0x30, 0x00, 0xD1], 100_000_000).unwrap();
    let mut from_host = [0u8; 5];
    std::io::Read::read_exact(&mut device, &mut from_host).unwrap();
    assert_eq!(from_host, [0xFA, 0xFF, 0x30, 0x00, 0xD1]);
    // What the device sent while nobody read is dropped by discard_input.
    device.write_all(&[1, 2, 3, 4, 5, 6]).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    port.discard_input();
    assert_eq!(port.read_available(&mut buf).unwrap(), 0, "stale bytes discarded");
    device.write_all(&[7]).unwrap();
    assert_eq!(read_n(&mut port, 1), [7], "fresh bytes after the discard");

    // The device closes: the next read is Disconnected, and so is a write (EPIPE; no
    // SIGPIPE ends this test process).
    drop(device);
    assert!(port.wait_readable(1_000_000_000).unwrap(), "a hang-up wakes the reader");
    assert!(matches!(port.read_available(&mut buf), Err(SerialError::Disconnected)));
    assert!(matches!(port.write_all(&[0u8; 4096], 100_000_000), Err(SerialError::Disconnected)));
}
