//! MTData2 (MID 0x36) payloads: [`parse_mtdata2`] into the fixed-size [`MtData2`], and
//! [`encode_mtdata2`] / [`encode_mtdata2_ids`] for the emulated device.
//!
//! A payload is a sequence of packets `data_id: u16 BE, size: u8, data[size]`. The low
//! nibble of the data id is its format: bits 0-1 the precision (00 float32, 01 fixed
//! 12.20, 10 fixed 16.32, 11 float64), bits 2-3 the coordinate system of orientation
//! outputs (00 ENU, 01 NED, 10 NWU). All values are big-endian.
//!
//! Parsing is allocation-free: the result is a `Copy` struct of `Option`s and the
//! errors are `Copy` enums.

use crate::frame::EncodeError;

/// Data identifiers of the packets this driver decodes, with format bits 0 (float32,
/// ENU).
pub mod data_id {
    /// Temperature, °C (1 component).
    pub const TEMPERATURE: u16 = 0x0810;
    /// Output packet counter, u16, wraps.
    pub const PACKET_COUNTER: u16 = 0x1020;
    /// Sample time, u32 ticks of 10 kHz.
    pub const SAMPLE_TIME_FINE: u16 = 0x1060;
    /// Orientation quaternion q0 (real), q1, q2, q3: sensor frame to local frame.
    pub const QUATERNION: u16 = 0x2010;
    /// Orientation as ZYX Euler angles roll, pitch, yaw in degrees.
    pub const EULER_ANGLES: u16 = 0x2030;
    /// Calibrated acceleration in the sensor frame, m/s².
    pub const ACCELERATION: u16 = 0x4020;
    /// Calibrated rate of turn in the sensor frame, rad/s.
    pub const RATE_OF_TURN: u16 = 0x8020;
    /// Status word, u32 bit field.
    pub const STATUS_WORD: u16 = 0xE020;
}

/// Mask leaving group and type of a data id (drops the format nibble).
pub const TYPE_MASK: u16 = 0xFFF0;
/// SampleTimeFine tick rate.
pub const SAMPLE_TIME_FINE_HZ: u32 = 10_000;

/// SampleTimeFine ticks to nanoseconds (100 µs a tick).
pub const fn sample_time_fine_to_ns(ticks: u32) -> u64 {
    ticks as u64 * (1_000_000_000 / SAMPLE_TIME_FINE_HZ as u64)
}

/// Numeric format of a packet's components (data id bits 0-1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// IEEE 754 single, 4 bytes.
    Float32,
    /// Signed fixed point 12.20, 4 bytes.
    Fp1220,
    /// Fixed point 16.32, 6 bytes (not decoded by this driver: never configured).
    Fp1632,
    /// IEEE 754 double, 8 bytes.
    Float64,
}

impl Precision {
    /// The precision a data id selects.
    pub const fn of(data_id: u16) -> Self {
        match data_id & 0x3 {
            0 => Precision::Float32,
            1 => Precision::Fp1220,
            2 => Precision::Fp1632,
            _ => Precision::Float64,
        }
    }

    /// Bytes per component on the wire.
    pub const fn component_size(self) -> usize {
        match self {
            Precision::Float32 | Precision::Fp1220 => 4,
            Precision::Fp1632 => 6,
            Precision::Float64 => 8,
        }
    }
}

/// Local (earth-fixed) frame an orientation output refers to (data id bits 2-3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum CoordinateFrame {
    /// East-North-Up: the MTi's default.
    #[default]
    Enu,
    /// North-East-Down.
    Ned,
    /// North-West-Up.
    Nwu,
}

impl CoordinateFrame {
    /// The frame a data id selects; `None` for the reserved value 0b11.
    pub const fn of(data_id: u16) -> Option<Self> {
        match data_id & 0xC {
            0x0 => Some(CoordinateFrame::Enu),
            0x4 => Some(CoordinateFrame::Ned),
            0x8 => Some(CoordinateFrame::Nwu),
            _ => None,
        }
    }

