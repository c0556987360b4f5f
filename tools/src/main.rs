//! `kestrel`: the command line of DESIGN §4.

use clap::{Parser, Subcommand};
use kestrel_common::config::Config;
use kestrel_tools::sim::Simulation;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "kestrel", version, about = "Kestrel: the quadrotor flight-control stack of Zhao et al. (IEEE TIE 2015)")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Fly a scenario in one process, deterministically.
    Sim {
        /// Scenario config (TOML), e.g. config/case1.toml.
        config: PathBuf,
        /// Simulated seconds (overrides run.duration_s).
        #[arg(long)]
        duration: Option<f64>,
        /// Write the run JSON (DESIGN §4) here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Sim { config, duration, json } => sim(&config, duration, json.as_deref()),
    }
}

fn load(path: &std::path::Path, duration: Option<f64>) -> Result<Config, ExitCode> {
    let mut cfg = Config::load(path).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(2)
    })?;
    if let Some(d) = duration {
        if !(d > cfg.run.window_start_s && d.is_finite()) {
            eprintln!(
                "error: argument `--duration {d}`: must exceed run.window_start_s = {} s of {}",
                cfg.run.window_start_s,
                path.display()
            );
            return Err(ExitCode::from(2));
        }
        cfg.run.duration_s = d;
    }
    Ok(cfg)
}

fn sim(path: &std::path::Path, duration: Option<f64>, json: Option<&std::path::Path>) -> ExitCode {
    let cfg = match load(path, duration) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let summary = Simulation::run(&cfg, cfg.steps());
    print!("{}", summary.human(&cfg));
    if let Some(j) = json {
        let text = serde_json::to_string_pretty(&summary).expect("summary serialises");
        if let Err(e) = std::fs::write(j, text + "\n") {
            eprintln!("error: cannot write {}: {e}", j.display());
            return ExitCode::from(2);
        }
    }
    let broken = summary.violations(&cfg);
    if broken.is_empty() {
        ExitCode::SUCCESS
    } else {
        for b in &broken {
            eprintln!("bound broken: {b}");
        }
        ExitCode::from(1)
    }
}
