//! XBus framing: [`FrameDecoder`] (bytes in, checked frames out) and [`encode_frame`].
//!
//! A frame is `0xFA, BID, MID, LEN, [LEN_HI, LEN_LO,] payload, checksum`. `LEN == 0xFF`
//! announces the extended form: the payload length follows as two big-endian bytes. The
//! bytes from BID through the checksum sum to 0 mod 256; the preamble is not summed.
//!
//! The decoder is allocation-free: a fixed array inside the struct holds the bytes of
//! at most two maximal frames, frames are handed out as slices of it, and its stats and
//! errors are plain `Copy` values.

/// First byte of every XBus frame; not part of the checksum.
pub const PREAMBLE: u8 = 0xFA;
/// Bus identifier of a directly attached device (the "master" address the MTi uses).
pub const BUS_ID: u8 = 0xFF;
/// `LEN` value announcing a two-byte extended length.
pub const EXTENDED_LEN_MARKER: u8 = 0xFF;
/// Largest payload this driver accepts; a longer `LEN` is counted as oversize and the
/// decoder resynchronises. MTData2 from an MTi-300 is well under 300 bytes.
pub const MAX_PAYLOAD_LEN: usize = 2048;
/// Largest frame: preamble, BID, MID, LEN, 2 extended length bytes, payload, checksum.
pub const MAX_FRAME_LEN: usize = MAX_PAYLOAD_LEN + 7;

/// Room for two maximal frames: a candidate never needs compaction more than once.
const BUFFER_CAPACITY: usize = 2 * MAX_FRAME_LEN;

/// Why a frame or MTData2 payload could not be written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EncodeError {
    /// The payload is longer than [`MAX_PAYLOAD_LEN`].
    PayloadTooLong {
        /// The payload length asked for.
        len: usize,
    },
    /// `out` is shorter than the encoding.
    BufferTooSmall {
        /// Bytes the encoding needs.
        needed: usize,
    },
    /// The data identifier names no field the encoder writes, or a precision other
    /// than float32.
    UnsupportedDataId {
        /// The identifier asked for.
        data_id: u16,
    },
    /// The data identifier was asked for but the value to encode has no such field.
    MissingField {
        /// The identifier asked for.
        data_id: u16,
    },
}

/// Total frame length for a payload of `payload_len` bytes (extended form from 255 on,
/// since 0xFF in `LEN` is the extended marker).
pub const fn frame_len(payload_len: usize) -> usize {
    if payload_len < EXTENDED_LEN_MARKER as usize {
        payload_len + 5
    } else {
        payload_len + 7
    }
}

/// Writes the frame `FA FF mid len payload checksum` into `out`, returning its length.
/// Payloads of 255 bytes and more use the extended length form.
pub fn encode_frame(mid: u8, payload: &[u8], out: &mut [u8]) -> Result<usize, EncodeError> {
    if payload.len() > MAX_PAYLOAD_LEN {
        return Err(EncodeError::PayloadTooLong { len: payload.len() });
    }
    let len = frame_len(payload.len());
    if out.len() < len {
        return Err(EncodeError::BufferTooSmall { needed: len });
    }
    out[0] = PREAMBLE;
    out[1] = BUS_ID;
    out[2] = mid;
    let header_len = if payload.len() < EXTENDED_LEN_MARKER as usize {
        out[3] = payload.len() as u8;
        4
    } else {
        out[3] = EXTENDED_LEN_MARKER;
        out[4..6].copy_from_slice(&(payload.len() as u16).to_be_bytes());
        6
    };
    out[header_len..header_len + payload.len()].copy_from_slice(payload);
    let sum = out[1..len - 1]
        .iter()
        .fold(0u8, |acc, &b| acc.wrapping_add(b));
    out[len - 1] = sum.wrapping_neg();
    Ok(len)
}

/// True when `frame` (preamble included) has a valid checksum: the bytes after the
/// preamble sum to 0 mod 256.
pub fn checksum_ok(frame: &[u8]) -> bool {
    frame.len() >= 5 && frame[1..].iter().fold(0u8, |acc, &b| acc.wrapping_add(b)) == 0
}

/// A checked frame, borrowed from the decoder until its next call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frame<'a> {
    /// Bus identifier (always [`BUS_ID`]: the decoder only syncs on `FA FF`).
    pub bid: u8,
    /// Message identifier.
    pub mid: u8,
    /// The payload, without length bytes and checksum.
    pub payload: &'a [u8],
    /// The whole frame as received, preamble through checksum.
    pub bytes: &'a [u8],
}

