//! Configuration messages and the host-side [`ConfigSequence`] state machine.
//!
//! The sequence is sans-IO: the caller feeds it frames and the current time in
//! nanoseconds, and sends the bytes it is told to.

use crate::frame::{encode_frame, frame_len, EncodeError, Frame};

/// XBus message identifiers used by this driver.
pub mod mid {
    /// Request the device id.
    pub const REQ_DID: u8 = 0x00;
    /// Device id reply (4-byte payload).
    pub const DEVICE_ID: u8 = 0x01;
    /// Reply to InitBus, carrying the device id (4-byte payload).
    pub const INIT_MT_RESULTS: u8 = 0x03;
    /// Enter measurement state.
    pub const GO_TO_MEASUREMENT: u8 = 0x10;
    /// Acknowledge of GoToMeasurement.
    pub const GO_TO_MEASUREMENT_ACK: u8 = 0x11;
    /// Enter configuration state.
    pub const GO_TO_CONFIG: u8 = 0x30;
    /// Acknowledge of GoToConfig.
    pub const GO_TO_CONFIG_ACK: u8 = 0x31;
    /// Measurement data.
    pub const MT_DATA2: u8 = 0x36;
    /// Sent by the device at power-up.
    pub const WAKE_UP: u8 = 0x3E;
    /// Error reply (1-byte error code).
    pub const ERROR: u8 = 0x42;
    /// Set the output configuration: (data id, rate) pairs.
    pub const SET_OUTPUT_CONFIGURATION: u8 = 0xC0;
    /// Acknowledge of SetOutputConfiguration, echoing the configuration.
    pub const SET_OUTPUT_CONFIGURATION_ACK: u8 = 0xC1;
}

/// Error codes of the Error (0x42) message the emulated device sends.
pub mod error_code {
    /// The period or rate asked for is not possible.
    pub const INVALID_PERIOD: u8 = 0x03;
    /// The message is not valid (unknown MID, or not allowed in this state).
    pub const INVALID_MESSAGE: u8 = 0x04;
    /// A parameter is out of range (e.g. an output the device cannot produce).
    pub const INVALID_PARAMETER: u8 = 0x21;
}

/// Rate value meaning "in every output message" (used for counters, time and status).
pub const RATE_EVERY_MESSAGE: u16 = 0xFFFF;
/// Most (data id, rate) pairs an [`OutputConfig`] holds.
pub const MAX_OUTPUT_ENTRIES: usize = 32;
/// Longest configuration frame the sequence sends.
pub const MAX_CONFIG_FRAME_LEN: usize = frame_len(4 * MAX_OUTPUT_ENTRIES);

/// One requested output: a data id (format bits included) at a rate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct OutputEntry {
    /// MTData2 data id.
    pub data_id: u16,
    /// Output rate in Hz, or [`RATE_EVERY_MESSAGE`].
    pub rate_hz: u16,
}

/// Why an output configuration could not be built or read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputConfigError {
    /// More than [`MAX_OUTPUT_ENTRIES`] entries.
    TooManyEntries,
    /// A payload whose length is not a multiple of 4.
    BadLength {
        /// The payload length.
        len: usize,
    },
}

/// The SetOutputConfiguration payload: up to [`MAX_OUTPUT_ENTRIES`] entries in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OutputConfig {
    entries: [OutputEntry; MAX_OUTPUT_ENTRIES],
    len: usize,
}

impl Default for OutputConfig {
    fn default() -> Self {
        Self::new()
    }
}

impl OutputConfig {
    /// An empty configuration.
    pub const fn new() -> Self {
        Self {
            entries: [OutputEntry {
                data_id: 0,
                rate_hz: 0,
            }; MAX_OUTPUT_ENTRIES],
            len: 0,
        }
    }

    /// A configuration of `entries`, in order.
    pub fn from_entries(entries: &[OutputEntry]) -> Result<Self, OutputConfigError> {
        let mut config = Self::new();
        for e in entries {
            config.push(e.data_id, e.rate_hz)?;
        }
        Ok(config)
    }

