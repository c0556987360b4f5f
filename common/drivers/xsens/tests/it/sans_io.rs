//! Host and emulated device wired together without IO: the configuration sequence on a
//! simulated clock, including a lost command (retry), a refused configuration and a
//! silent device, then streaming with faults and the decoder's exact accounting.

use kestrel_xsens::command::{
    error_code, Action, ConfigError, ConfigSequence, ConfigStep, OutputConfig,
};
use kestrel_xsens::device::{EmulatedMti, Mode, TruthSample};
use kestrel_xsens::frame::FrameDecoder;
use kestrel_xsens::mtdata2::parse_mtdata2;

const STEP_TIMEOUT_NS: u64 = 50_000_000;
/// Simulated one-way latency of the line: each poll advances the clock this much.
const LATENCY_NS: u64 = 1_000_000;

fn output(entries: &[(u16, u16)]) -> OutputConfig {
    let mut c = OutputConfig::new();
    for &(id, rate) in entries {
        c.push(id, rate).unwrap();
    }
    c
}

/// Runs the sequence against `dev` until it ends; returns the outcome, the simulated
/// time taken, and how many frames the host sent.
fn run(
    dev: &mut EmulatedMti,
    host: &mut FrameDecoder,
    output: OutputConfig,
) -> (Result<u32, ConfigError>, u64, u32) {
    let mut seq = ConfigSequence::new(output, STEP_TIMEOUT_NS);
    let mut now_ns = 0;
    let mut sends = 0;
    loop {
        match seq.poll(now_ns) {
            Action::Send(bytes) => {
                sends += 1;
                dev.receive(bytes);
            }
            Action::Wait { deadline_ns } => {
                let mut got = false;
                while let Some(w) = dev.pop_write() {
                    got = true;
                    host.push(&w, |f| seq.on_frame(f));
                }
                // Nothing arrives: sleep to the deadline, as a poll with that timeout.
                now_ns = if got {
                    now_ns + LATENCY_NS
                } else {
                    deadline_ns
                };
            }
            Action::Done { device_id } => return (Ok(device_id), now_ns, sends),
            Action::Failed(e) => return (Err(e), now_ns, sends),
        }
    }
}

#[test]
fn configures_the_emulator_and_streams_exactly_the_requested_fields() {
    let mut dev = EmulatedMti::new(0x0370_03F8);
    let mut host = FrameDecoder::new();
    let (result, _, sends) = run(
        &mut dev,
        &mut host,
        output(&[(0x1020, 0xFFFF), (0x2014, 200), (0x8020, 400)]),
    );
    assert_eq!(result, Ok(0x0370_03F8));
    assert_eq!(sends, 4, "one frame per step");
    assert_eq!(dev.mode(), Mode::Measurement);

    let mut counters = Vec::new();
    for _ in 0..40 {
        dev.tick(&TruthSample::default());
        while let Some(w) = dev.pop_write() {
            host.push(&w, |f| {
                let d = parse_mtdata2(f.payload).unwrap();
                assert!(
                    d.acceleration_m_s2.is_none() && d.status_word.is_none(),
                    "not requested"
                );
                assert!(d.rate_of_turn_rad_s.is_some());
                counters.push((d.packet_counter.unwrap(), d.quaternion.is_some()));
            });
        }
    }
    assert_eq!(counters.len(), 40);
    for (i, &(c, has_q)) in counters.iter().enumerate() {
        assert_eq!(c as usize, i);
        assert_eq!(has_q, i % 2 == 0, "200 Hz quaternion on a 400 Hz base");
    }
}

#[test]
fn a_lost_command_is_sent_again_once() {
    let mut dev = EmulatedMti::new(9);
    let mut host = FrameDecoder::new();
    dev.ignore_next_commands(1);
    let (result, elapsed_ns, sends) = run(&mut dev, &mut host, output(&[(0x1020, 0xFFFF)]));
    assert_eq!(result, Ok(9));
    assert_eq!(sends, 5, "GoToConfig twice, then the three others");
    assert!(
        elapsed_ns >= STEP_TIMEOUT_NS,
        "the retry waited out one timeout"
    );
}

#[test]
fn a_device_twice_silent_times_out_on_that_step() {
    let mut dev = EmulatedMti::new(9);
    let mut host = FrameDecoder::new();
    dev.ignore_next_commands(2);
    let (result, elapsed_ns, sends) = run(&mut dev, &mut host, output(&[(0x1020, 0xFFFF)]));
    assert_eq!(
        result,
        Err(ConfigError::Timeout {
            step: ConfigStep::GoToConfig
        })
    );
    assert_eq!((sends, elapsed_ns), (2, 2 * STEP_TIMEOUT_NS));
}

#[test]
fn a_rate_the_base_rate_cannot_divide_is_refused_by_the_device() {
    let mut dev = EmulatedMti::new(9);
    let mut host = FrameDecoder::new();
    let (result, _, _) = run(&mut dev, &mut host, output(&[(0x2010, 300)]));
    assert_eq!(
        result,
        Err(ConfigError::DeviceError {
            step: ConfigStep::SetOutputConfiguration,
            code: error_code::INVALID_PERIOD
        })
    );
    assert_eq!(dev.mode(), Mode::Config);
}

#[test]
fn reconfiguring_a_streaming_device_ignores_its_data_and_succeeds() {
    let mut dev = EmulatedMti::new(3);
    dev.start_measuring(output(&[(0x1020, 0xFFFF)])).unwrap();
    // Data already queued when the host starts.
    for _ in 0..10 {
        dev.tick(&TruthSample::default());
    }
    let mut host = FrameDecoder::new();
    let (result, _, _) = run(&mut dev, &mut host, output(&[(0x2010, 100)]));
    assert_eq!(result, Ok(3));
    assert_eq!(host.stats().frames, 10 + 4);
}

#[test]
fn faults_in_the_stream_are_counted_exactly_by_the_host_decoder() {
    let mut dev = EmulatedMti::new(1);
    dev.start_measuring(output(&[(0x1020, 0xFFFF), (0x2010, 400)]))
        .unwrap();
    let mut host = FrameDecoder::new();
    let mut counters = Vec::new();
    let frame_len = 4 + 5 + 19 + 1;
    for i in 0..100u32 {
        match i {
            10 => dev.inject_garbage(&[0x55; 7]),
            20 => dev.corrupt_next_frame(),
            30 => dev.split_next_frame(&[1, 3, 17]),
            40 => dev.truncate_next_frame(11),
            _ => {}
        }
        dev.tick(&TruthSample::default());
        while let Some(w) = dev.pop_write() {
            host.push(&w, |f| {
                counters.push(parse_mtdata2(f.payload).unwrap().packet_counter.unwrap())
            });
        }
    }
    let s = host.stats();
    assert_eq!(s.frames, 98, "all but the corrupted and the truncated one");
    assert_eq!((s.bad_checksum, s.truncated, s.oversize), (1, 1, 0));
    assert_eq!(s.garbage_bytes, 7 + frame_len + 11);
    let lost: Vec<u16> = (0..100).filter(|c| !counters.contains(c)).collect();
    assert_eq!(lost, vec![20, 40]);
}