    /// The data id bits selecting this frame.
    pub const fn id_bits(self) -> u16 {
        match self {
            CoordinateFrame::Enu => 0x0,
            CoordinateFrame::Ned => 0x4,
            CoordinateFrame::Nwu => 0x8,
        }
    }
}

/// The fields of one MTData2 message this driver uses; absent fields are `None`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MtData2 {
    /// PacketCounter (0x1020).
    pub packet_counter: Option<u16>,
    /// SampleTimeFine (0x1060), 10 kHz ticks.
    pub sample_time_fine: Option<u32>,
    /// Quaternion (0x201y) q0..q3, sensor frame to `orientation_frame`.
    pub quaternion: Option<[f32; 4]>,
    /// EulerAngles (0x203y) roll, pitch, yaw in degrees, relative to `orientation_frame`.
    pub euler_deg: Option<[f32; 3]>,
    /// Local frame of `quaternion` / `euler_deg`, from their data id.
    pub orientation_frame: Option<CoordinateFrame>,
    /// RateOfTurn (0x802y) in the sensor frame, rad/s.
    pub rate_of_turn_rad_s: Option<[f32; 3]>,
    /// Acceleration (0x402y) in the sensor frame, m/s².
    pub acceleration_m_s2: Option<[f32; 3]>,
    /// Temperature (0x081y), °C.
    pub temperature_c: Option<f32>,
    /// StatusWord (0xE020).
    pub status_word: Option<u32>,
    /// Packets with a data id this driver does not decode, skipped by their size.
    pub skipped_packets: u16,
    /// Packets of a known type not decoded: size not the one the format implies, the
    /// fixed 16.32 format, or reserved coordinate bits.
    pub rejected_packets: u16,
}

/// Why an MTData2 payload could not be parsed at all.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParseError {
    /// The packet header at `offset` or its data runs past the payload end.
    Truncated {
        /// Payload offset of the packet header.
        offset: usize,
    },
    /// A field appears twice: the message is ambiguous.
    DuplicateField {
        /// Data id of the second occurrence.
        data_id: u16,
    },
    /// Quaternion and Euler angles refer to different local frames.
    ConflictingOrientationFrames,
}

/// Decodes `N` components of `precision`; `None` if `data` is not exactly that long or
/// the precision is not decoded.
fn read_components<const N: usize>(data: &[u8], precision: Precision) -> Option<[f32; N]> {
    let size = precision.component_size();
    if data.len() != N * size || precision == Precision::Fp1632 {
        return None;
    }
    let mut out = [0f32; N];
    for (value, bytes) in out.iter_mut().zip(data.chunks_exact(size)) {
        *value = match precision {
            Precision::Float32 => f32::from_be_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]),
            Precision::Fp1220 => {
                let raw = i32::from_be_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]);
                (raw as f64 / (1u32 << 20) as f64) as f32
            }
            Precision::Float64 => {
                let mut b = [0u8; 8];
                b.copy_from_slice(bytes);
                f64::from_be_bytes(b) as f32
            }
            Precision::Fp1632 => return None,
        };
    }
    Some(out)
}

/// Stores `value` in `slot`, refusing a second occurrence.
fn set_once<T>(slot: &mut Option<T>, value: T, data_id: u16) -> Result<(), ParseError> {
    if slot.is_some() {
        return Err(ParseError::DuplicateField { data_id });
    }
    *slot = Some(value);
    Ok(())
}

fn set_orientation_frame(out: &mut MtData2, frame: CoordinateFrame) -> Result<(), ParseError> {
    match out.orientation_frame {
        Some(existing) if existing != frame => Err(ParseError::ConflictingOrientationFrames),
        _ => {
            out.orientation_frame = Some(frame);
            Ok(())
        }
    }
}

