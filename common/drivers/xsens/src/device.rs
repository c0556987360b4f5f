//! [`EmulatedMti`]: a sans-IO stand-in for an MTi-300 on the other end of the line.
//!
//! It takes the host's bytes, answers configuration messages as the device does, and
//! in measurement state turns a [`TruthSample`] per base-rate tick into MTData2 frames
//! holding exactly the configured outputs, in the configured order. Its output is a
//! queue of *writes* (byte chunks a transport sends one `write` each), so faults can
//! shape what the host sees: a corrupted checksum, line noise, a frame split over
//! several writes or cut short, silence.
//!
//! Test support: it allocates (its write queue is a `VecDeque<Vec<u8>>`).

use std::collections::VecDeque;

use crate::command::{
    ack_frame, device_id_frame, error_code, error_frame, mid, OutputConfig, OutputEntry,
    RATE_EVERY_MESSAGE,
};
use crate::frame::{encode_frame, DecoderStats, Frame, FrameDecoder, MAX_PAYLOAD_LEN};
use crate::mount::convert_quaternion;
use crate::mount::{dcm_to_euler_zyx, quat_to_dcm};
use crate::mtdata2::{data_id, encode_mtdata2_ids, CoordinateFrame, MtData2, Precision, TYPE_MASK};
use crate::mtdata2::{CoordinateFrame as Cf, SAMPLE_TIME_FINE_HZ};

/// The MTi-300's internal output base rate.
pub const DEFAULT_BASE_RATE_HZ: u16 = 400;
/// Writes queued beyond this are dropped (and counted): nobody is draining the queue.
pub const MAX_QUEUED_WRITES: usize = 4096;

/// The device's state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Accepting configuration messages; not streaming.
    Config,
    /// Streaming MTData2.
    Measurement,
}

/// The physical truth of one tick, which the device reports as configured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthSample {
    /// Orientation of the sensor frame relative to `frame` (q0 real).
    pub quaternion: [f32; 4],
    /// Local frame of `quaternion`; converted when the output asks for another.
    pub frame: CoordinateFrame,
    /// Rate of turn in the sensor frame, rad/s.
    pub rate_of_turn_rad_s: [f32; 3],
    /// Specific force in the sensor frame, m/s².
    pub acceleration_m_s2: [f32; 3],
    /// Temperature, °C.
    pub temperature_c: f32,
    /// Status word to report.
    pub status_word: u32,
}

impl Default for TruthSample {
    /// Level, at rest, facing east (ENU identity).
    fn default() -> Self {
        Self {
            quaternion: [1.0, 0.0, 0.0, 0.0],
            frame: CoordinateFrame::Enu,
            rate_of_turn_rad_s: [0.0; 3],
            acceleration_m_s2: [0.0, 0.0, 9.81],
            temperature_c: 25.0,
            status_word: 0x0000_0003,
        }
    }
}

/// What the emulated device has sent and suffered.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EmulatorStats {
    /// MTData2 frames queued (including corrupted, split or cut ones).
    pub mtdata2_frames: u64,
    /// Replies queued (acks, DeviceId, errors).
    pub reply_frames: u64,
    /// Frames whose checksum was corrupted.
    pub corrupted_frames: u64,
    /// Frames cut short.
    pub truncated_frames: u64,
    /// Line-noise bytes queued.
    pub garbage_bytes: u64,
    /// Host frames dropped unanswered by [`EmulatedMti::ignore_next_commands`].
    pub ignored_commands: u64,
    /// Writes dropped because the queue was full.
    pub dropped_writes: u64,
}

#[derive(Default)]
struct Faults {
    corrupt_next: bool,
    truncate_next: Option<usize>,
    split_next: Option<Vec<usize>>,
    ignore_commands: u32,
    silent: bool,
}

/// Everything but the host-side decoder, so the decoder's callback can borrow it.
struct Core {
    device_id: u32,
    base_rate_hz: u16,
    mode: Mode,
    output: OutputConfig,
    tick_in_measurement: u64,
    packet_counter: u16,
    sample_time_fine: u32,
    writes: VecDeque<Vec<u8>>,
    faults: Faults,
    stats: EmulatorStats,
}

/// An emulated MTi: host bytes in, device writes out.
pub struct EmulatedMti {
    decoder: FrameDecoder,
    core: Core,
}

