//! `kestrel arm`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, help = INSTANCE_HELP)]
    pub instance: Option<String>,
}

pub fn run(a: Args) -> Result<(), CliError> {
    arm_cmd(a.instance, kestrel_common::samples::ArmCommand::Arm)
}