/// What the decoder has done with every byte it was given.
///
/// At any time `bytes_in == frame_bytes + garbage_bytes + FrameDecoder::buffered()`.
/// A rejected candidate frame counts once, as one of `bad_checksum`, `truncated` or
/// `oversize`; candidates that start inside an already rejected one are its own bytes
/// being rescanned and are not counted again.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Bytes given to the decoder.
    pub bytes_in: u64,
    /// Valid frames handed out.
    pub frames: u64,
    /// Bytes of those frames.
    pub frame_bytes: u64,
    /// Bytes discarded outside any valid frame: line noise and rejected candidates.
    pub garbage_bytes: u64,
    /// Candidates whose checksum failed and inside which no valid frame started.
    /// Counted once the scan has passed the candidate's end.
    pub bad_checksum: u64,
    /// Candidates whose checksum failed because a valid frame started inside them: a
    /// frame cut short by the next one (or a false preamble in line noise), and
    /// partial frames dropped by [`FrameDecoder::discard_partial`].
    pub truncated: u64,
    /// Headers announcing a payload longer than [`MAX_PAYLOAD_LEN`].
    pub oversize: u64,
}

enum Scan {
    /// A valid frame at `buf[start..start + len]`.
    Frame { len: usize, header_len: usize },
    /// The buffered bytes are a proper prefix of a possible frame (or empty).
    NeedMore,
}

