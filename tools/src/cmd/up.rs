//! `kestrel up`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    #[arg(help = CONFIG_HELP)]
    pub config: PathBuf,
    /// lockstep (as fast as the chain, bit-exact with `sim`) or realtime (500 Hz
    /// deadlines) [default: the config's run.mode, lockstep if unset].
    #[arg(long, value_parser = kestrel_runtime::service::parse_mode)]
    pub mode: Option<kestrel_common::config::Mode>,
    #[arg(long, help = DURATION_HELP)]
    pub duration: Option<f64>,
    #[arg(long, help = JSON_HELP)]
    pub json: Option<PathBuf>,
    /// Record every topic to this MCAP file (open it in Foxglove); about 25 MB per
    /// simulated minute.
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Topology instance name (1..32 of A-Z a-z 0-9 -): keeps two topologies on
    /// one machine apart [default: k<pid>, printed at start].
    #[arg(long)]
    pub instance: Option<String>,
    #[arg(long, help = JUNIT_HELP)]
    pub junit: Option<PathBuf>,
    /// Serve the flight live to Foxglove (`kestrel bridge` beside the topology)
    /// on ADDR:PORT [default when given alone: 127.0.0.1:8765].
    #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1, default_missing_value = kestrel_bridge::DEFAULT_ADDR)]
    pub foxglove: Option<String>,
    #[command(flatten)]
    pub links: super::bridge::ClientArgs,
    /// Let --foxglove bind, or --flightgear or --mavlink send to, a non-loopback
    /// address (none of the protocols has authentication or encryption: anyone who
    /// reaches it sees the flight).
    #[arg(long)]
    pub allow_remote: bool,
}

/// The ground links as given on the command line, resolved once the scenario is
/// loaded (its `[ground] flightgear` streams without the flag).
struct GroundArgs {
    foxglove: Option<String>,
    flightgear: Option<String>,
    kml: Option<PathBuf>,
    mavlink: Option<String>,
    allow_remote: bool,
}

impl GroundArgs {
    /// The links to serve: the flags, and the scenario's `[ground] flightgear` when
    /// `--flightgear` is not given (a refused address named as the scenario's).
    fn resolve(self, cfg: &Config, config: &std::path::Path) -> Result<kestrel_bridge::GroundLinks, CliError> {
        let fg_from_config = self.flightgear.is_none() && cfg.ground.flightgear.is_some();
        let mav_from_config = self.mavlink.is_none() && cfg.ground.mavlink.is_some();
        let flightgear = self.flightgear.or_else(|| cfg.ground.flightgear.clone());
        let mavlink = self.mavlink.or_else(|| cfg.ground.mavlink.clone());
        super::bridge::ground_links(self.foxglove.as_deref(), false, flightgear.as_deref(), self.kml, mavlink.as_deref(), self.allow_remote).map_err(|e| match e {
            CliError::Input(m) => {
                let mut m = m.replace("argument `ADDR:PORT`", "argument `--foxglove`");
                if fg_from_config {
                    m = m.replace("argument `--flightgear`", &format!("{}: [ground] flightgear", config.display()));
                }
                if mav_from_config {
                    m = m.replace("argument `--mavlink`", &format!("{}: [ground] mavlink", config.display()));
                }
                CliError::Input(m)
            }
            other => other,
        })
    }
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { config, mode, duration, json, log, instance, junit, foxglove, links: super::bridge::ClientArgs { flightgear, kml, mavlink }, allow_remote } = a;
    up(config, mode, duration, json, log, instance, junit, GroundArgs { foxglove, flightgear, kml, mavlink, allow_remote })
}

#[allow(clippy::too_many_arguments)]
fn up(
    config: PathBuf,
    mode: Option<kestrel_common::config::Mode>,
    duration: Option<f64>,
    json: Option<PathBuf>,
    log: Option<PathBuf>,
    instance: Option<String>,
    junit: Option<PathBuf>,
    ground: GroundArgs,
) -> Result<(), CliError> {
    // The mode `--mode` gives is the one validated; the preflight below checks what
    // it rules out, naming the flag.
    let cfg = load_in_mode(&config, duration, mode)?;
    let ground = ground.resolve(&cfg, &config)?;
    check_writable("--json", json.as_deref())
        .and_then(|_| check_writable("--log", log.as_deref()))
        .and_then(|_| check_writable("--junit", junit.as_deref()))
    ?;
    // A serial IMU (HILS): its port and device answer before anything starts.
    match kestrel_tools::hils::preflight(&config, &cfg, mode.map(|m| m.as_str())) {
        Ok(Some(p)) => eprintln!(
            "kestrel up: MTi {:#010x} answers on {} at {} baud (HILS: the plant integrates the translation from its attitude)",
            p.device_id,
            cfg.rig.port.as_deref().unwrap_or(""),
            cfg.rig.baud
        ),
        Ok(None) => {}
        Err(msg) => {
            return Err(CliError::Input(format!("{msg}")));
        }
    }
    let suite = format!("kestrel up {}", cfg.scenario);
    let opts = UpOptions {
        config,
        mode,
        duration,
        instance,
        log,
        ground,
        ready_timeout: std::time::Duration::from_secs(20),
        max_logger_restarts: launcher::MAX_LOGGER_RESTARTS,
        watch_resources: false,
    };
    match launcher::up(&opts, &cfg) {
        Ok(summary) => {
            print!("{}", summary.human(&cfg));
            if let Some(l) = &opts.log {
                print_log_line(l, &summary);
            }
            write_json(json.as_deref(), &summary) ?;
            write_text("--junit", junit.as_deref(), &kestrel_tools::junit::junit_xml(&suite, &cfg, &summary)) ?;
            verdict(&cfg, &summary).and(log_verdict(opts.log.as_deref(), &summary))
        }
        Err(UpError::Input(msg)) => {
            Err(CliError::Input(format!("{msg}")))
        }
        Err(UpError::Failed(msg, summary)) => {
            match summary {
                Some(s) => {
                    print!("{}", s.human(&cfg));
                    let _ = write_json(json.as_deref(), &s);
                    let _ = write_text("--junit", junit.as_deref(), &kestrel_tools::junit::junit_xml(&suite, &cfg, &s));
                }
                None => {
                    write_failure_json(json.as_deref(), &cfg, &msg);
                    let _ = write_text("--junit", junit.as_deref(), &kestrel_tools::junit::junit_failed(&suite, &cfg, &msg));
                }
            }
            Err(CliError::Failed(format!("run failed: {msg}")))
        }
    }
}