/// Parses an MTData2 payload. Unknown packets are skipped by their size and counted,
/// known ones of the wrong size are rejected and counted; only a structural problem
/// (a packet running past the end, a duplicate field) fails the whole message.
pub fn parse_mtdata2(payload: &[u8]) -> Result<MtData2, ParseError> {
    let mut out = MtData2::default();
    let mut pos = 0;
    while pos < payload.len() {
        if payload.len() - pos < 3 {
            return Err(ParseError::Truncated { offset: pos });
        }
        let id = u16::from_be_bytes([payload[pos], payload[pos + 1]]);
        let size = payload[pos + 2] as usize;
        let data_start = pos + 3;
        if payload.len() - data_start < size {
            return Err(ParseError::Truncated { offset: pos });
        }
        let data = &payload[data_start..data_start + size];
        pos = data_start + size;

        decode_packet(&mut out, id, data)?;
    }
    Ok(out)
}

/// Decodes one packet into `out`. An unknown id is counted as skipped and a known one
/// of the wrong size as rejected; a duplicate field or a conflicting frame fails.
fn decode_packet(out: &mut MtData2, id: u16, data: &[u8]) -> Result<(), ParseError> {
    let precision = Precision::of(id);
    let decoded = match id & TYPE_MASK {
        // Integer fields have no format bits; any other nibble is unknown to us.
        data_id::PACKET_COUNTER if id == data_id::PACKET_COUNTER => match data {
            [a, b] => Some(set_once(
                &mut out.packet_counter,
                u16::from_be_bytes([*a, *b]),
                id,
            )),
            _ => None,
        },
        data_id::SAMPLE_TIME_FINE if id == data_id::SAMPLE_TIME_FINE => match data {
            [a, b, c, d] => Some(set_once(
                &mut out.sample_time_fine,
                u32::from_be_bytes([*a, *b, *c, *d]),
                id,
            )),
            _ => None,
        },
        data_id::STATUS_WORD if id == data_id::STATUS_WORD => match data {
            [a, b, c, d] => Some(set_once(
                &mut out.status_word,
                u32::from_be_bytes([*a, *b, *c, *d]),
                id,
            )),
            _ => None,
        },
        data_id::QUATERNION => match (
            read_components::<4>(data, precision),
            CoordinateFrame::of(id),
        ) {
            (Some(q), Some(frame)) => Some(
                set_once(&mut out.quaternion, q, id)
                    .and_then(|()| set_orientation_frame(out, frame)),
            ),
            _ => None,
        },
        data_id::EULER_ANGLES => match (
            read_components::<3>(data, precision),
            CoordinateFrame::of(id),
        ) {
            (Some(e), Some(frame)) => Some(
                set_once(&mut out.euler_deg, e, id)
                    .and_then(|()| set_orientation_frame(out, frame)),
            ),
            _ => None,
        },
        // Sensor-frame vectors: the coordinate bits do not apply to them.
        data_id::ACCELERATION => read_components::<3>(data, precision)
            .map(|a| set_once(&mut out.acceleration_m_s2, a, id)),
        data_id::RATE_OF_TURN => read_components::<3>(data, precision)
            .map(|w| set_once(&mut out.rate_of_turn_rad_s, w, id)),
        data_id::TEMPERATURE => read_components::<1>(data, precision)
            .map(|[t]| set_once(&mut out.temperature_c, t, id)),
        _ => {
            out.skipped_packets = out.skipped_packets.saturating_add(1);
            return Ok(());
        }
    };
    match decoded {
        Some(result) => result,
        None => {
            out.rejected_packets = out.rejected_packets.saturating_add(1);
            Ok(())
        }
    }
}

/// The data ids [`encode_mtdata2`] writes for `data`, in that order: the fields present,
/// orientation ids carrying `orientation_frame` (ENU if unset). Returns the filled part
/// of `ids`.
pub fn present_data_ids<'a>(data: &MtData2, ids: &'a mut [u16; 8]) -> &'a [u16] {
    let frame_bits = data.orientation_frame.unwrap_or_default().id_bits();
    let candidates = [
        (data.packet_counter.is_some(), data_id::PACKET_COUNTER),
        (data.sample_time_fine.is_some(), data_id::SAMPLE_TIME_FINE),
        (data.quaternion.is_some(), data_id::QUATERNION | frame_bits),
        (data.euler_deg.is_some(), data_id::EULER_ANGLES | frame_bits),
        (data.acceleration_m_s2.is_some(), data_id::ACCELERATION),
        (data.rate_of_turn_rad_s.is_some(), data_id::RATE_OF_TURN),
        (data.temperature_c.is_some(), data_id::TEMPERATURE),
        (data.status_word.is_some(), data_id::STATUS_WORD),
    ];
    let mut n = 0;
    for (present, id) in candidates {
        if present {
            ids[n] = id;
            n += 1;
        }
    }
    &ids[..n]
}

