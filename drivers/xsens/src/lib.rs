//! Kestrel's driver for the Xsens MTi-300 AHRS over its XBus serial protocol.
pub mod command;
pub mod device;
pub mod frame;
pub mod mount;
pub mod mtdata2;