    /// Appends an output.
    pub fn push(&mut self, data_id: u16, rate_hz: u16) -> Result<(), OutputConfigError> {
        if self.len == MAX_OUTPUT_ENTRIES {
            return Err(OutputConfigError::TooManyEntries);
        }
        self.entries[self.len] = OutputEntry { data_id, rate_hz };
        self.len += 1;
        Ok(())
    }

    /// The entries in order.
    pub fn entries(&self) -> &[OutputEntry] {
        &self.entries[..self.len]
    }

    /// Writes the big-endian payload into `out`, returning its length.
    pub fn encode_payload(&self, out: &mut [u8]) -> Result<usize, EncodeError> {
        let needed = 4 * self.len;
        if out.len() < needed {
            return Err(EncodeError::BufferTooSmall { needed });
        }
        for (chunk, e) in out.chunks_exact_mut(4).zip(self.entries()) {
            chunk[..2].copy_from_slice(&e.data_id.to_be_bytes());
            chunk[2..].copy_from_slice(&e.rate_hz.to_be_bytes());
        }
        Ok(needed)
    }

    /// Reads a SetOutputConfiguration payload (or its acknowledge's echo).
    pub fn parse_payload(payload: &[u8]) -> Result<Self, OutputConfigError> {
        if payload.len() % 4 != 0 {
            return Err(OutputConfigError::BadLength { len: payload.len() });
        }
        let mut config = Self::new();
        for c in payload.chunks_exact(4) {
            config.push(
                u16::from_be_bytes([c[0], c[1]]),
                u16::from_be_bytes([c[2], c[3]]),
            )?;
        }
        Ok(config)
    }
}

/// GoToConfig frame (`FA FF 30 00 D1`).
pub fn go_to_config_frame(out: &mut [u8]) -> Result<usize, EncodeError> {
    encode_frame(mid::GO_TO_CONFIG, &[], out)
}

/// ReqDID frame.
pub fn req_did_frame(out: &mut [u8]) -> Result<usize, EncodeError> {
    encode_frame(mid::REQ_DID, &[], out)
}

/// GoToMeasurement frame (`FA FF 10 00 F1`).
pub fn go_to_measurement_frame(out: &mut [u8]) -> Result<usize, EncodeError> {
    encode_frame(mid::GO_TO_MEASUREMENT, &[], out)
}

/// SetOutputConfiguration frame for `config`.
pub fn set_output_configuration_frame(
    config: &OutputConfig,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let mut payload = [0u8; 4 * MAX_OUTPUT_ENTRIES];
    let n = config.encode_payload(&mut payload)?;
    encode_frame(mid::SET_OUTPUT_CONFIGURATION, &payload[..n], out)
}

/// The acknowledge of `request_mid` (request + 1) with `payload` (device side).
pub fn ack_frame(request_mid: u8, payload: &[u8], out: &mut [u8]) -> Result<usize, EncodeError> {
    encode_frame(request_mid.wrapping_add(1), payload, out)
}

/// A DeviceId reply (device side).
pub fn device_id_frame(device_id: u32, out: &mut [u8]) -> Result<usize, EncodeError> {
    encode_frame(mid::DEVICE_ID, &device_id.to_be_bytes(), out)
}

/// An Error reply (device side).
pub fn error_frame(code: u8, out: &mut [u8]) -> Result<usize, EncodeError> {
    encode_frame(mid::ERROR, &[code], out)
}

/// The device id in a DeviceId or InitMTResults payload (exactly 4 bytes, big-endian).
pub fn parse_device_id(payload: &[u8]) -> Option<u32> {
    <[u8; 4]>::try_from(payload).ok().map(u32::from_be_bytes)
}

/// A step of [`ConfigSequence`], in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigStep {
    /// GoToConfig, expecting GoToConfigAck.
    GoToConfig,
    /// ReqDID, expecting DeviceId.
    ReqDid,
    /// SetOutputConfiguration, expecting its acknowledge echoing the configuration.
    SetOutputConfiguration,
    /// GoToMeasurement, expecting GoToMeasurementAck.
    GoToMeasurement,
}

