//! `kestrel plot`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// An MCAP log written by `kestrel up --log`.
    pub log: PathBuf,
    /// Directory for the figures (created if missing).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { log, out } = a;
    match kestrel_tools::plot::plot(&log, &out) {
        Ok(files) => {
            for f in files {
                println!("{}", f.display());
            }
            Ok(())
        }
        Err(e) => {
            Err(CliError::Input(format!("{e}")))
        }
    }
}
