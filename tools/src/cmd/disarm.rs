//! `kestrel disarm`.

use super::*;

/// The same command line as `kestrel arm`: the instance.
pub use super::arm::Args;

pub fn run(a: Args) -> Result<(), CliError> {
    arm_cmd(a.instance, kestrel_common::samples::ArmCommand::Disarm)
}
