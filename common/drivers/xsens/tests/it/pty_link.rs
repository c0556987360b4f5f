//! The driver over a real tty: the emulated MTi runs in a thread on a pty master,
//! streaming at 400 Hz paced by `thread::sleep`; the host opens the slave with
//! `SerialPort` at 921600 baud, configures the device, and reads MTData2 through line
//! noise, a corrupted frame and split writes. Then the device falls silent, and then
//! the master closes (an unplug).

use std::fs::File;
use std::io::{ErrorKind, Read, Write};
use std::os::fd::{AsFd, OwnedFd};
use std::sync::mpsc::{channel, Receiver, TryRecvError};
use std::thread;
use std::time::{Duration, Instant};

use kestrel_xsens::command::{mid, OutputConfig, RATE_EVERY_MESSAGE};
use kestrel_xsens::device::{EmulatedMti, EmulatorStats, Mode, TruthSample};
use kestrel_xsens::frame::FrameDecoder;
use kestrel_xsens::mtdata2::{parse_mtdata2, CoordinateFrame};
use kestrel_xsens::pty::open_pty;
use kestrel_xsens::serial::{
    configure_device, wait_fd_readable, DriverError, SerialError, SerialPort,
};

const DEVICE_ID: u32 = 0x0370_03F8;
const TICK: Duration = Duration::from_micros(2_500); // 400 Hz
const STEP_TIMEOUT_NS: u64 = 150_000_000;

/// Instructions to the device thread.
enum Cmd {
    StopStreaming,
    /// Close the master and end the thread.
    Unplug,
}

