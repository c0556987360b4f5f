//! Decoding and parsing allocate nothing: a counting global allocator sees zero
//! allocations across 10,000 frames pushed through `FrameDecoder` and `parse_mtdata2`.
//! Only the measuring thread counts, so the tests beside it in this binary do not.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

use kestrel_xsens::device::{EmulatedMti, TruthSample};
use kestrel_xsens::frame::FrameDecoder;
use kestrel_xsens::mtdata2::parse_mtdata2;

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // Only the measuring thread counts: the harness's own threads may allocate anytime.
    static MEASURING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if MEASURING.with(Cell::get) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as ours.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as ours.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as ours.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn decoding_and_parsing_10000_frames_allocates_nothing() {
    const FRAMES: usize = 10_000;
    // The stream is made beforehand (the emulator allocates; that is not measured).
    let mut dev = EmulatedMti::new(1);
    let mut config = kestrel_xsens::command::OutputConfig::new();
    for id in [0x1020, 0x1060, 0x2010, 0x4020, 0x8020, 0xE020] {
        config.push(id, 400).unwrap();
    }
    dev.start_measuring(config).unwrap();
    let mut stream = Vec::new();
    for _ in 0..FRAMES {
        dev.tick(&TruthSample::default());
        while let Some(w) = dev.pop_write() {
            stream.extend_from_slice(&w);
        }
        // Line noise between frames, so resync runs too.
        stream.extend_from_slice(&[0x00, 0xFA, 0x13]);
    }
    let mut decoder = Box::new(FrameDecoder::new());

    MEASURING.with(|m| m.set(true));
    let mut frames = 0usize;
    let mut counter_sum = 0u64;
    for piece in stream.chunks(37) {
        let mut input = piece;
        while let Some(frame) = decoder.decode(&mut input) {
            let d = parse_mtdata2(frame.payload).expect("emulated frames parse");
            counter_sum += u64::from(d.packet_counter.unwrap());
            frames += 1;
        }
    }
    MEASURING.with(|m| m.set(false));
    let allocations = ALLOCATIONS.load(Ordering::Relaxed);

    assert_eq!(frames, FRAMES);
    assert_eq!(counter_sum, (0..FRAMES as u64).sum::<u64>());
    assert_eq!(decoder.stats().garbage_bytes, 3 * FRAMES as u64);
    assert_eq!(
        allocations, 0,
        "heap allocations while decoding {FRAMES} frames"
    );
}
