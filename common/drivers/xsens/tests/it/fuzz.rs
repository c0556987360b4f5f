//! Fuzz: over a million random and mutated inputs through [`FrameDecoder`] and
//! [`parse_mtdata2`]. Nothing may panic; every frame handed out must have a valid
//! checksum and consistent length; every byte must be accounted for; an intact frame
//! after a partial-frame discard must always be found.

use kestrel_xsens::frame::{checksum_ok, DecoderStats, FrameDecoder, MAX_PAYLOAD_LEN};
use kestrel_xsens::mtdata2::parse_mtdata2;
use serde_json::Value;

/// xorshift64*: small, seeded, reproducible.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn byte(&mut self) -> u8 {
        self.next() as u8
    }
}

fn golden_frames() -> Vec<Vec<u8>> {
    let g: Value = serde_json::from_str(include_str!("../data/mti300_golden_frames.json")).unwrap();
    ["mtdata2", "commands"]
        .iter()
        .flat_map(|k| g[*k].as_array().unwrap().clone())
        .map(|f| {
            f["frame_hex"]
                .as_str()
                .unwrap()
                .split_whitespace()
                .map(|b| u8::from_str_radix(b, 16).unwrap())
                .collect()
        })
        .collect()
}

/// Feeds `input` in random pieces; checks every frame; returns the frames' bytes.
fn feed(dec: &mut FrameDecoder, rng: &mut Rng, input: &[u8], frames: &mut Vec<Vec<u8>>) {
    let mut rest = input;
    while !rest.is_empty() {
        let take = 1 + rng.below(rest.len().min(64));
        let (piece, tail) = rest.split_at(take);
        rest = tail;
        dec.push(piece, |f| {
            assert!(
                checksum_ok(f.bytes),
                "emitted frame with a bad checksum: {:02X?}",
                f.bytes
            );
            assert_eq!((f.bytes[0], f.bytes[1], f.bid), (0xFA, 0xFF, 0xFF));
            assert_eq!(f.bytes[2], f.mid);
            let header = if f.bytes[3] == 0xFF { 6 } else { 4 };
            assert!(f.payload.len() <= MAX_PAYLOAD_LEN);
            assert_eq!(f.bytes.len(), header + f.payload.len() + 1);
            assert_eq!(&f.bytes[header..f.bytes.len() - 1], f.payload);
            if f.mid == 0x36 {
                let _ = parse_mtdata2(f.payload);
            }
            frames.push(f.bytes.to_vec());
        });
    }
}

fn assert_accounted(dec: &FrameDecoder, before: &DecoderStats) {
    let s = dec.stats();
    assert_eq!(
        s.bytes_in,
        s.frame_bytes + s.garbage_bytes + dec.buffered() as u64,
        "{s:?}"
    );
    // Counters never go back.
    assert!(s.frames >= before.frames && s.bad_checksum >= before.bad_checksum);
    assert!(s.truncated >= before.truncated && s.oversize >= before.oversize);
}

fn mutate(rng: &mut Rng, golden: &[Vec<u8>]) -> Vec<u8> {
    let base = &golden[rng.below(golden.len())];
    let mut m = base.clone();
    match rng.below(8) {
        0 => {
            for _ in 0..1 + rng.below(4) {
                let i = rng.below(m.len());
                m[i] ^= 1 << rng.below(8);
            }
        }
        1 => m.truncate(rng.below(m.len())),
        2 => {
            let at = rng.below(m.len() + 1);
            let extra: Vec<u8> = (0..1 + rng.below(16)).map(|_| rng.byte()).collect();
            m.splice(at..at, extra);
        }
        3 => {
            m[3] = rng.byte();
            if m[3] == 0xFF || rng.below(4) == 0 {
                m[3] = 0xFF;
                let ext = (rng.below(3 * MAX_PAYLOAD_LEN) as u16).to_be_bytes();
                m.splice(4..4, ext);
            }
        }
        4 => {
            // Preamble and bus id bytes dropped into the frame.
            for _ in 0..1 + rng.below(3) {
                let i = rng.below(m.len());
                m[i] = if rng.below(2) == 0 { 0xFA } else { 0xFF };
            }
        }
        5 => {
            // Two frames, the first cut short.
            let other = &golden[rng.below(golden.len())];
            m.truncate(rng.below(m.len()));
            m.extend_from_slice(other);
        }
        6 => {
            let i = rng.below(m.len());
            m.remove(i);
        }
        _ => m = (0..rng.below(96)).map(|_| rng.byte()).collect(),
    }
    m
}

