//! `kestrel budget`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// A realtime flight's MCAP log (`kestrel up --mode realtime --log …`).
    pub log: PathBuf,
    /// The quantile of the measured compute times and release jitters that
    /// stands for the worst case: 1 (the max, a hard budget) or e.g. 0.999.
    #[arg(long, default_value_t = 1.0)]
    pub quantile: f64,
    #[arg(long, help = JSON_HELP)]
    pub json: Option<PathBuf>,
}

pub fn run(a: Args) -> ExitCode {
    let Args { log, quantile, json } = a;
    if !(quantile > 0.5 && quantile <= 1.0) {
        eprintln!("error: argument `--quantile {quantile}`: must be in (0.5, 1]");
        return ExitCode::from(2);
    }
    let c = match kestrel_flightlog::LogContents::load(&log) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {}: {e}", log.display());
            return ExitCode::from(2);
        }
    };
    match kestrel_tools::budget::budget(&c.cfg, &c.timing, quantile) {
        Ok(b) => {
            print!("{}", kestrel_tools::budget::human(&b));
            if let Err(code) = write_json(json.as_deref(), &b) {
                return code;
            }
            if b.margin_ns.is_some_and(|m| m >= 0) {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Err(e) => {
            eprintln!("error: {}: {e}", log.display());
            ExitCode::from(2)
        }
    }
}
