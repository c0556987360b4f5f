//! `kestrel latency`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// An MCAP log written by `kestrel up --log` (realtime logs say the most).
    pub log: PathBuf,
    /// Write the distributions as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { log, json } = a;
    match kestrel_flightlog::LogContents::load(&log) {
        Ok(c) => {
            let r = kestrel_tools::jitter::analyze_latency(&c.timing);
            print!("{}", r.human());
            write_value(json.as_deref(), &serde_json::to_value(&r).unwrap_or_default())
        }
        Err(e) => {
            Err(CliError::Input(format!("{e}")))
        }
    }
}
