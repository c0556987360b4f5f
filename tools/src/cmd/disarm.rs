//! `kestrel disarm`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, help = INSTANCE_HELP)]
    pub instance: Option<String>,
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { instance } = a;
    arm_cmd(instance, kestrel_common::samples::ArmCommand::Disarm)
}