/// A fault the device thread applies just before MTData2 frame number `at_frame`.
#[derive(Clone, Copy)]
enum Fault {
    Garbage(&'static [u8]),
    CorruptChecksum,
    Split(&'static [usize]),
}

/// The truth of tick `k`: a slow yaw and a wobbling rate, so the floats change.
fn truth(k: u64) -> TruthSample {
    let t = k as f32 * 0.0025;
    let half = 0.1 * t;
    TruthSample {
        quaternion: [half.cos(), 0.0, 0.0, half.sin()],
        frame: CoordinateFrame::Enu,
        rate_of_turn_rad_s: [0.01 * t.sin(), -0.02, 0.2],
        acceleration_m_s2: [0.0, 0.1 * t.cos(), 9.81],
        temperature_c: 30.0,
        status_word: 0x0040_0003,
    }
}

/// Runs `dev` on `master` until told to unplug (or the host goes away): answers what
/// the host sends, ticks at 400 Hz, applies `faults`, writes each queued write with
/// one `write` call, pausing between the pieces of a split frame.
fn run_device(
    mut dev: EmulatedMti,
    master: OwnedFd,
    mut faults: Vec<(u64, Fault)>,
    cmds: Receiver<Cmd>,
) -> EmulatorStats {
    let mut master = File::from(master);
    let start = Instant::now();
    let mut ticks = 0u64;
    let mut buf = [0u8; 512];
    loop {
        match cmds.try_recv() {
            Ok(Cmd::StopStreaming) => dev.stop_streaming(),
            Ok(Cmd::Unplug) | Err(TryRecvError::Disconnected) => break,
            Err(TryRecvError::Empty) => {}
        }
        let next_tick = start + TICK * (ticks as u32 + 1);
        let wait_ns = next_tick
            .saturating_duration_since(Instant::now())
            .as_nanos() as u64;
        if wait_fd_readable(master.as_fd(), wait_ns).expect("poll master") {
            match master.read(&mut buf) {
                Ok(n) => dev.receive(&buf[..n]),
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                // EIO: the host closed the slave.
                Err(_) => break,
            }
        }
        // Catch up on ticks missed to scheduling, keeping 400 Hz on average.
        while Instant::now() >= start + TICK * (ticks as u32 + 1) {
            let frame_no = dev.stats().mtdata2_frames;
            if dev.mode() == Mode::Measurement {
                // One-shot: each fault is applied once, then dropped.
                faults.retain(|&(at, fault)| {
                    if at != frame_no {
                        return true;
                    }
                    match fault {
                        Fault::Garbage(bytes) => dev.inject_garbage(bytes),
                        Fault::CorruptChecksum => dev.corrupt_next_frame(),
                        Fault::Split(cuts) => dev.split_next_frame(cuts),
                    }
                    false
                });
            }
            dev.tick(&truth(ticks));
            ticks += 1;
        }
        let pieces = dev.queued_writes();
        while let Some(w) = dev.pop_write() {
            if master.write_all(&w).is_err() {
                return dev.stats();
            }
            if pieces > 1 {
                // Gives the host a chance to read the pieces apart.
                thread::sleep(Duration::from_micros(300));
            }
        }
    }
    dev.stats()
}

fn output() -> OutputConfig {
    let mut c = OutputConfig::new();
    for (id, rate) in [
        (0x1020, RATE_EVERY_MESSAGE),
        (0x1060, RATE_EVERY_MESSAGE),
        (0x2010, 400),
        (0x8020, 400),
        (0x4020, 400),
        (0xE020, RATE_EVERY_MESSAGE),
    ] {
        c.push(id, rate).unwrap();
    }
    c
}

/// Frame length of `output()`'s MTData2: 6 packet headers, 2+4+16+12+12+4 data bytes.
const MTDATA2_FRAME_LEN: u64 = 4 + 6 * 3 + 50 + 1;

#[test]
fn host_configures_and_streams_over_a_pty_through_faults_silence_and_unplug() {
    let mut pty = open_pty().expect("openpty");
    let mut port =
        SerialPort::open(&pty.slave_path, 921_600).expect("open the pty slave as a serial port");
    pty.release_slave();

    const NOISE: &[u8] = &[
        0x00, 0x11, 0x22, 0x33, 0xFF, 0x44, 0x55, 0x66, 0x77, 0x88, 0x99, 0xAB, 0xFF,
    ];
    const CORRUPTED_FRAME: u16 = 60;
    let faults = vec![
        (30, Fault::Garbage(NOISE)),
        (u64::from(CORRUPTED_FRAME), Fault::CorruptChecksum),
        (90, Fault::Split(&[1, 4, 5, 40])),
        (120, Fault::Split(&[30])),
    ];
    let mut dev = EmulatedMti::new(DEVICE_ID);
    // The first GoToConfig is lost on the line: the sequence must retry it.
    dev.ignore_next_commands(1);
    let (cmd_tx, cmd_rx) = channel();
    let master = pty.master;
    let device = thread::spawn(move || run_device(dev, master, faults, cmd_rx));

    // Configure.
    let mut decoder = FrameDecoder::new();
    let t0 = Instant::now();
    let device_id =
        configure_device(&mut port, &mut decoder, output(), STEP_TIMEOUT_NS).expect("configured");
    assert_eq!(device_id, DEVICE_ID);
    assert!(
        t0.elapsed() >= Duration::from_nanos(STEP_TIMEOUT_NS),
        "the lost GoToConfig was waited out and resent"
    );
    let acks = decoder.stats().frames;
    assert_eq!(
        acks, 4,
        "GoToConfigAck, DeviceId, SetOutputConfigurationAck, GoToMeasurementAck"
    );

    // Stream.
    const WANTED: usize = 240;
    let mut counters = Vec::new();
    let mut stf = Vec::new();
    let mut buf = [0u8; 4096];
    let mut reads = 0;
    let deadline = Instant::now() + Duration::from_secs(10);
    let on_frame =
        |f: kestrel_xsens::frame::Frame<'_>, counters: &mut Vec<u16>, stf: &mut Vec<u32>| {
            assert_eq!(f.mid, mid::MT_DATA2);
            let d = parse_mtdata2(f.payload).expect("MTData2 parses");
            assert!(
                d.quaternion.is_some()
                    && d.rate_of_turn_rad_s.is_some()
                    && d.acceleration_m_s2.is_some()
            );
            assert_eq!(d.euler_deg, None, "not configured");
            counters.push(d.packet_counter.unwrap());
            stf.push(d.sample_time_fine.unwrap());
        };
    // Frames already read with the last reply.
    decoder.push(&[], |f| on_frame(f, &mut counters, &mut stf));
    while counters.len() < WANTED {
        assert!(
            Instant::now() < deadline,
            "only {} frames in 10 s",
            counters.len()
        );
        if port.wait_readable(100_000_000).unwrap() {
            let n = port.read_available(&mut buf).unwrap();
            reads += 1;
            decoder.push(&buf[..n], |f| on_frame(f, &mut counters, &mut stf));
        }
    }

    // Counters advance by one, except for the frame whose checksum was corrupted.
    let first = counters[0];
    assert_eq!(
        first, 0,
        "counting starts with the first frame after GoToMeasurement"
    );
    let expected: Vec<u16> = (0..=counters[counters.len() - 1])
        .filter(|&c| c != CORRUPTED_FRAME)
        .collect();
    assert_eq!(counters, expected);
    // SampleTimeFine advances 25 ticks of 10 kHz per 400 Hz sample, whatever the pacing.
    for (w, c) in stf.windows(2).zip(counters.windows(2)) {
        assert_eq!(w[1] - w[0], 25 * u32::from(c[1] - c[0]));
    }
    // The resync, counted exactly: the noise and the corrupted frame are garbage.
    let s = decoder.stats();
    assert_eq!(s.frames, acks + counters.len() as u64);
    assert_eq!(s.bad_checksum, 1);
    assert_eq!((s.truncated, s.oversize), (0, 0));
    assert_eq!(s.garbage_bytes, NOISE.len() as u64 + MTDATA2_FRAME_LEN);
    assert_eq!(
        s.bytes_in,
        s.frame_bytes + s.garbage_bytes + decoder.buffered() as u64
    );
    assert!(reads > 20, "streamed over many reads ({reads})");

    // Silence: after the frames in flight, nothing for more than 100 ms.
    cmd_tx.send(Cmd::StopStreaming).unwrap();
    let stop = Instant::now();
    let mut late = 0;
    while port.wait_readable(100_000_000).unwrap() {
        assert!(
            stop.elapsed() < Duration::from_secs(2),
            "the device did not fall silent"
        );
        let n = port.read_available(&mut buf).unwrap();
        late += decoder.push(&buf[..n], |f| on_frame(f, &mut counters, &mut stf));
    }
    assert!(stop.elapsed() >= Duration::from_millis(100));
    assert!(late < 100, "{late} frames after stop");

    // Unplug: the master closes, the slave reads EIO, reported as Disconnected.
    cmd_tx.send(Cmd::Unplug).unwrap();
    let stats = device.join().expect("device thread");
    assert!(
        port.wait_readable(1_000_000_000).unwrap(),
        "a hang-up wakes the reader"
    );
    match port.read_available(&mut buf) {
        Err(SerialError::Disconnected) => {}
        other => panic!("expected Disconnected after unplug, got {other:?}"),
    }
    assert!(matches!(
        port.write_all(&[0xFA], 100_000_000),
        Err(SerialError::Disconnected)
    ));

    // Every frame the device made reached the host, but the corrupted one.
    assert_eq!(stats.mtdata2_frames, counters.len() as u64 + 1);
    assert_eq!(
        (stats.corrupted_frames, stats.garbage_bytes),
        (1, NOISE.len() as u64)
    );
    assert_eq!(stats.ignored_commands, 1);
}

#[test]
fn a_line_of_noise_is_reported_as_no_valid_frame_like_a_wrong_baud_rate() {
    let mut pty = open_pty().expect("openpty");
    let mut port = SerialPort::open(&pty.slave_path, 115_200).expect("open");
    pty.release_slave();
    // What a wrong baud rate delivers: bytes, but never a valid frame. The "device"
    // answers every write with noise.
    let mut master = File::from(pty.master);
    let device = thread::spawn(move || {
        let mut buf = [0u8; 256];
        let mut x = 0x9E37_79B9u32;
        let mut noise_bytes = 0u64;
        loop {
            match master.read(&mut buf) {
                Ok(0) | Err(_) => return noise_bytes,
                Ok(n) => {
                    let noise: Vec<u8> = (0..n * 3)
                        .map(|_| {
                            x ^= x << 13;
                            x ^= x >> 17;
                            x ^= x << 5;
                            // Never a preamble: a wrong baud rate rarely makes one either.
                            (x as u8) & 0xF7
                        })
                        .collect();
                    if master.write_all(&noise).is_err() {
                        return noise_bytes;
                    }
                    noise_bytes += noise.len() as u64;
                }
            }
        }
    });
    let mut decoder = FrameDecoder::new();
    let t0 = Instant::now();
    let err =
        configure_device(&mut port, &mut decoder, output(), 80_000_000).expect_err("no device");
    let waited = t0.elapsed();
    match &err {
        DriverError::NoValidFrame {
            waited_ns,
            garbage_bytes,
        } => {
            assert!(*garbage_bytes > 0);
            assert!(
                *waited_ns >= 160_000_000,
                "two sends of GoToConfig waited out"
            );
        }
        other => panic!("expected NoValidFrame, got {other:?}"),
    }
    assert!(err.to_string().contains("wrong baud rate"), "{err}");
    assert!(waited < Duration::from_secs(2));
    drop(port); // the device thread then reads EIO and ends
    assert!(device.join().unwrap() > 0);
}