impl EmulatedMti {
    /// A device with `device_id` at [`DEFAULT_BASE_RATE_HZ`], in config state.
    pub fn new(device_id: u32) -> Self {
        Self::with_base_rate(device_id, DEFAULT_BASE_RATE_HZ).expect("400 Hz divides 10 kHz")
    }

    /// A device with another base rate; `None` unless it divides the 10 kHz
    /// SampleTimeFine clock (so every sample has a whole tick count).
    pub fn with_base_rate(device_id: u32, base_rate_hz: u16) -> Option<Self> {
        if base_rate_hz == 0 || SAMPLE_TIME_FINE_HZ % u32::from(base_rate_hz) != 0 {
            return None;
        }
        Some(Self {
            decoder: FrameDecoder::new(),
            core: Core {
                device_id,
                base_rate_hz,
                mode: Mode::Config,
                output: OutputConfig::new(),
                tick_in_measurement: 0,
                packet_counter: 0,
                sample_time_fine: 0,
                writes: VecDeque::new(),
                faults: Faults::default(),
                stats: EmulatorStats::default(),
            },
        })
    }

    /// Current state.
    pub fn mode(&self) -> Mode {
        self.core.mode
    }

    /// The output configuration in force.
    pub fn output_config(&self) -> &OutputConfig {
        &self.core.output
    }

    /// Base rate, Hz.
    pub fn base_rate_hz(&self) -> u16 {
        self.core.base_rate_hz
    }

    /// Counters of what was sent.
    pub fn stats(&self) -> EmulatorStats {
        self.core.stats
    }

    /// How the device's decoder saw the host's bytes.
    pub fn host_decoder_stats(&self) -> DecoderStats {
        self.decoder.stats()
    }

    /// PacketCounter of the next MTData2 message.
    pub fn set_packet_counter(&mut self, counter: u16) {
        self.core.packet_counter = counter;
    }

    /// SampleTimeFine of the next tick.
    pub fn set_sample_time_fine(&mut self, ticks: u32) {
        self.core.sample_time_fine = ticks;
    }

    /// Puts the device in measurement state with `output`, as if configured earlier
    /// (a device powered up measuring). Errors as SetOutputConfiguration would.
    pub fn start_measuring(&mut self, output: OutputConfig) -> Result<(), u8> {
        self.core.validate(&output)?;
        self.core.output = output;
        self.core.enter_measurement();
        Ok(())
    }

    /// Takes bytes written by the host; replies are queued.
    pub fn receive(&mut self, bytes: &[u8]) {
        let core = &mut self.core;
        self.decoder.push(bytes, |frame| core.on_host_frame(frame));
    }

    /// Advances one base-rate period with `truth`; in measurement state queues an
    /// MTData2 frame if any output is due. Returns whether one was queued.
    pub fn tick(&mut self, truth: &TruthSample) -> bool {
        self.core.tick(truth)
    }

    /// The next write to send, if any.
    pub fn pop_write(&mut self) -> Option<Vec<u8>> {
        self.core.writes.pop_front()
    }

    /// Writes waiting.
    pub fn queued_writes(&self) -> usize {
        self.core.writes.len()
    }

    /// Fault: the next frame queued gets a wrong checksum.
    pub fn corrupt_next_frame(&mut self) {
        self.core.faults.corrupt_next = true;
    }

    /// Fault: `bytes` of line noise, queued now as one write.
    pub fn inject_garbage(&mut self, bytes: &[u8]) {
        self.core.stats.garbage_bytes += bytes.len() as u64;
        self.core.push_write(bytes.to_vec());
    }

    /// Fault: the next frame queued goes out as several writes, cut at the byte offsets
    /// `at` (ascending; offsets outside the frame are ignored).
    pub fn split_next_frame(&mut self, at: &[usize]) {
        self.core.faults.split_next = Some(at.to_vec());
    }

    /// Fault: only the first `keep` bytes of the next frame queued are sent.
    pub fn truncate_next_frame(&mut self, keep: usize) {
        self.core.faults.truncate_next = Some(keep);
    }

    /// Fault: the device stays in measurement state but sends nothing (time and ticks
    /// advance; the packet counter does not, since no message is made).
    pub fn stop_streaming(&mut self) {
        self.core.faults.silent = true;
    }