/// Encodes the fields present in `data` as an MTData2 payload, in the order of
/// [`present_data_ids`], float32. Returns the payload length.
pub fn encode_mtdata2(data: &MtData2, out: &mut [u8]) -> Result<usize, EncodeError> {
    let mut ids = [0u16; 8];
    let ids = present_data_ids(data, &mut ids);
    encode_mtdata2_ids(data, ids, out)
}

/// Encodes the packets `data_ids` asks for, in that order (a device writes them in the
/// order of its output configuration). Float fields must be float32 (bits 0-1 zero);
/// the coordinate bits are written as given, the values are `data`'s as they are.
pub fn encode_mtdata2_ids(
    data: &MtData2,
    data_ids: &[u16],
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let mut pos = 0;
    for &id in data_ids {
        let mut value = [0u8; 16];
        let missing = EncodeError::MissingField { data_id: id };
        let float_only = |id: u16| {
            if Precision::of(id) == Precision::Float32 {
                Ok(())
            } else {
                Err(EncodeError::UnsupportedDataId { data_id: id })
            }
        };
        let len = match id & TYPE_MASK {
            data_id::PACKET_COUNTER if id == data_id::PACKET_COUNTER => {
                value[..2].copy_from_slice(&data.packet_counter.ok_or(missing)?.to_be_bytes());
                2
            }
            data_id::SAMPLE_TIME_FINE if id == data_id::SAMPLE_TIME_FINE => {
                value[..4].copy_from_slice(&data.sample_time_fine.ok_or(missing)?.to_be_bytes());
                4
            }
            data_id::STATUS_WORD if id == data_id::STATUS_WORD => {
                value[..4].copy_from_slice(&data.status_word.ok_or(missing)?.to_be_bytes());
                4
            }
            data_id::QUATERNION if CoordinateFrame::of(id).is_some() => {
                float_only(id)?;
                write_floats(&data.quaternion.ok_or(missing)?, &mut value)
            }
            data_id::EULER_ANGLES if CoordinateFrame::of(id).is_some() => {
                float_only(id)?;
                write_floats(&data.euler_deg.ok_or(missing)?, &mut value)
            }
            data_id::ACCELERATION => {
                float_only(id)?;
                write_floats(&data.acceleration_m_s2.ok_or(missing)?, &mut value)
            }
            data_id::RATE_OF_TURN => {
                float_only(id)?;
                write_floats(&data.rate_of_turn_rad_s.ok_or(missing)?, &mut value)
            }
            data_id::TEMPERATURE => {
                float_only(id)?;
                write_floats(&[data.temperature_c.ok_or(missing)?], &mut value)
            }
            _ => return Err(EncodeError::UnsupportedDataId { data_id: id }),
        };
        let needed = pos + 3 + len;
        if out.len() < needed {
            return Err(EncodeError::BufferTooSmall { needed });
        }
        out[pos..pos + 2].copy_from_slice(&id.to_be_bytes());
        out[pos + 2] = len as u8;
        out[pos + 3..needed].copy_from_slice(&value[..len]);
        pos = needed;
    }
    Ok(pos)
}

fn write_floats(values: &[f32], out: &mut [u8; 16]) -> usize {
    for (chunk, v) in out.chunks_exact_mut(4).zip(values) {
        chunk.copy_from_slice(&v.to_be_bytes());
    }
    values.len() * 4
}

#[cfg(test)]
mod tests {
    use super::*;

    fn packet(id: u16, data: &[u8]) -> Vec<u8> {
        let mut p = id.to_be_bytes().to_vec();
        p.push(data.len() as u8);
        p.extend_from_slice(data);
        p
    }

