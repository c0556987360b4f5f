//! `kestrel pingpong-echo`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long)]
    pub instance: String,
    #[arg(long)]
    pub cpu: Option<usize>,
    #[arg(long)]
    pub priority: Option<i32>,
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { instance, cpu, priority } = a;
    match kestrel_tools::bench::pingpong_echo(&instance, cpu, priority) {
        Ok(()) => Ok(()),
        Err(e) => {
            Err(CliError::Failed(format!("echo: {e}")))
        }
    }
}
