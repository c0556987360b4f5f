//! The golden MTi-300 frames (tests/data/mti300_golden_frames.json): every MTData2 frame
//! decodes to the values MT Manager published, every config command frame in the file
//! is what our builders write, and the emulator reproduces the frames.

use kestrel_xsens::command::{
    ack_frame, go_to_config_frame, go_to_measurement_frame, mid, parse_device_id,
    set_output_configuration_frame, Action, ConfigSequence, OutputConfig, OutputEntry,
    RATE_EVERY_MESSAGE,
};
use kestrel_xsens::device::{EmulatedMti, TruthSample};
use kestrel_xsens::frame::{encode_frame, FrameDecoder};
use kestrel_xsens::mtdata2::{data_id, parse_mtdata2, CoordinateFrame, MtData2};
use serde_json::Value;

fn golden() -> Value {
    serde_json::from_str(include_str!("../data/mti300_golden_frames.json"))
        .expect("golden file is JSON")
}

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).expect("hex byte"))
        .collect()
}

fn entries<'a>(g: &'a Value, key: &str) -> &'a Vec<Value> {
    g[key]
        .as_array()
        .unwrap_or_else(|| panic!("golden file has a {key} array"))
}

/// The single frame in `bytes`.
fn decode_one(bytes: &[u8]) -> (u8, Vec<u8>) {
    let mut dec = FrameDecoder::new();
    let mut got = Vec::new();
    dec.push(bytes, |f| got.push((f.mid, f.payload.to_vec())));
    assert_eq!(got.len(), 1, "one frame in {bytes:02X?}");
    assert_eq!(dec.stats().garbage_bytes, 0);
    got.pop().unwrap()
}

/// The (data id, packet bytes) of each packet of an MTData2 payload, walked
/// independently of the parser under test.
fn packets(payload: &[u8]) -> Vec<(u16, Vec<u8>)> {
    let mut out = Vec::new();
    let mut pos = 0;
    while pos < payload.len() {
        let id = u16::from_be_bytes([payload[pos], payload[pos + 1]]);
        let end = pos + 3 + payload[pos + 2] as usize;
        out.push((id, payload[pos..end].to_vec()));
        pos = end;
    }
    assert_eq!(pos, payload.len());
    out
}

fn floats<const N: usize>(v: &Value) -> [f64; N] {
    let a = v.as_array().expect("array");
    assert_eq!(a.len(), N);
    std::array::from_fn(|i| a[i].as_f64().expect("number"))
}

fn assert_floats<const N: usize>(name: &str, got: Option<[f32; N]>, want: &Value) {
    let got = got.unwrap_or_else(|| panic!("{name} missing"));
    let want = floats::<N>(want);
    for i in 0..N {
        assert!(
            (f64::from(got[i]) - want[i]).abs() < 1e-6,
            "{name}[{i}]: got {}, want {}",
            got[i],
            want[i]
        );
    }
}

fn status_word(v: &Value) -> u32 {
    let s = v.as_str().expect("status word as hex string");
    u32::from_str_radix(s.trim_start_matches("0x"), 16).expect("hex")
}

#[test]
fn every_golden_mtdata2_frame_decodes_to_the_published_values() {
    let g = golden();
    assert!(g["about"].as_str().unwrap().contains("MTi-300"));
    let frames = entries(&g, "mtdata2");
    assert_eq!(frames.len(), 6);
    for f in frames {
        let name = f["name"].as_str().unwrap();
        let bytes = hex(f["frame_hex"].as_str().unwrap());
        let (m, payload) = decode_one(&bytes);
        assert_eq!(m, mid::MT_DATA2, "{name}");
        assert_eq!(
            payload.len() as u64,
            f["payload_len"].as_u64().unwrap(),
            "{name}"
        );
        let d = parse_mtdata2(&payload).unwrap_or_else(|e| panic!("{name}: {e:?}"));

        let decoded = f["decoded"].as_object().unwrap();
        for key in decoded.keys() {
            assert!(
                [
                    "PacketCounter",
                    "SampleTimeFine",
                    "Quaternion",
                    "Acceleration",
                    "RateOfTurn",
                    "StatusWord",
                    "Temperature"
                ]
                .contains(&key.as_str()),
                "{name}: value {key} not checked by this test"
            );
        }
        assert_eq!(
            d.packet_counter.map(u64::from),
            decoded["PacketCounter"].as_u64(),
            "{name}"
        );
        assert_eq!(
            d.sample_time_fine.map(u64::from),
            decoded["SampleTimeFine"].as_u64(),
            "{name}"
        );
        assert_eq!(
            d.status_word,
            Some(status_word(&decoded["StatusWord"])),
            "{name}"
        );
        assert_floats(
            &format!("{name} Quaternion"),
            d.quaternion,
            &decoded["Quaternion"],
        );
        assert_eq!(
            d.orientation_frame,
            Some(CoordinateFrame::Enu),
            "{name}: ENU as configured"
        );
        match decoded.get("Acceleration") {
            Some(v) => assert_floats(&format!("{name} Acceleration"), d.acceleration_m_s2, v),
            None => assert_eq!(d.acceleration_m_s2, None, "{name}"),
        }
        match decoded.get("RateOfTurn") {
            Some(v) => assert_floats(&format!("{name} RateOfTurn"), d.rate_of_turn_rad_s, v),
            None => assert_eq!(d.rate_of_turn_rad_s, None, "{name}"),
        }
        match decoded.get("Temperature") {
            Some(v) => assert_eq!(d.temperature_c.map(f64::from), v.as_f64(), "{name}"),
            None => assert_eq!(d.temperature_c, None, "{name}"),
        }
        assert_eq!(d.euler_deg, None, "{name}");
        // Everything else (DeltaV, FreeAcc, DeltaQ, Mag, Baro) is skipped, nothing rejected.
        let decoded_packets = decoded.len() as u16;
        assert_eq!(
            d.skipped_packets,
            packets(&payload).len() as u16 - decoded_packets,
            "{name}"
        );
        assert_eq!(d.rejected_packets, 0, "{name}");
    }
}

