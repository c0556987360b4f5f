//! The motor output's integration tests, in one binary: the driver and the sysfs PWM
//! tree.

mod driver;
mod sysfs_pwm;