    /// Undoes [`stop_streaming`](Self::stop_streaming).
    pub fn resume_streaming(&mut self) {
        self.core.faults.silent = false;
    }

    /// Fault: the next `n` host frames are dropped unanswered (a lost command).
    pub fn ignore_next_commands(&mut self, n: u32) {
        self.core.faults.ignore_commands = n;
    }
}

/// Output data ids the emulator can produce: float32, a valid coordinate system.
fn supported(data_id: u16) -> bool {
    let float32 = Precision::of(data_id) == Precision::Float32;
    match data_id & TYPE_MASK {
        data_id::PACKET_COUNTER | data_id::SAMPLE_TIME_FINE | data_id::STATUS_WORD => {
            data_id & 0xF == 0
        }
        data_id::QUATERNION | data_id::EULER_ANGLES => {
            float32 && CoordinateFrame::of(data_id).is_some()
        }
        data_id::ACCELERATION | data_id::RATE_OF_TURN | data_id::TEMPERATURE => data_id & 0xF == 0,
        _ => false,
    }
}

impl Core {
    fn on_host_frame(&mut self, frame: Frame<'_>) {
        if self.faults.ignore_commands > 0 {
            self.faults.ignore_commands -= 1;
            self.stats.ignored_commands += 1;
            return;
        }
        let mut out = [0u8; 256];
        let len = match frame.mid {
            mid::GO_TO_CONFIG => {
                self.mode = Mode::Config;
                ack_frame(frame.mid, &[], &mut out)
            }
            mid::REQ_DID => device_id_frame(self.device_id, &mut out),
            mid::SET_OUTPUT_CONFIGURATION if self.mode == Mode::Config => {
                match OutputConfig::parse_payload(frame.payload) {
                    Err(_) => error_frame(error_code::INVALID_PARAMETER, &mut out),
                    Ok(config) => match self.validate(&config) {
                        Err(code) => error_frame(code, &mut out),
                        Ok(()) => {
                            self.output = config;
                            // The device acknowledges with the configuration it took.
                            ack_frame(frame.mid, frame.payload, &mut out)
                        }
                    },
                }
            }
            mid::GO_TO_MEASUREMENT if self.mode == Mode::Config => {
                self.enter_measurement();
                ack_frame(frame.mid, &[], &mut out)
            }
            _ => error_frame(error_code::INVALID_MESSAGE, &mut out),
        }
        .expect("replies fit 256 bytes: the config payload is at most 128");
        self.stats.reply_frames += 1;
        self.queue_frame(&out[..len]);
    }

    /// The device's checks on an output configuration: producible fields, and rates it
    /// can derive from its base rate by decimation.
    fn validate(&self, config: &OutputConfig) -> Result<(), u8> {
        for e in config.entries() {
            if !supported(e.data_id) {
                return Err(error_code::INVALID_PARAMETER);
            }
            let r = e.rate_hz;
            if r != RATE_EVERY_MESSAGE
                && (r == 0 || r > self.base_rate_hz || self.base_rate_hz % r != 0)
            {
                return Err(error_code::INVALID_PERIOD);
            }
        }
        Ok(())
    }

    fn enter_measurement(&mut self) {
        self.mode = Mode::Measurement;
        self.tick_in_measurement = 0;
    }

    fn due(&self, e: &OutputEntry) -> bool {
        let r = e.rate_hz;
        r == RATE_EVERY_MESSAGE || self.tick_in_measurement % u64::from(self.base_rate_hz / r) == 0
    }

    fn tick(&mut self, truth: &TruthSample) -> bool {
        if self.mode != Mode::Measurement {
            return false;
        }
        let entries = self.output.entries();
        // A message is made when a rate-driven output is due, or on every tick when all
        // outputs are "every message" ones.
        let any_rated = entries.iter().any(|e| e.rate_hz != RATE_EVERY_MESSAGE);
        let make = !entries.is_empty()
            && (!any_rated
                || entries
                    .iter()
                    .any(|e| e.rate_hz != RATE_EVERY_MESSAGE && self.due(e)));
        let mut queued = false;
        if make && !self.faults.silent {
            let mut payload = [0u8; MAX_PAYLOAD_LEN];
            let mut pos = 0;
            for e in entries.iter().filter(|e| self.due(e)) {
                let value = self.value_for(e.data_id, truth);
                pos += encode_mtdata2_ids(&value, &[e.data_id], &mut payload[pos..])
                    .expect("supported ids with their values fit the payload");
            }
            let mut frame = [0u8; MAX_PAYLOAD_LEN + 7];
            let len = encode_frame(mid::MT_DATA2, &payload[..pos], &mut frame)
                .expect("payload within bounds");
            self.stats.mtdata2_frames += 1;
            self.queue_frame(&frame[..len]);
            self.packet_counter = self.packet_counter.wrapping_add(1);
            queued = true;
        }
        self.tick_in_measurement += 1;
        let step = SAMPLE_TIME_FINE_HZ / u32::from(self.base_rate_hz);
        self.sample_time_fine = self.sample_time_fine.wrapping_add(step);
        queued
    }

