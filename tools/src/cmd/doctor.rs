//! `kestrel doctor`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// The scenario to deploy (its [sched] CPUs and priorities are checked).
    #[arg(default_value = "config/case1.toml", help = CONFIG_HELP)]
    pub config: PathBuf,
    /// The IMU's serial device, e.g. /dev/ttyUSB0 (its IRQ affinity is checked).
    #[arg(long)]
    pub serial: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { config, serial } = a;
    let cfg = match load(&config, None) {
        Ok(c) => c,
        Err(e) => return Err(e),
    };
    let inputs = kestrel_tools::doctor_inputs(&cfg, serial);
    let results = kestrel_doctor::doctor(&inputs);
    print!("{}", kestrel_doctor::render_table(&results));
    match kestrel_doctor::exit_code(&results) {
        0 => Ok(()),
        code => Err(CliError::Verdict(code as u8)),
    }
}