#[test]
fn the_golden_frames_as_one_stream_decode_in_any_split() {
    let g = golden();
    let stream: Vec<u8> = entries(&g, "mtdata2")
        .iter()
        .flat_map(|f| hex(f["frame_hex"].as_str().unwrap()))
        .collect();
    for chunk in 1..=9 {
        let mut dec = FrameDecoder::new();
        let mut counters = Vec::new();
        for piece in stream.chunks(chunk) {
            dec.push(piece, |f| {
                counters.push(parse_mtdata2(f.payload).unwrap().packet_counter.unwrap())
            });
        }
        assert_eq!(
            counters,
            vec![42581, 42577, 36240, 37261, 64389, 18050],
            "chunk {chunk}"
        );
        let s = dec.stats();
        assert_eq!(
            (s.frames, s.frame_bytes, s.garbage_bytes),
            (6, stream.len() as u64, 0)
        );
    }
}

fn golden_output_config() -> OutputConfig {
    let e = |data_id, rate_hz| OutputEntry { data_id, rate_hz };
    OutputConfig::from_entries(&[
        e(0x1020, RATE_EVERY_MESSAGE),
        e(0x1060, RATE_EVERY_MESSAGE),
        e(0x2010, 400),
        e(0x4020, 400),
        e(0x4010, 400),
        e(0x4030, 400),
        e(0x8020, 400),
        e(0x8030, 400),
        e(0xC020, 100),
        e(0x0810, 10),
        e(0x3010, 50),
        e(0xE020, RATE_EVERY_MESSAGE),
    ])
    .unwrap()
}

#[test]
fn every_golden_command_frame_is_what_our_builders_write() {
    let g = golden();
    let commands = entries(&g, "commands");
    let mut out = [0u8; 256];
    let mut checked = 0;
    for c in commands {
        let name = c["name"].as_str().unwrap();
        let bytes = hex(c["frame_hex"].as_str().unwrap());
        let (m, payload) = decode_one(&bytes);
        let n = match name.split(' ').next().unwrap() {
            "GoToConfig" => go_to_config_frame(&mut out),
            "GoToConfigAck" => ack_frame(mid::GO_TO_CONFIG, &[], &mut out),
            "GoToMeasurement" => go_to_measurement_frame(&mut out),
            "InitMTResults" => {
                assert_eq!(m, mid::INIT_MT_RESULTS);
                assert_eq!(parse_device_id(&payload), Some(0x0370_03F8));
                encode_frame(
                    mid::INIT_MT_RESULTS,
                    &0x0370_03F8u32.to_be_bytes(),
                    &mut out,
                )
            }
            "SetOutputConfiguration" => {
                assert_eq!(m, mid::SET_OUTPUT_CONFIGURATION);
                let parsed = OutputConfig::parse_payload(&payload).unwrap();
                assert_eq!(
                    parsed,
                    golden_output_config(),
                    "the 12 outputs the name lists"
                );
                set_output_configuration_frame(&golden_output_config(), &mut out)
            }
            other => panic!("golden command {other:?} has no check"),
        }
        .unwrap();
        assert_eq!(&out[..n], &bytes[..], "{name}");
        checked += 1;
    }
    assert_eq!(checked, commands.len());
    assert_eq!(checked, 5);
}

