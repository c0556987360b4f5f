//! `kestrel sim`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    #[arg(help = CONFIG_HELP)]
    pub config: PathBuf,
    #[arg(long, help = DURATION_HELP)]
    pub duration: Option<f64>,
    #[arg(long, help = JSON_HELP)]
    pub json: Option<PathBuf>,
    #[arg(long, help = JUNIT_HELP)]
    pub junit: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { config, duration, json, junit } = a;
    sim(&config, duration, json.as_deref(), junit.as_deref())
}

fn sim(path: &std::path::Path, duration: Option<f64>, json: Option<&std::path::Path>, junit: Option<&std::path::Path>) -> Result<(), CliError> {
    let cfg = match load(path, duration) {
        Ok(c) => c,
        Err(e) => return Err(e),
    };
    check_writable("--json", json).and_then(|_| check_writable("--junit", junit))?;
    if !cfg.fault.is_empty() {
        println!("note: the scenario's [[fault]] entries act in `kestrel up` (the publishing services inject them), not here");
    }
    if cfg.motors.output != kestrel_common::config::MotorOutput::Emulated || cfg.motors.arming() != kestrel_common::config::ArmingMode::AtStart {
        println!("note: `kestrel sim` has no motors and no one to arm them: it flies armed from tick 0 ([motors] is for `kestrel up`)");
    }
    let mut cfg = cfg;
    if kestrel_tools::sim::all_emulated(&mut cfg) {
        println!("note: `kestrel sim` has no serial IMU: it flies this HILS scenario all emulated (rig.backend and plant.mode are for `kestrel up`)");
    }
    let summary = Simulation::run(&cfg, cfg.steps());
    print!("{}", summary.human(&cfg));
    write_json(json, &summary) ?;
    let suite = format!("kestrel sim {}", cfg.scenario);
    write_text("--junit", junit, &kestrel_tools::junit::junit_xml(&suite, &cfg, &summary)) ?;
    verdict(&cfg, &summary)
}
