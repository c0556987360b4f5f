//! Kestrel's driver for the Xsens MTi-300 AHRS over its XBus serial protocol.
//!
//! - [`frame`]: [`FrameDecoder`](frame::FrameDecoder), bytes in any split to checked
//!   frames, resynchronising after noise, bad checksums, cut or oversize frames, each
//!   counted in [`DecoderStats`](frame::DecoderStats); [`encode_frame`](frame::encode_frame).
//! - [`mtdata2`]: [`parse_mtdata2`](mtdata2::parse_mtdata2) into the fixed-size
//!   [`MtData2`](mtdata2::MtData2) and its encoder.
//! - [`command`]: configuration frames, [`OutputConfig`](command::OutputConfig) and the
//!   sans-IO [`ConfigSequence`](command::ConfigSequence).
//! - [`mount`]: device frames to the body frame (NED world, FRD body, documented there).
//! - [`device`]: [`EmulatedMti`](device::EmulatedMti), a sans-IO device with fault
//!   injection, for tests and rigs.
//! - [`serial`] (IO): the tty through libc, and the blocking
//!   [`configure_device`](serial::configure_device).
//! - [`pty`] (IO, test support): a pseudo-terminal pair to run the emulator behind.
//!
//! Everything but `serial` and `pty` is sans-IO. The decoder and the parser are
//! structurally allocation-free: no `Vec`, `Box` or `String` in their types, a fixed
//! buffer inside the decoder, `Copy` errors; `tests/no_alloc.rs` counts zero heap
//! allocations over 10,000 decoded frames.
//!
//! # Why our own parser
//!
//! The well-known xsens-mti project (Scottapotamas, whose test vectors our golden file
//! holds) is a C library. On crates.io there is a Rust crate of that name, `xsens-mti`
//! 0.7.0 by Jon Lamb ("an unofficial and incomplete no_std Rust driver"); we read its
//! source. It is no_std and allocation-free, but it has no decoder for the Quaternion
//! packet (0x2010), our primary attitude output, nor the ReqDID/DeviceId messages; its
//! frame decoder counts only "invalid" frames (no garbage, oversize or truncation
//! accounting) and resumes after a failed frame's last byte instead of rescanning its
//! bytes, so a frame cut short also costs the next one; it reads fixed 16.32 values as
//! 8 bytes where its own documentation says 48-bit. It would also bring four
//! dependencies (bitfield, byteorder, static_assertions, thiserror) where this crate
//! needs libc only. The part we need is small, so we wrote it, with the tests this
//! driver must pass anyway.

pub mod command;
pub mod device;
pub mod frame;
pub mod mount;
pub mod mtdata2;
pub mod pty;
pub mod serial;
