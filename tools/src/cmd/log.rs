//! `kestrel log`.

use super::*;
use clap::Subcommand;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub cmd: LogCmd,
}

pub fn run(a: Args) -> ExitCode {
    let Args { cmd: LogCmd::Recover { log, output } } = a;
    let out = output.unwrap_or_else(|| log.with_extension("recovered.mcap"));
    if out == log {
        eprintln!("error: argument `--output {}`: the input itself; write elsewhere", out.display());
        return ExitCode::from(2);
    }
    match kestrel_flightlog::recover(&log, &out) {
        Ok(r) => {
            let how = if r.input_complete { "ended cleanly" } else { "was cut short" };
            println!(
                "recovered {} messages and {} metadata records into {} (the input {how})",
                r.messages,
                r.metadata,
                out.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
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