    fn floats(values: &[f32]) -> Vec<u8> {
        values.iter().flat_map(|v| v.to_be_bytes()).collect()
    }

    #[test]
    fn decodes_each_field_and_the_orientation_frame() {
        let payload = [
            packet(0x1020, &[0x12, 0x34]),
            packet(0x1060, &[0, 1, 0, 2]),
            packet(0x2014, &floats(&[1.0, 0.0, 0.0, 0.0])),
            packet(0x2034, &floats(&[1.0, 2.0, 3.0])),
            packet(0x4020, &floats(&[0.1, 0.2, 9.8])),
            packet(0x8020, &floats(&[-0.5, 0.25, 0.125])),
            packet(0x0810, &floats(&[25.5])),
            packet(0xE020, &[0, 0x40, 0, 3]),
        ]
        .concat();
        let d = parse_mtdata2(&payload).unwrap();
        assert_eq!(d.packet_counter, Some(0x1234));
        assert_eq!(d.sample_time_fine, Some(0x0001_0002));
        assert_eq!(d.quaternion, Some([1.0, 0.0, 0.0, 0.0]));
        assert_eq!(d.euler_deg, Some([1.0, 2.0, 3.0]));
        assert_eq!(d.orientation_frame, Some(CoordinateFrame::Ned));
        assert_eq!(d.acceleration_m_s2, Some([0.1, 0.2, 9.8]));
        assert_eq!(d.rate_of_turn_rad_s, Some([-0.5, 0.25, 0.125]));
        assert_eq!(d.temperature_c, Some(25.5));
        assert_eq!(d.status_word, Some(0x0040_0003));
        assert_eq!((d.skipped_packets, d.rejected_packets), (0, 0));
    }

    #[test]
    fn coordinate_bits_select_enu_ned_nwu() {
        for (id, frame) in [
            (0x2010, CoordinateFrame::Enu),
            (0x2014, CoordinateFrame::Ned),
            (0x2018, CoordinateFrame::Nwu),
        ] {
            let d = parse_mtdata2(&packet(id, &floats(&[1.0, 0.0, 0.0, 0.0]))).unwrap();
            assert_eq!(d.orientation_frame, Some(frame), "id {id:#06x}");
        }
        // Reserved 0b11: the packet is rejected, not guessed.
        let d = parse_mtdata2(&packet(0x201C, &floats(&[1.0, 0.0, 0.0, 0.0]))).unwrap();
        assert_eq!((d.quaternion, d.rejected_packets), (None, 1));
    }

    #[test]
    fn float64_and_fixed_1220_are_decoded_fixed_1632_rejected() {
        let f64s: Vec<u8> = [0.5f64, -1.25, 2.0]
            .iter()
            .flat_map(|v| v.to_be_bytes())
            .collect();
        let d = parse_mtdata2(&packet(0x8023, &f64s)).unwrap();
        assert_eq!(d.rate_of_turn_rad_s, Some([0.5, -1.25, 2.0]));
        let fp: Vec<u8> = [1i32 << 20, -(3 << 19), 1 << 18]
            .iter()
            .flat_map(|v| v.to_be_bytes())
            .collect();
        let d = parse_mtdata2(&packet(0x4021, &fp)).unwrap();
        assert_eq!(d.acceleration_m_s2, Some([1.0, -1.5, 0.25]));
        let d = parse_mtdata2(&packet(0x4022, &[0u8; 18])).unwrap();
        assert_eq!((d.acceleration_m_s2, d.rejected_packets), (None, 1));
    }

    #[test]
    fn unknown_packets_are_skipped_by_size_and_wrong_sizes_rejected() {
        let payload = [
            packet(0xC020, &floats(&[1.0, 2.0, 3.0])), // magnetic field: not decoded
            packet(0x1021, &[0, 0]),                   // counter with format bits: unknown
            packet(0x2010, &floats(&[1.0, 0.0, 0.0])), // quaternion, 12 bytes: wrong size
            packet(0x1020, &[0, 7, 0]),                // counter, 3 bytes: wrong size
            packet(0x1060, &[0, 0, 0, 9]),
        ]
        .concat();
        let d = parse_mtdata2(&payload).unwrap();
        assert_eq!((d.skipped_packets, d.rejected_packets), (2, 2));
        assert_eq!(
            (d.quaternion, d.packet_counter, d.sample_time_fine),
            (None, None, Some(9))
        );
    }