impl ConfigStep {
    const fn reply_mid(self) -> u8 {
        match self {
            ConfigStep::GoToConfig => mid::GO_TO_CONFIG_ACK,
            ConfigStep::ReqDid => mid::DEVICE_ID,
            ConfigStep::SetOutputConfiguration => mid::SET_OUTPUT_CONFIGURATION_ACK,
            ConfigStep::GoToMeasurement => mid::GO_TO_MEASUREMENT_ACK,
        }
    }

    const fn next(self) -> Option<Self> {
        match self {
            ConfigStep::GoToConfig => Some(ConfigStep::ReqDid),
            ConfigStep::ReqDid => Some(ConfigStep::SetOutputConfiguration),
            ConfigStep::SetOutputConfiguration => Some(ConfigStep::GoToMeasurement),
            ConfigStep::GoToMeasurement => None,
        }
    }
}

/// Why the configuration sequence failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigError {
    /// No reply to `step` within the step timeout, after its one retry.
    Timeout {
        /// The step that got no reply.
        step: ConfigStep,
    },
    /// The device answered `step` with an Error message.
    DeviceError {
        /// The step the device refused.
        step: ConfigStep,
        /// Its error code.
        code: u8,
    },
    /// A reply that is not the one `step` expects (or a malformed one).
    UnexpectedReply {
        /// The step waiting.
        step: ConfigStep,
        /// The message id received.
        mid: u8,
    },
    /// The SetOutputConfiguration acknowledge echoed another configuration.
    OutputConfigMismatch,
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ConfigError::Timeout { step } => write!(f, "no reply to {step:?} (sent twice)"),
            ConfigError::DeviceError { step, code } => {
                write!(f, "device refused {step:?} with error {code:#04x}")
            }
            ConfigError::UnexpectedReply { step, mid } => {
                write!(
                    f,
                    "unexpected reply (MID {mid:#04x}) while waiting for {step:?}"
                )
            }
            ConfigError::OutputConfigMismatch => {
                write!(f, "the device acknowledged another output configuration")
            }
        }
    }
}

/// What the caller does next.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action<'a> {
    /// Write these bytes to the device, then poll again.
    Send(&'a [u8]),
    /// Feed received frames to [`ConfigSequence::on_frame`]; poll again by `deadline_ns`.
    Wait {
        /// Caller-clock time at which the current step times out.
        deadline_ns: u64,
    },
    /// The device is measuring with the requested outputs.
    Done {
        /// Its device id.
        device_id: u32,
    },
    /// The sequence stopped.
    Failed(ConfigError),
}

/// How many times a step is sent before it times out: once, then one retry.
pub const SENDS_PER_STEP: u8 = 2;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    ToSend,
    Awaiting { deadline_ns: u64 },
    Done,
    Failed(ConfigError),
}

/// Host-side configuration: GoToConfig → ReqDID → SetOutputConfiguration →
/// GoToMeasurement, each waiting for its reply.
///
/// A step without a reply within `step_timeout_ns` is sent once more (a reply lost to
/// line noise is the usual cause); a second silence fails with
/// [`ConfigError::Timeout`]. A device Error reply is final: the device understood and
/// refused. MTData2 and WakeUp messages are ignored throughout (the device may still
/// be streaming when GoToConfig is sent), and so is a repeated reply to an earlier step
/// (an answer to the retry arriving late).
pub struct ConfigSequence {
    output: OutputConfig,
    step_timeout_ns: u64,
    step: ConfigStep,
    sends: u8,
    state: State,
    device_id: u32,
    tx: [u8; MAX_CONFIG_FRAME_LEN],
    tx_len: usize,
}

impl ConfigSequence {
    /// A sequence that configures `output`, allowing `step_timeout_ns` per reply.
    pub fn new(output: OutputConfig, step_timeout_ns: u64) -> Self {
        Self {
            output,
            step_timeout_ns,
            step: ConfigStep::GoToConfig,
            sends: 0,
            state: State::ToSend,
            device_id: 0,
            tx: [0; MAX_CONFIG_FRAME_LEN],
            tx_len: 0,
        }
    }

