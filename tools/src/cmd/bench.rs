//! `kestrel bench`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    #[arg(default_value = "config/case1.toml", help = CONFIG_HELP)]
    pub config: PathBuf,
    /// Simulated seconds of the lockstep comparison (> 0).
    #[arg(long, default_value_t = kestrel_tools::bench::LOCKSTEP_S)]
    pub lockstep_s: f64,
    /// Seconds of each round's realtime flight (the ping-pong after it flies half as
    /// long) (> 0).
    #[arg(long, default_value_t = kestrel_tools::bench::REALTIME_S)]
    pub realtime_s: f64,
    /// Write the figures as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Instead: fly this build and the `kestrel` in DIR (another build, e.g. before a
    /// change) alternately, and compare: the lockstep topology's speed, and the
    /// realtime state → actuator latency against a raw ping-pong in each round.
    #[arg(long, value_name = "DIR")]
    pub against: Option<PathBuf>,
    /// With --against: runs of each build, lockstep and realtime (≥ 1).
    #[arg(long, default_value_t = 5)]
    pub runs: u32,
    /// Instead: cost as the work grows: lockstep ticks/s of 1, 2 and 4 instances
    /// side by side, and the logger's CPU, MB/s and zstd ratio against one
    /// topology's data rate.
    #[arg(long, conflicts_with = "against")]
    pub scale: bool,
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { config, lockstep_s, realtime_s, json, against, runs, scale } = a;
    let cfg = match load(&config, None) {
        Ok(c) => c,
        Err(e) => return Err(e),
    };
    if !(lockstep_s > 0.0 && realtime_s > 0.0) || runs == 0 {
        return Err(CliError::Input(format!("--lockstep-s and --realtime-s must be > 0, --runs ≥ 1")));
    }
    use kestrel_tools::bench::{self, Measured};
    let result = match &against {
        Some(dir) => bench::against(&config, dir, runs, lockstep_s, realtime_s).map(Measured::Against),
        None if scale => bench::scale(&config, lockstep_s).map(Measured::Scale),
        None => bench::bench(&config, &cfg, lockstep_s, realtime_s).map(|b| Measured::Bench(Box::new(b))),
    };
    match result {
        Ok(v) => {
            print!("{}", v.human());
            if let Some(j) = json {
                if let Err(e) = std::fs::write(&j, serde_json::to_string_pretty(&v).unwrap_or_default()) {
                    return Err(CliError::Input(format!("cannot write {}: {e}", j.display())));
                }
            }
            Ok(())
        }
        Err(e) => {
            Err(CliError::Failed(format!("bench failed: {e}")))
        }
    }
}