    /// The value of output `id` for this tick, orientation in the id's frame.
    fn value_for(&self, id: u16, truth: &TruthSample) -> MtData2 {
        let mut d = MtData2::default();
        match id & TYPE_MASK {
            data_id::PACKET_COUNTER => d.packet_counter = Some(self.packet_counter),
            data_id::SAMPLE_TIME_FINE => d.sample_time_fine = Some(self.sample_time_fine),
            data_id::STATUS_WORD => d.status_word = Some(truth.status_word),
            data_id::ACCELERATION => d.acceleration_m_s2 = Some(truth.acceleration_m_s2),
            data_id::RATE_OF_TURN => d.rate_of_turn_rad_s = Some(truth.rate_of_turn_rad_s),
            data_id::TEMPERATURE => d.temperature_c = Some(truth.temperature_c),
            data_id::QUATERNION | data_id::EULER_ANGLES => {
                let frame = CoordinateFrame::of(id).unwrap_or(Cf::Enu);
                // Unconverted when the frames agree, so golden values go out bit-exact.
                let q = if frame == truth.frame {
                    truth.quaternion
                } else {
                    convert_quaternion(truth.quaternion, truth.frame, frame)
                        .unwrap_or(truth.quaternion)
                };
                if id & TYPE_MASK == data_id::QUATERNION {
                    d.quaternion = Some(q);
                } else {
                    let e = dcm_to_euler_zyx(&quat_to_dcm(q.map(f64::from)));
                    d.euler_deg = Some(e.map(|a| a.to_degrees() as f32));
                }
                d.orientation_frame = Some(frame);
            }
            _ => {}
        }
        d
    }

    fn push_write(&mut self, bytes: Vec<u8>) {
        if self.writes.len() >= MAX_QUEUED_WRITES {
            self.stats.dropped_writes += 1;
        } else {
            self.writes.push_back(bytes);
        }
    }