    /// True once the sequence is done or failed: later frames are not its business.
    pub fn is_finished(&self) -> bool {
        matches!(self.state, State::Done | State::Failed(_))
    }

    /// The step in progress (the last one once done).
    pub fn step(&self) -> ConfigStep {
        self.step
    }

    /// The next thing to do at caller time `now_ns`.
    pub fn poll(&mut self, now_ns: u64) -> Action<'_> {
        match self.state {
            State::Done => {
                return Action::Done {
                    device_id: self.device_id,
                }
            }
            State::Failed(e) => return Action::Failed(e),
            State::Awaiting { deadline_ns } if now_ns < deadline_ns => {
                return Action::Wait { deadline_ns }
            }
            State::Awaiting { .. } if self.sends >= SENDS_PER_STEP => {
                let e = ConfigError::Timeout { step: self.step };
                self.state = State::Failed(e);
                return Action::Failed(e);
            }
            State::Awaiting { .. } | State::ToSend => {}
        }
        // Every frame fits in `tx`: the output config is bounded by its type.
        let len = match self.step {
            ConfigStep::GoToConfig => go_to_config_frame(&mut self.tx),
            ConfigStep::ReqDid => req_did_frame(&mut self.tx),
            ConfigStep::SetOutputConfiguration => {
                set_output_configuration_frame(&self.output, &mut self.tx)
            }
            ConfigStep::GoToMeasurement => go_to_measurement_frame(&mut self.tx),
        }
        .expect("config frames fit MAX_CONFIG_FRAME_LEN");
        self.tx_len = len;
        self.sends += 1;
        self.state = State::Awaiting {
            deadline_ns: now_ns.saturating_add(self.step_timeout_ns),
        };
        Action::Send(&self.tx[..self.tx_len])
    }

    /// Takes a frame received from the device.
    pub fn on_frame(&mut self, frame: Frame<'_>) {
        if !matches!(self.state, State::Awaiting { .. }) {
            return;
        }
        let step = self.step;
        match frame.mid {
            mid::MT_DATA2 | mid::WAKE_UP => {}
            mid::ERROR => {
                let code = frame.payload.first().copied().unwrap_or(0);
                self.state = State::Failed(ConfigError::DeviceError { step, code });
            }
            m if m == step.reply_mid() => self.on_reply(frame.payload),
            m if self.is_earlier_reply(m) => {}
            m => self.state = State::Failed(ConfigError::UnexpectedReply { step, mid: m }),
        }
    }

    fn on_reply(&mut self, payload: &[u8]) {
        let step = self.step;
        match step {
            ConfigStep::ReqDid => match parse_device_id(payload) {
                Some(id) => self.device_id = id,
                None => {
                    self.state = State::Failed(ConfigError::UnexpectedReply {
                        step,
                        mid: mid::DEVICE_ID,
                    });
                    return;
                }
            },
            ConfigStep::SetOutputConfiguration => {
                if OutputConfig::parse_payload(payload).ok() != Some(self.output) {
                    self.state = State::Failed(ConfigError::OutputConfigMismatch);
                    return;
                }
            }
            ConfigStep::GoToConfig | ConfigStep::GoToMeasurement => {}
        }
        match step.next() {
            Some(next) => {
                self.step = next;
                self.sends = 0;
                self.state = State::ToSend;
            }
            None => self.state = State::Done,
        }
    }

    /// True for the reply mid of a step already completed.
    fn is_earlier_reply(&self, m: u8) -> bool {
        let mut s = ConfigStep::GoToConfig;
        while s != self.step {
            if s.reply_mid() == m {
                return true;
            }
            s = match s.next() {
                Some(n) => n,
                None => return false,
            };
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::FrameDecoder;

    fn config() -> OutputConfig {
        OutputConfig::from_entries(&[
            OutputEntry {
                data_id: 0x1020,
                rate_hz: RATE_EVERY_MESSAGE,
            },
            OutputEntry {
                data_id: 0x2010,
                rate_hz: 400,
            },
        ])
        .unwrap()
    }

    /// Feeds `bytes` (one frame) to the sequence.
    fn reply(seq: &mut ConfigSequence, bytes: &[u8]) {
        let mut dec = FrameDecoder::new();
        let mut input = bytes;
        let frame = dec.decode(&mut input).expect("a frame");
        seq.on_frame(frame);
    }

    fn frame_of(mid: u8, payload: &[u8]) -> Vec<u8> {
        let mut out = vec![0u8; frame_len(payload.len())];
        encode_frame(mid, payload, &mut out).unwrap();
        out
    }

    fn sent(action: Action<'_>) -> Vec<u8> {
        match action {
            Action::Send(bytes) => bytes.to_vec(),
            other => panic!("expected Send, got {other:?}"),
        }
    }

    #[test]
    fn output_config_payload_round_trips_and_is_bounded() {
        let c = config();
        let mut out = [0u8; 8];
        assert_eq!(c.encode_payload(&mut out), Ok(8));
        assert_eq!(out, [0x10, 0x20, 0xFF, 0xFF, 0x20, 0x10, 0x01, 0x90]);
        assert_eq!(OutputConfig::parse_payload(&out), Ok(c));
        assert_eq!(
            OutputConfig::parse_payload(&out[..7]),
            Err(OutputConfigError::BadLength { len: 7 })
        );
        let mut full = OutputConfig::new();
        for i in 0..MAX_OUTPUT_ENTRIES {
            full.push(i as u16, 1).unwrap();
        }
        assert_eq!(full.push(0, 1), Err(OutputConfigError::TooManyEntries));
    }

    #[test]
    fn happy_path_sends_each_step_and_finishes_with_the_device_id() {
        let mut seq = ConfigSequence::new(config(), 100);
        assert_eq!(sent(seq.poll(0)), frame_of(mid::GO_TO_CONFIG, &[]));
        assert_eq!(seq.poll(10), Action::Wait { deadline_ns: 100 });
        // Streaming data still arriving is ignored.
        reply(&mut seq, &frame_of(mid::MT_DATA2, &[0x10, 0x20, 2, 0, 1]));
        reply(&mut seq, &frame_of(mid::GO_TO_CONFIG_ACK, &[]));
        assert_eq!(sent(seq.poll(20)), frame_of(mid::REQ_DID, &[]));
        reply(
            &mut seq,
            &frame_of(mid::DEVICE_ID, &[0x03, 0x70, 0x03, 0xF8]),
        );
        let expected = frame_of(
            mid::SET_OUTPUT_CONFIGURATION,
            &[0x10, 0x20, 0xFF, 0xFF, 0x20, 0x10, 0x01, 0x90],
        );
        assert_eq!(sent(seq.poll(30)), expected);
        reply(
            &mut seq,
            &frame_of(mid::SET_OUTPUT_CONFIGURATION_ACK, &expected[4..12]),
        );
        assert_eq!(sent(seq.poll(40)), frame_of(mid::GO_TO_MEASUREMENT, &[]));
        reply(&mut seq, &frame_of(mid::GO_TO_MEASUREMENT_ACK, &[]));
        assert_eq!(
            seq.poll(50),
            Action::Done {
                device_id: 0x0370_03F8
            }
        );
        assert_eq!(
            seq.poll(1_000),
            Action::Done {
                device_id: 0x0370_03F8
            }
        );
    }

    #[test]
    fn a_silent_step_is_retried_once_then_times_out() {
        let mut seq = ConfigSequence::new(config(), 100);
        let first = sent(seq.poll(0));
        assert_eq!(seq.poll(99), Action::Wait { deadline_ns: 100 });
        assert_eq!(sent(seq.poll(100)), first, "one retry");
        assert_eq!(seq.poll(150), Action::Wait { deadline_ns: 200 });
        assert_eq!(
            seq.poll(200),
            Action::Failed(ConfigError::Timeout {
                step: ConfigStep::GoToConfig
            })
        );
        assert_eq!(
            seq.poll(300),
            Action::Failed(ConfigError::Timeout {
                step: ConfigStep::GoToConfig
            })
        );
    }

    #[test]
    fn a_retry_answered_succeeds_and_the_late_duplicate_ack_is_ignored() {
        let mut seq = ConfigSequence::new(config(), 100);
        sent(seq.poll(0));
        sent(seq.poll(100));
        reply(&mut seq, &frame_of(mid::GO_TO_CONFIG_ACK, &[]));
        assert_eq!(sent(seq.poll(110)), frame_of(mid::REQ_DID, &[]));
        reply(&mut seq, &frame_of(mid::GO_TO_CONFIG_ACK, &[]));
        assert_eq!(seq.poll(120), Action::Wait { deadline_ns: 210 });
        assert_eq!(seq.step(), ConfigStep::ReqDid);
    }

    #[test]
    fn device_error_and_unexpected_replies_fail_with_their_step() {
        let mut seq = ConfigSequence::new(config(), 100);
        sent(seq.poll(0));
        reply(&mut seq, &frame_of(mid::GO_TO_CONFIG_ACK, &[]));
        sent(seq.poll(1));
        reply(&mut seq, &frame_of(mid::DEVICE_ID, &[1, 2, 3, 4]));
        sent(seq.poll(2));
        reply(
            &mut seq,
            &frame_of(mid::ERROR, &[error_code::INVALID_PERIOD]),
        );
        assert_eq!(
            seq.poll(3),
            Action::Failed(ConfigError::DeviceError {
                step: ConfigStep::SetOutputConfiguration,
                code: 0x03
            })
        );

        let mut seq = ConfigSequence::new(config(), 100);
        sent(seq.poll(0));
        reply(&mut seq, &frame_of(0x55, &[]));
        assert_eq!(
            seq.poll(1),
            Action::Failed(ConfigError::UnexpectedReply {
                step: ConfigStep::GoToConfig,
                mid: 0x55
            })
        );

        let mut seq = ConfigSequence::new(config(), 100);
        sent(seq.poll(0));
        reply(&mut seq, &frame_of(mid::GO_TO_CONFIG_ACK, &[]));
        sent(seq.poll(1));
        reply(&mut seq, &frame_of(mid::DEVICE_ID, &[1, 2, 3]));
        assert_eq!(
            seq.poll(2),
            Action::Failed(ConfigError::UnexpectedReply {
                step: ConfigStep::ReqDid,
                mid: mid::DEVICE_ID
            })
        );
    }

    #[test]
    fn an_ack_echoing_another_configuration_fails() {
        let mut seq = ConfigSequence::new(config(), 100);
        sent(seq.poll(0));
        reply(&mut seq, &frame_of(mid::GO_TO_CONFIG_ACK, &[]));
        sent(seq.poll(1));
        reply(&mut seq, &frame_of(mid::DEVICE_ID, &[1, 2, 3, 4]));
        sent(seq.poll(2));
        reply(
            &mut seq,
            &frame_of(mid::SET_OUTPUT_CONFIGURATION_ACK, &[0x10, 0x20, 0xFF, 0xFF]),
        );
        assert_eq!(
            seq.poll(3),
            Action::Failed(ConfigError::OutputConfigMismatch)
        );
    }

    #[test]
    fn device_side_builders_write_the_expected_frames() {
        let mut out = [0u8; 16];
        let n = ack_frame(mid::GO_TO_CONFIG, &[], &mut out).unwrap();
        assert_eq!(&out[..n], &[0xFA, 0xFF, 0x31, 0x00, 0xD0]);
        let n = error_frame(0x04, &mut out).unwrap();
        assert_eq!(&out[..n], &frame_of(mid::ERROR, &[0x04])[..]);
        let n = device_id_frame(0x0370_03F8, &mut out).unwrap();
        assert_eq!(parse_device_id(&out[4..n - 1]), Some(0x0370_03F8));
        assert_eq!(parse_device_id(&[1, 2, 3]), None);
    }
}