#[test]
fn a_million_mutated_and_random_inputs_break_no_invariant() {
    const INPUTS: usize = 1_000_000;
    let golden = golden_frames();
    let mut rng = Rng(0x5EED_0FC0_FFEE);
    let mut dec = FrameDecoder::new();
    let mut frames = Vec::new();
    let mut intact_found = 0;
    let mut parse_ok = 0usize;
    for i in 0..INPUTS {
        let before = dec.stats();
        frames.clear();
        if i % 16 == 0 {
            // An intact golden frame after dropping whatever partial frame is pending
            // must come out exactly, whatever came before.
            dec.discard_partial();
            let g = &golden[rng.below(golden.len())];
            feed(&mut dec, &mut rng, g, &mut frames);
            assert_eq!(
                frames,
                vec![g.clone()],
                "input {i}: intact frame not found alone"
            );
            intact_found += 1;
        } else {
            let m = mutate(&mut rng, &golden);
            feed(&mut dec, &mut rng, &m, &mut frames);
            // The mutated bytes straight into the MTData2 parser as well.
            let payload_start = 4.min(m.len());
            if parse_mtdata2(&m[payload_start..]).is_ok() {
                parse_ok += 1;
            }
        }
        assert_accounted(&dec, &before);
    }
    let s = dec.stats();
    println!("{INPUTS} inputs: {s:?}, {intact_found} intact, {parse_ok} payloads parsed");
    assert_eq!(intact_found, INPUTS / 16);
    // The mix exercises every resync path.
    assert!(
        s.bad_checksum > 10_000 && s.truncated > 10_000 && s.oversize > 1_000,
        "{s:?}"
    );
    assert!(
        s.frames > intact_found as u64,
        "mutations that leave a frame intact are decoded too"
    );
}

#[test]
fn the_emulator_and_the_config_sequence_survive_random_frames() {
    use kestrel_xsens::command::{mid, Action, ConfigSequence, OutputConfig};
    use kestrel_xsens::device::{EmulatedMti, TruthSample};
    use kestrel_xsens::frame::encode_frame;

    const INPUTS: usize = 100_000;
    let mut rng = Rng(42);
    let mut dev = EmulatedMti::new(7);
    let mut config = OutputConfig::new();
    config.push(0x2010, 100).unwrap();
    let mut seq = ConfigSequence::new(config, 1_000);
    let mids = [
        mid::GO_TO_CONFIG,
        mid::REQ_DID,
        mid::SET_OUTPUT_CONFIGURATION,
        mid::GO_TO_MEASUREMENT,
        0x31,
        0x42,
    ];
    let mut buf = [0u8; 64];
    let mut checker = FrameDecoder::new();
    for i in 0..INPUTS {
        // A frame with a plausible or random MID and a random payload.
        let m = if rng.below(2) == 0 {
            mids[rng.below(mids.len())]
        } else {
            rng.byte()
        };
        let payload: Vec<u8> = (0..rng.below(40)).map(|_| rng.byte()).collect();
        let n = encode_frame(m, &payload, &mut buf).unwrap();
        dev.receive(&buf[..n]);
        dev.tick(&TruthSample::default());
        while let Some(w) = dev.pop_write() {
            let mut got = 0;
            checker.push(&w, |f| {
                assert!(checksum_ok(f.bytes));
                got += 1;
            });
            assert_eq!(got, 1, "each write of the emulator is one whole frame");
        }
        let mut dec = FrameDecoder::new();
        dec.push(&buf[..n], |f| seq.on_frame(f));
        if let Action::Failed(_) | Action::Done { .. } = seq.poll(i as u64) {
            seq = ConfigSequence::new(config, 1_000);
        }
    }
    assert_eq!(checker.stats().garbage_bytes, 0);
}