/// Incremental XBus frame decoder with a fixed internal buffer.
///
/// Feed it bytes in any split; it hands out each frame whose checksum holds. After a
/// bad byte, checksum or length it drops only the candidate's preamble and rescans the
/// bytes behind it, so a valid frame hiding inside a rejected candidate is still found.
/// While rescanning a rejected candidate, a complete valid frame further on also ends
/// the wait for a (false) candidate's announced length. Outside that, a false preamble
/// in line noise announcing a long LEN holds back the frames behind it until that many
/// bytes have arrived (at most [`MAX_FRAME_LEN`]): the price of never skipping a frame
/// that is still arriving.
///
/// ```
/// use kestrel_xsens::frame::{encode_frame, FrameDecoder};
/// let mut frame = [0u8; 16];
/// let n = encode_frame(0x31, &[], &mut frame).unwrap();
/// let mut decoder = FrameDecoder::new();
/// let mut input = &frame[..n];
/// let got = decoder.decode(&mut input).unwrap();
/// assert_eq!(got.mid, 0x31);
/// ```
pub struct FrameDecoder {
    buf: [u8; BUFFER_CAPACITY],
    /// First unexamined byte.
    start: usize,
    /// One past the last buffered byte.
    end: usize,
    /// Length of the frame handed out last; consumed at the next call.
    pending_consume: usize,
    /// Stream offset of `buf[start]`.
    start_offset: u64,
    /// Stream offset where an unresolved rejected candidate ends.
    suspect_end: Option<u64>,
    stats: DecoderStats,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self {
            buf: [0; BUFFER_CAPACITY],
            start: 0,
            end: 0,
            pending_consume: 0,
            start_offset: 0,
            suspect_end: None,
            stats: DecoderStats {
                bytes_in: 0,
                frames: 0,
                frame_bytes: 0,
                garbage_bytes: 0,
                bad_checksum: 0,
                truncated: 0,
                oversize: 0,
            },
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Bytes held that are neither in a handed-out frame nor discarded yet: the start
    /// of a frame still arriving.
    pub fn buffered(&self) -> usize {
        self.end - self.start - self.pending_consume
    }

    /// Takes bytes from the front of `input` until a frame is complete and returns it;
    /// `None` once all of `input` is consumed without completing one. Call again with
    /// the same (advanced) `input` until `None` to drain every frame.
    pub fn decode<'s>(&'s mut self, input: &mut &[u8]) -> Option<Frame<'s>> {
        self.consume_pending();
        loop {
            if let Scan::Frame { len, header_len } = self.scan() {
                self.pending_consume = len;
                let bytes = &self.buf[self.start..self.start + len];
                return Some(Frame {
                    bid: bytes[1],
                    mid: bytes[2],
                    payload: &bytes[header_len..len - 1],
                    bytes,
                });
            }
            if input.is_empty() {
                return None;
            }
            self.fill(input);
        }
    }

    /// Takes bytes from the front of `input` into the buffer without looking for frames
    /// (the next [`decode`](Self::decode) does): for handing bytes read past the end of
    /// a conversation to whoever decodes next. Takes as much as fits: at least
    /// [`MAX_FRAME_LEN`] bytes, since the buffer holds two maximal frames.
    pub fn stash(&mut self, input: &mut &[u8]) {
        self.consume_pending();
        self.fill(input);
    }

    /// Feeds one byte; returns the frame it completes, if any.
    pub fn feed(&mut self, byte: u8) -> Option<Frame<'_>> {
        let one = [byte];
        let mut input = &one[..];
        self.decode(&mut input)
    }

    /// Feeds all of `bytes`, calling `on_frame` for each frame completed; returns how
    /// many there were.
    pub fn push(&mut self, mut bytes: &[u8], mut on_frame: impl FnMut(Frame<'_>)) -> usize {
        let mut count = 0;
        while let Some(frame) = self.decode(&mut bytes) {
            on_frame(frame);
            count += 1;
        }
        count
    }

    /// Drops a partial frame (e.g. after a read timeout or a reconnect): its bytes count
    /// as garbage and, if they began with a preamble, as one `truncated` frame. Returns
    /// the number of bytes dropped.
    pub fn discard_partial(&mut self) -> usize {
        self.consume_pending();
        let n = self.end - self.start;
        if n > 0 {
            if self.suspect_end.take().is_some() {
                // The rejected candidate is over: nothing valid started inside it.
                self.stats.bad_checksum += 1;
            } else if self.buf[self.start] == PREAMBLE {
                self.stats.truncated += 1;
            }
        }
        self.discard(n);
        n
    }

    fn consume_pending(&mut self) {
        if self.pending_consume > 0 {
            self.start += self.pending_consume;
            self.start_offset += self.pending_consume as u64;
            self.pending_consume = 0;
        }
    }

    fn discard(&mut self, n: usize) {
        self.start += n;
        self.start_offset += n as u64;
        self.stats.garbage_bytes += n as u64;
    }

    /// Copies as much of `input` as fits, compacting first when the tail is short.
    fn fill(&mut self, input: &mut &[u8]) {
        if self.start == self.end {
            self.start = 0;
            self.end = 0;
        } else if BUFFER_CAPACITY - self.end < input.len() && self.start > 0 {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
        let n = (BUFFER_CAPACITY - self.end).min(input.len());
        self.buf[self.end..self.end + n].copy_from_slice(&input[..n]);
        self.end += n;
        self.stats.bytes_in += n as u64;
        *input = &input[n..];
    }

    /// Examines the buffered bytes: discards what cannot start a frame, and stops at a
    /// valid frame or at a prefix that needs more bytes.
    fn scan(&mut self) -> Scan {
        loop {
            if let Some(end) = self.suspect_end {
                if self.start_offset >= end {
                    self.suspect_end = None;
                    self.stats.bad_checksum += 1;
                }
            }
            match inspect(&self.buf[self.start..self.end]) {
                Candidate::Garbage(n) => self.discard(n),
                Candidate::Incomplete => {
                    // Inside a rejected candidate, a false preamble with a long LEN
                    // would hold back the frames behind it until LEN bytes arrive; a
                    // complete valid frame further on shows it is false.
                    match self.suspect_end.and_then(|_| self.next_valid_frame()) {
                        Some(skip) => self.discard(skip),
                        None => return Scan::NeedMore,
                    }
                }
                Candidate::Oversize => {
                    if self.suspect_end.is_none() {
                        self.stats.oversize += 1;
                    }
                    self.discard(1);
                }
                Candidate::BadChecksum { len } => {
                    if self.suspect_end.is_none() {
                        self.suspect_end = Some(self.start_offset + len as u64);
                    }
                    self.discard(1);
                }
                Candidate::Valid { len, header_len } => {
                    if self.suspect_end.take().is_some() {
                        self.stats.truncated += 1;
                    }
                    self.stats.frames += 1;
                    self.stats.frame_bytes += len as u64;
                    return Scan::Frame { len, header_len };
                }
            }
        }
    }

    /// Offset (from `start`, past the first byte) of the first complete valid frame
    /// buffered.
    fn next_valid_frame(&self) -> Option<usize> {
        let avail = &self.buf[self.start..self.end];
        (1..avail.len()).find(|&p| {
            avail[p] == PREAMBLE && matches!(inspect(&avail[p..]), Candidate::Valid { .. })
        })
    }
}

/// What the bytes at the front of a buffer are.
enum Candidate {
    /// The first `n` bytes cannot start a frame.
    Garbage(usize),
    /// A plausible frame prefix; more bytes are needed to decide.
    Incomplete,
    /// A header announcing more than [`MAX_PAYLOAD_LEN`].
    Oversize,
    /// A complete candidate of `len` bytes whose checksum fails.
    BadChecksum { len: usize },
    /// A valid frame.
    Valid { len: usize, header_len: usize },
}

fn inspect(avail: &[u8]) -> Candidate {
    if avail.is_empty() {
        return Candidate::Incomplete;
    }
    if avail[0] != PREAMBLE {
        let skip = avail
            .iter()
            .position(|&b| b == PREAMBLE)
            .unwrap_or(avail.len());
        return Candidate::Garbage(skip);
    }
    if avail.len() < 2 {
        return Candidate::Incomplete;
    }
    if avail[1] != BUS_ID {
        return Candidate::Garbage(1);
    }
    if avail.len() < 4 {
        return Candidate::Incomplete;
    }
    let (header_len, payload_len) = if avail[3] == EXTENDED_LEN_MARKER {
        if avail.len() < 6 {
            return Candidate::Incomplete;
        }
        (6, u16::from_be_bytes([avail[4], avail[5]]) as usize)
    } else {
        (4, avail[3] as usize)
    };
    if payload_len > MAX_PAYLOAD_LEN {
        return Candidate::Oversize;
    }
    let len = header_len + payload_len + 1;
    if avail.len() < len {
        Candidate::Incomplete
    } else if checksum_ok(&avail[..len]) {
        Candidate::Valid { len, header_len }
    } else {
        Candidate::BadChecksum { len }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(mid: u8, payload: &[u8]) -> Vec<u8> {
        let mut out = vec![0u8; frame_len(payload.len())];
        let n = encode_frame(mid, payload, &mut out).unwrap();
        assert_eq!(n, out.len());
        out
    }

    /// Decodes `stream` in chunks of `chunk` bytes; returns (mid, payload) per frame.
    fn decode_all(dec: &mut FrameDecoder, stream: &[u8], chunk: usize) -> Vec<(u8, Vec<u8>)> {
        let mut got = Vec::new();
        for piece in stream.chunks(chunk.max(1)) {
            dec.push(piece, |f| got.push((f.mid, f.payload.to_vec())));
        }
        got
    }

    fn assert_accounted(dec: &FrameDecoder) {
        let s = dec.stats();
        assert_eq!(
            s.bytes_in,
            s.frame_bytes + s.garbage_bytes + dec.buffered() as u64
        );
    }

    #[test]
    fn encode_matches_known_go_to_config_frame() {
        assert_eq!(frame(0x30, &[]), [0xFA, 0xFF, 0x30, 0x00, 0xD1]);
    }

    #[test]
    fn extended_length_round_trips_at_the_boundaries() {
        for len in [0usize, 1, 254, 255, 256, 1000, MAX_PAYLOAD_LEN] {
            let payload: Vec<u8> = (0..len).map(|i| (i * 7) as u8).collect();
            let f = frame(0x36, &payload);
            assert_eq!(f.len(), frame_len(len));
            assert_eq!(f[3] == EXTENDED_LEN_MARKER, len >= 255, "len {len}");
            assert!(checksum_ok(&f));
            let mut dec = FrameDecoder::new();
            let got = decode_all(&mut dec, &f, f.len());
            assert_eq!(got, vec![(0x36, payload)], "len {len}");
        }
    }

    #[test]
    fn encode_rejects_oversize_payload_and_short_buffer() {
        let big = [0u8; MAX_PAYLOAD_LEN + 1];
        let mut out = [0u8; MAX_FRAME_LEN + 8];
        assert_eq!(
            encode_frame(0x36, &big, &mut out),
            Err(EncodeError::PayloadTooLong {
                len: MAX_PAYLOAD_LEN + 1
            })
        );
        assert_eq!(
            encode_frame(0x36, &[1, 2, 3], &mut out[..7]),
            Err(EncodeError::BufferTooSmall { needed: 8 })
        );
    }

    #[test]
    fn frames_split_at_every_point_decode() {
        let a = frame(0x36, &[1, 2, 3, 4, 5]);
        let b = frame(0x31, &[]);
        let stream = [a.clone(), b.clone()].concat();
        for split in 0..=stream.len() {
            let mut dec = FrameDecoder::new();
            let mut got = Vec::new();
            dec.push(&stream[..split], |f| got.push(f.mid));
            dec.push(&stream[split..], |f| got.push(f.mid));
            assert_eq!(got, vec![0x36, 0x31], "split at {split}");
            assert_eq!(dec.stats().garbage_bytes, 0);
            assert_accounted(&dec);
        }
        // One byte at a time through `feed`.
        let mut dec = FrameDecoder::new();
        let mut mids = Vec::new();
        for &byte in &stream {
            if let Some(f) = dec.feed(byte) {
                mids.push(f.mid);
            }
        }
        assert_eq!(mids, vec![0x36, 0x31]);
    }

    #[test]
    fn garbage_before_and_between_frames_is_counted_and_skipped() {
        let a = frame(0x36, &[9; 20]);
        // Includes a lone preamble followed by a non-FF bus id.
        let noise = [0x00, 0x13, 0xFA, 0x12, 0x55];
        let stream = [&noise[..], &a, &noise, &a].concat();
        let mut dec = FrameDecoder::new();
        let got = decode_all(&mut dec, &stream, 3);
        assert_eq!(got.len(), 2);
        let s = dec.stats();
        assert_eq!(s.garbage_bytes, 2 * noise.len() as u64);
        assert_eq!((s.bad_checksum, s.truncated, s.oversize), (0, 0, 0));
        assert_accounted(&dec);
    }

    #[test]
    fn bad_checksum_is_counted_once_and_the_next_frame_found() {
        let good = frame(0x36, &[1, 2, 3, 0xFA, 0xFF, 4]);
        let mut bad = good.clone();
        *bad.last_mut().unwrap() ^= 0x01;
        let stream = [good.clone(), bad.clone(), good.clone()].concat();
        let mut dec = FrameDecoder::new();
        let got = decode_all(&mut dec, &stream, 1);
        assert_eq!(got.len(), 2);
        let s = dec.stats();
        assert_eq!(s.bad_checksum, 1);
        assert_eq!(s.truncated, 0);
        assert_eq!(s.garbage_bytes, bad.len() as u64);
        assert_accounted(&dec);
    }

    #[test]
    fn truncated_frame_followed_by_a_frame_resyncs_to_it() {
        let long = frame(0x36, &[0x11; 40]);
        let next = frame(0x36, &[0x22; 40]);
        let stream = [&long[..17], &next, &next].concat();
        let mut dec = FrameDecoder::new();
        let got = decode_all(&mut dec, &stream, 5);
        assert_eq!(got, vec![(0x36, vec![0x22; 40]), (0x36, vec![0x22; 40])]);
        let s = dec.stats();
        assert_eq!(s.truncated, 1);
        assert_eq!(s.bad_checksum, 0);
        assert_eq!(s.garbage_bytes, 17);
        assert_accounted(&dec);
    }

    #[test]
    fn oversize_length_is_counted_and_resynced() {
        let good = frame(0x36, &[5; 10]);
        let oversize = [0xFA, 0xFF, 0x36, 0xFF, 0x08, 0x01, 0x00];
        let stream = [&oversize[..], &good].concat();
        let mut dec = FrameDecoder::new();
        let got = decode_all(&mut dec, &stream, 2);
        assert_eq!(got.len(), 1);
        let s = dec.stats();
        assert_eq!(s.oversize, 1);
        assert_eq!(s.garbage_bytes, oversize.len() as u64);
        assert_accounted(&dec);
    }

    #[test]
    fn discard_partial_drops_a_frame_cut_off_by_silence() {
        let good = frame(0x36, &[5; 10]);
        let mut dec = FrameDecoder::new();
        assert_eq!(decode_all(&mut dec, &good[..8], 8).len(), 0);
        assert_eq!(dec.buffered(), 8);
        assert_eq!(dec.discard_partial(), 8);
        let s = dec.stats();
        assert_eq!((s.truncated, s.garbage_bytes, dec.buffered()), (1, 8, 0));
        assert_eq!(decode_all(&mut dec, &good, 4).len(), 1);
        assert_accounted(&dec);
    }

    #[test]
    fn stashed_bytes_are_decoded_by_the_next_call() {
        let a = frame(0x31, &[]);
        let b = frame(0x36, &[1, 2, 3]);
        let stream = [a, b.clone(), b].concat();
        let mut dec = FrameDecoder::new();
        let mut input = &stream[..];
        assert_eq!(dec.decode(&mut input).unwrap().mid, 0x31);
        dec.stash(&mut input);
        assert!(input.is_empty());
        assert_eq!(dec.buffered(), 2 * 8);
        let mut got = Vec::new();
        dec.push(&[], |f| got.push((f.mid, f.payload.to_vec())));
        assert_eq!(got, vec![(0x36, vec![1, 2, 3]), (0x36, vec![1, 2, 3])]);
        assert_accounted(&dec);
    }

    #[test]
    fn large_input_slices_are_taken_in_buffer_sized_pieces() {
        let f = frame(0x36, &[7; 200]);
        let stream: Vec<u8> = (0..100).flat_map(|_| f.clone()).collect();
        let mut dec = FrameDecoder::new();
        let got = decode_all(&mut dec, &stream, stream.len());
        assert_eq!(got.len(), 100);
        assert_eq!(dec.stats().frame_bytes, stream.len() as u64);
        assert_accounted(&dec);
    }
}
