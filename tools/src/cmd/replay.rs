//! `kestrel replay`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// An MCAP log written by `kestrel up --log`.
    pub log: PathBuf,
    /// A scenario whose gains and failsafe settings to replay with [default: the
    /// scenario the log embeds].
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long, help = JSON_HELP)]
    pub json: Option<PathBuf>,
}

pub fn run(a: Args) -> ExitCode {
    let Args { log, config, json } = a;
    if let Err(code) = check_writable("--json", json.as_deref()) {
        return code;
    }
    let with = match &config {
        Some(c) => match load(c, None) {
            Ok(cfg) => Some((cfg, c.display().to_string())),
            Err(code) => return code,
        },
        None => None,
    };
    match kestrel_tools::replay::replay(&log, with) {
        Ok(r) => {
            print!("{}", r.render());
            if let Some(j) = json {
                if let Err(e) = std::fs::write(&j, serde_json::to_string_pretty(&r).unwrap_or_default() + "\n") {
                    eprintln!("error: cannot write {}: {e}", j.display());
                    return ExitCode::from(1);
                }
            }
            // Unchanged code and scenario must reproduce the flight: anything else
            // is a regression. With a new scenario a difference is the answer.
            if config.is_none() && !r.bit_exact() {
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