    /// Queues a frame, applying the pending one-shot faults.
    fn queue_frame(&mut self, frame: &[u8]) {
        let mut bytes = frame.to_vec();
        if std::mem::take(&mut self.faults.corrupt_next) {
            let last = bytes.len() - 1;
            bytes[last] = bytes[last].wrapping_add(1);
            self.stats.corrupted_frames += 1;
        }
        if let Some(keep) = self.faults.truncate_next.take() {
            bytes.truncate(keep);
            self.stats.truncated_frames += 1;
        }
        match self.faults.split_next.take() {
            Some(cuts) => {
                let mut from = 0;
                for &cut in cuts.iter().filter(|&&c| c > 0 && c < bytes.len()) {
                    if cut > from {
                        self.push_write(bytes[from..cut].to_vec());
                        from = cut;
                    }
                }
                self.push_write(bytes[from..].to_vec());
            }
            None => self.push_write(bytes),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::command::{
        go_to_config_frame, go_to_measurement_frame, req_did_frame, set_output_configuration_frame,
    };
    use crate::frame::checksum_ok;
    use crate::mtdata2::parse_mtdata2;

    fn send(
        dev: &mut EmulatedMti,
        build: impl Fn(&mut [u8]) -> Result<usize, crate::frame::EncodeError>,
    ) {
        let mut buf = [0u8; 256];
        let n = build(&mut buf).unwrap();
        dev.receive(&buf[..n]);
    }

    /// Every queued write, decoded: (mid, payload).
    fn drain(dev: &mut EmulatedMti) -> Vec<(u8, Vec<u8>)> {
        let mut dec = FrameDecoder::new();
        let mut got = Vec::new();
        while let Some(w) = dev.pop_write() {
            dec.push(&w, |f| got.push((f.mid, f.payload.to_vec())));
        }
        got
    }

    fn output(entries: &[(u16, u16)]) -> OutputConfig {
        let mut c = OutputConfig::new();
        for &(id, rate) in entries {
            c.push(id, rate).unwrap();
        }
        c
    }

    fn configure(dev: &mut EmulatedMti, c: &OutputConfig) -> Vec<(u8, Vec<u8>)> {
        send(dev, go_to_config_frame);
        send(dev, req_did_frame);
        send(dev, |out| set_output_configuration_frame(c, out));
        send(dev, go_to_measurement_frame);
        drain(dev)
    }

    #[test]
    fn answers_the_configuration_sequence() {
        let mut dev = EmulatedMti::new(0x0370_03F8);
        let c = output(&[(0x1020, RATE_EVERY_MESSAGE), (0x2010, 100)]);
        let replies = configure(&mut dev, &c);
        let mut echo = [0u8; 8];
        c.encode_payload(&mut echo).unwrap();
        assert_eq!(
            replies,
            vec![
                (mid::GO_TO_CONFIG_ACK, vec![]),
                (mid::DEVICE_ID, vec![0x03, 0x70, 0x03, 0xF8]),
                (mid::SET_OUTPUT_CONFIGURATION_ACK, echo.to_vec()),
                (mid::GO_TO_MEASUREMENT_ACK, vec![]),
            ]
        );
        assert_eq!(dev.mode(), Mode::Measurement);
        assert_eq!(dev.output_config(), &c);
        assert_eq!(dev.stats().reply_frames, 4);
    }

    #[test]
    fn refuses_rates_the_base_rate_cannot_give_and_unknown_outputs_and_mids() {
        let mut dev = EmulatedMti::new(1);
        send(&mut dev, go_to_config_frame);
        drain(&mut dev);
        for (entries, code) in [
            (&[(0x2010u16, 300u16)][..], error_code::INVALID_PERIOD), // 400 % 300 != 0
            (&[(0x2010, 800)], error_code::INVALID_PERIOD),           // above the base rate
            (&[(0x2010, 0)], error_code::INVALID_PERIOD),
            (&[(0xC020, 100)], error_code::INVALID_PARAMETER), // magnetometer: not emulated
            (&[(0x2013, 100)], error_code::INVALID_PARAMETER), // float64: not emulated
        ] {
            send(&mut dev, |out| {
                set_output_configuration_frame(&output(entries), out)
            });
            assert_eq!(
                drain(&mut dev),
                vec![(mid::ERROR, vec![code])],
                "{entries:?}"
            );
        }
        let mut buf = [0u8; 8];
        let n = encode_frame(0x77, &[], &mut buf).unwrap();
        dev.receive(&buf[..n]);
        assert_eq!(
            drain(&mut dev),
            vec![(mid::ERROR, vec![error_code::INVALID_MESSAGE])]
        );
        assert_eq!(
            dev.output_config(),
            &OutputConfig::new(),
            "refused configs leave it unchanged"
        );
    }

    #[test]
    fn streams_only_the_configured_fields_at_their_rates() {
        let mut dev = EmulatedMti::new(1);
        let c = output(&[
            (0x1020, RATE_EVERY_MESSAGE),
            (0x1060, RATE_EVERY_MESSAGE),
            (0x8020, 400),
            (0x2014, 100),
        ]);
        configure(&mut dev, &c);
        dev.set_packet_counter(65534);
        dev.set_sample_time_fine(1000);
        let truth = TruthSample {
            rate_of_turn_rad_s: [0.1, 0.2, 0.3],
            ..TruthSample::default()
        };
        let mut msgs = Vec::new();
        for _ in 0..8 {
            assert!(dev.tick(&truth));
            msgs.extend(drain(&mut dev));
        }
        assert_eq!(msgs.len(), 8);
        for (i, (m, payload)) in msgs.iter().enumerate() {
            assert_eq!(*m, mid::MT_DATA2);
            let d = parse_mtdata2(payload).unwrap();
            assert_eq!(d.packet_counter, Some(65534u16.wrapping_add(i as u16)));
            assert_eq!(d.sample_time_fine, Some(1000 + 25 * i as u32));
            assert_eq!(d.rate_of_turn_rad_s, Some([0.1, 0.2, 0.3]));
            assert_eq!(d.acceleration_m_s2, None, "not configured");
            // 100 Hz of a 400 Hz base: ticks 0 and 4. ENU identity seen in NED.
            if i % 4 == 0 {
                assert_eq!(d.orientation_frame, Some(CoordinateFrame::Ned));
                let q = d.quaternion.unwrap();
                let want = convert_quaternion([1.0, 0.0, 0.0, 0.0], Cf::Enu, Cf::Ned).unwrap();
                assert_eq!(q, want);
            } else {
                assert_eq!(d.quaternion, None);
            }
        }
    }

    #[test]
    fn only_every_message_outputs_stream_at_the_base_rate_and_config_mode_is_silent() {
        let mut dev = EmulatedMti::new(1);
        assert!(
            !dev.tick(&TruthSample::default()),
            "config state sends nothing"
        );
        configure(&mut dev, &output(&[(0x1020, RATE_EVERY_MESSAGE)]));
        assert!(dev.tick(&TruthSample::default()));
        assert!(dev.tick(&TruthSample::default()));
        assert_eq!(drain(&mut dev).len(), 2);
        send(&mut dev, go_to_config_frame);
        assert!(!dev.tick(&TruthSample::default()));
        assert_eq!(drain(&mut dev), vec![(mid::GO_TO_CONFIG_ACK, vec![])]);
    }

    #[test]
    fn euler_output_is_the_truth_quaternion_as_zyx_degrees() {
        let mut dev = EmulatedMti::new(1);
        configure(&mut dev, &output(&[(0x2034, 400)]));
        // ENU identity seen from NED: roll 180°, yaw 90°.
        dev.tick(&TruthSample::default());
        let (_, payload) = drain(&mut dev).pop().unwrap();
        let e = parse_mtdata2(&payload).unwrap().euler_deg.unwrap();
        assert!(
            (e[0].abs() - 180.0).abs() < 1e-3 && e[1].abs() < 1e-3 && (e[2] - 90.0).abs() < 1e-3,
            "{e:?}"
        );
    }

    #[test]
    fn faults_shape_the_writes() {
        let mut dev = EmulatedMti::new(1);
        configure(&mut dev, &output(&[(0x1020, 400)]));
        let t = TruthSample::default();

        dev.corrupt_next_frame();
        dev.tick(&t);
        let w = dev.pop_write().unwrap();
        assert!(!checksum_ok(&w));

        dev.inject_garbage(&[1, 2, 3]);
        assert_eq!(dev.pop_write().unwrap(), vec![1, 2, 3]);

        dev.split_next_frame(&[2, 5, 100]);
        dev.tick(&t);
        let parts: Vec<Vec<u8>> = std::iter::from_fn(|| dev.pop_write()).collect();
        assert_eq!(
            parts.iter().map(Vec::len).collect::<Vec<_>>(),
            vec![2, 3, 5],
            "a 10-byte frame cut at 2 and 5"
        );
        assert!(checksum_ok(&parts.concat()));

        dev.truncate_next_frame(4);
        dev.tick(&t);
        assert_eq!(dev.pop_write().unwrap().len(), 4);

        dev.stop_streaming();
        assert!(!dev.tick(&t));
        assert_eq!(dev.queued_writes(), 0);
        dev.resume_streaming();
        assert!(dev.tick(&t));

        dev.ignore_next_commands(1);
        send(&mut dev, req_did_frame);
        send(&mut dev, req_did_frame);
        let replies: Vec<u8> = drain(&mut dev).into_iter().map(|(m, _)| m).collect();
        assert_eq!(replies, vec![mid::MT_DATA2, mid::DEVICE_ID]);
        let s = dev.stats();
        assert_eq!(
            (
                s.corrupted_frames,
                s.truncated_frames,
                s.garbage_bytes,
                s.ignored_commands
            ),
            (1, 1, 3, 1)
        );
    }

    #[test]
    fn base_rate_must_divide_the_sample_time_clock() {
        assert!(EmulatedMti::with_base_rate(1, 0).is_none());
        assert!(EmulatedMti::with_base_rate(1, 300).is_none());
        assert_eq!(
            EmulatedMti::with_base_rate(1, 1000).unwrap().base_rate_hz(),
            1000
        );
    }
}
