//! The Xsens driver's integration tests, in one binary: the vendor's golden frames,
//! the sans-IO state machines, fuzzed input, the allocation-free decoder, and the
//! serial port over a pty.

mod fuzz;
mod golden;
mod no_alloc;
mod pty_link;
mod sans_io;
mod socket_link;