#[test]
fn the_config_sequence_sends_the_golden_command_frames() {
    let g = golden();
    let golden_of = |prefix: &str| {
        // The name up to its first space: "GoToConfig" is not "GoToConfigAck".
        let c = entries(&g, "commands")
            .iter()
            .find(|c| c["name"].as_str().unwrap().split(' ').next() == Some(prefix));
        let c = c.unwrap_or_else(|| panic!("golden command {prefix}"));
        hex(c["frame_hex"].as_str().unwrap())
    };
    let mut seq = ConfigSequence::new(golden_output_config(), 1_000_000);
    let reply = |seq: &mut ConfigSequence, m: u8, payload: &[u8]| {
        let mut buf = [0u8; 64];
        let n = encode_frame(m, payload, &mut buf).unwrap();
        let mut dec = FrameDecoder::new();
        let mut input = &buf[..n];
        seq.on_frame(dec.decode(&mut input).unwrap());
    };
    let sent = |a: Action<'_>| match a {
        Action::Send(b) => b.to_vec(),
        other => panic!("expected Send, got {other:?}"),
    };
    assert_eq!(sent(seq.poll(0)), golden_of("GoToConfig"));
    reply(&mut seq, mid::GO_TO_CONFIG_ACK, &[]);
    sent(seq.poll(1));
    reply(&mut seq, mid::DEVICE_ID, &[0x03, 0x70, 0x03, 0xF8]);
    let set = sent(seq.poll(2));
    assert_eq!(set, golden_of("SetOutputConfiguration"));
    reply(
        &mut seq,
        mid::SET_OUTPUT_CONFIGURATION_ACK,
        &set[4..set.len() - 1],
    );
    assert_eq!(sent(seq.poll(3)), golden_of("GoToMeasurement"));
    reply(&mut seq, mid::GO_TO_MEASUREMENT_ACK, &[]);
    assert_eq!(
        seq.poll(4),
        Action::Done {
            device_id: 0x0370_03F8
        }
    );
}

/// Output ids of a golden frame that the emulator produces, in frame order, with the
/// rate that makes each due on the first tick.
fn emulatable_config(payload: &[u8]) -> OutputConfig {
    let mut c = OutputConfig::new();
    for (id, _) in packets(payload) {
        let rate = match id {
            data_id::PACKET_COUNTER | data_id::SAMPLE_TIME_FINE | data_id::STATUS_WORD => {
                RATE_EVERY_MESSAGE
            }
            data_id::QUATERNION
            | data_id::ACCELERATION
            | data_id::RATE_OF_TURN
            | data_id::TEMPERATURE => 400,
            _ => continue,
        };
        c.push(id, rate).unwrap();
    }
    c
}

#[test]
fn the_emulator_reproduces_each_golden_frame() {
    let g = golden();
    let mut identical = Vec::new();
    for f in entries(&g, "mtdata2") {
        let name = f["name"].as_str().unwrap();
        let golden_bytes = hex(f["frame_hex"].as_str().unwrap());
        let (_, payload) = decode_one(&golden_bytes);
        let want = parse_mtdata2(&payload).unwrap();

        let mut dev = EmulatedMti::new(0x0370_03F8);
        dev.set_packet_counter(want.packet_counter.unwrap());
        dev.set_sample_time_fine(want.sample_time_fine.unwrap());
        dev.start_measuring(emulatable_config(&payload)).unwrap();
        let truth = TruthSample {
            quaternion: want.quaternion.unwrap(),
            frame: CoordinateFrame::Enu,
            rate_of_turn_rad_s: want.rate_of_turn_rad_s.unwrap_or_default(),
            acceleration_m_s2: want.acceleration_m_s2.unwrap_or_default(),
            temperature_c: want.temperature_c.unwrap_or_default(),
            status_word: want.status_word.unwrap(),
        };
        assert!(dev.tick(&truth), "{name}");
        let emitted = dev.pop_write().unwrap();

        // Same values, bit for bit: nothing was converted on the way.
        let (_, emitted_payload) = decode_one(&emitted);
        let got = parse_mtdata2(&emitted_payload).unwrap();
        assert_eq!(
            got,
            MtData2 {
                skipped_packets: 0,
                ..want
            },
            "{name}"
        );

        // Same bytes as the golden frame without the packets the emulator does not make.
        let kept: Vec<u8> = packets(&payload)
            .into_iter()
            .filter(|(id, _)| {
                emulatable_config(&payload)
                    .entries()
                    .iter()
                    .any(|e| e.data_id == *id)
            })
            .flat_map(|(_, p)| p)
            .collect();
        let mut expected = [0u8; 300];
        let n = encode_frame(mid::MT_DATA2, &kept, &mut expected).unwrap();
        assert_eq!(emitted, &expected[..n], "{name}");
        if emitted == golden_bytes {
            identical.push(name.to_owned());
        }
    }
    // The one golden frame with only emulated fields comes out byte-identical.
    assert_eq!(identical, vec!["mti300_minimal_quaternion".to_owned()]);
}
