//! `kestrel log`.

use super::*;
use clap::Subcommand;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub cmd: LogCmd,
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { cmd: LogCmd::Recover { log, output } } = a;
    let out = output.unwrap_or_else(|| log.with_extension("recovered.mcap"));
    if out == log {
        return Err(CliError::Input(format!("argument `--output {}`: the input itself; write elsewhere", out.display())));
    }
    match kestrel_flightlog::recover(&log, &out) {
        Ok(r) => {
            let how = match (&r.damaged, r.input_complete) {
                (Some(d), _) => format!("was damaged: {d}; what follows it is lost"),
                (None, true) => "ended cleanly".to_string(),
                (None, false) => "was cut short".to_string(),
            };
            println!(
                "recovered {} messages and {} metadata records into {} (the input {how})",
                r.messages,
                r.metadata,
                out.display()
            );
            Ok(())
        }
        Err(e) => {
            Err(CliError::Input(format!("{e}")))
        }
    }
}

#[derive(Subcommand)]
pub(crate) enum LogCmd {
    /// Rewrite a log cut short (a killed logger, a full disk) into a complete,
    /// indexed one that every MCAP reader opens, like `mcap recover`.
    Recover {
        /// The log to read (left as it is).
        log: PathBuf,
        /// Where to write [default: LOG with `.recovered.mcap` for its extension].
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
}
