//! The tools' integration tests, in one binary: each module was a test file of its own,
//! and every test binary links the whole dependency graph. They start the `kestrel` and
//! service binaries of this build (`cargo test --workspace` builds them beside it).
//! Tests that fly hold `support::exclusive()` (realtime) or `support::shared()`
//! (lockstep, sim, sweeps), so that no realtime flight shares the CPUs.

mod support;

mod bad_input;
mod cli;
mod engines;
mod faults;
mod ground;
mod hils;
mod junit;
mod live;
mod motors;
mod plot;
mod readme;
mod replay;
mod security;
mod soak;
mod sweep;
mod topology;