    #[test]
    fn structural_errors_fail_the_message() {
        let ok = packet(0x1020, &[0, 1]);
        assert_eq!(
            parse_mtdata2(&ok[..2]),
            Err(ParseError::Truncated { offset: 0 })
        );
        let cut = [ok.clone(), packet(0x1060, &[0, 0, 0, 1])].concat();
        assert_eq!(
            parse_mtdata2(&cut[..cut.len() - 1]),
            Err(ParseError::Truncated { offset: 5 })
        );
        let twice = [ok.clone(), ok].concat();
        assert_eq!(
            parse_mtdata2(&twice),
            Err(ParseError::DuplicateField { data_id: 0x1020 })
        );
        let mixed = [
            packet(0x2010, &floats(&[1.0, 0.0, 0.0, 0.0])),
            packet(0x2034, &floats(&[0.0; 3])),
        ]
        .concat();
        assert_eq!(
            parse_mtdata2(&mixed),
            Err(ParseError::ConflictingOrientationFrames)
        );
        assert_eq!(parse_mtdata2(&[]), Ok(MtData2::default()));
    }

    #[test]
    fn encode_then_parse_round_trips() {
        let d = MtData2 {
            packet_counter: Some(65535),
            sample_time_fine: Some(123_456),
            quaternion: Some([0.5, -0.5, 0.5, -0.5]),
            euler_deg: Some([10.0, -20.0, 170.0]),
            orientation_frame: Some(CoordinateFrame::Nwu),
            rate_of_turn_rad_s: Some([1.0, 2.0, 3.0]),
            acceleration_m_s2: Some([-9.81, 0.0, 0.5]),
            temperature_c: Some(-4.0),
            status_word: Some(0xDEAD_BEEF),
            ..MtData2::default()
        };
        let mut out = [0u8; 128];
        let n = encode_mtdata2(&d, &mut out).unwrap();
        assert_eq!(n, 3 * 8 + 2 + 4 + 16 + 12 + 12 + 12 + 4 + 4);
        assert_eq!(parse_mtdata2(&out[..n]), Ok(d));
        assert_eq!(
            encode_mtdata2(&d, &mut out[..10]),
            Err(EncodeError::BufferTooSmall { needed: 12 })
        );
    }

    #[test]
    fn encode_by_ids_keeps_the_order_and_refuses_what_it_cannot_write() {
        let d = MtData2 {
            packet_counter: Some(1),
            status_word: Some(2),
            ..MtData2::default()
        };
        let mut out = [0u8; 32];
        let n = encode_mtdata2_ids(&d, &[0xE020, 0x1020], &mut out).unwrap();
        assert_eq!(&out[..n], &[0xE0, 0x20, 4, 0, 0, 0, 2, 0x10, 0x20, 2, 0, 1]);
        assert_eq!(
            encode_mtdata2_ids(&d, &[0x2010], &mut out),
            Err(EncodeError::MissingField { data_id: 0x2010 })
        );
        assert_eq!(
            encode_mtdata2_ids(&d, &[0xC020], &mut out),
            Err(EncodeError::UnsupportedDataId { data_id: 0xC020 })
        );
        let q = MtData2 {
            quaternion: Some([1.0, 0.0, 0.0, 0.0]),
            ..MtData2::default()
        };
        assert_eq!(
            encode_mtdata2_ids(&q, &[0x2013], &mut out),
            Err(EncodeError::UnsupportedDataId { data_id: 0x2013 })
        );
    }

    #[test]
    fn sample_time_fine_ticks_are_100_us() {
        assert_eq!(sample_time_fine_to_ns(0), 0);
        assert_eq!(sample_time_fine_to_ns(25), 2_500_000);
        assert_eq!(sample_time_fine_to_ns(u32::MAX), u32::MAX as u64 * 100_000);
    }
}
