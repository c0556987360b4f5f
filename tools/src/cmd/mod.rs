//! The `kestrel` subcommands, one module each: its `Args` (the command line) and its
//! `run`. What several of them share (loading a scenario, writing a report file, the
//! bounds' verdict) is here.

pub mod sim;
pub mod up;
pub mod bridge;
pub mod flightgear;
pub mod kml;
pub mod bench;
pub mod report;
pub mod replay;
pub mod doctor;
pub mod log;
pub mod topics;
pub mod budget;
pub mod arm;
pub mod disarm;
pub mod echo;
pub mod plot;
pub mod jitter;
pub mod latency;
pub mod mti_emulator;
pub mod sweep;
pub mod tune;
pub mod compare;
pub mod soak;
pub mod pingpong_echo;
pub mod stalled_client;

pub(crate) use kestrel_common::config::Config;
pub(crate) use kestrel_tools::launcher::{self, UpError, UpOptions};
pub(crate) use kestrel_tools::sim::Simulation;
pub(crate) use kestrel_tools::summary::RunSummary;
pub(crate) use std::path::PathBuf;
pub(crate) use kestrel_tools::CliError;

/// Help shared by the scenario arguments.
pub(crate) const CONFIG_HELP: &str = "Scenario config (TOML), e.g. config/case1.toml; docs/config.md lists every field";
pub(crate) const DURATION_HELP: &str =
    "Simulated seconds [default: the config's run.duration_s]; must exceed its run.window_start_s";
pub(crate) const JSON_HELP: &str = "Write the run object (docs/design.md §4) to this file";
pub(crate) const JUNIT_HELP: &str = "Write a JUnit XML report (one testcase per bound; for `up` also deadline misses, samples lost and faults) for CI";
pub(crate) const ALLOW_DAMAGED_HELP: &str = "Read on past a damaged chunk (one failing its CRC), without what it held, instead of exiting 1";
pub(crate) const INSTANCE_HELP: &str = "Topology instance name (1..32 of A-Z a-z 0-9 -) [default: the one running]";

/// `kestrel arm` / `kestrel disarm`: the attitude loop's answer, exit 0 when granted.
pub(crate) fn arm_cmd(instance: Option<String>, command: kestrel_common::samples::ArmCommand) -> Result<(), CliError> {
    let r = kestrel_tools::introspect::pick_instance(instance)
        .and_then(|i| kestrel_tools::arm::request(&i, command, std::time::Duration::from_millis(1000)));
    match r {
        Ok(a) => {
            print!("{}", a.human(command));
            if a.granted() {
                Ok(())
            } else {
                Err(CliError::Verdict(1))
            }
        }
        Err(e) => {
            Err(e)
        }
    }
}

/// A log, in one file or the segments of one run, for the readers: a damaged chunk
/// exits 1 (the file is not what was written), or with `allow_damaged` is read past
/// with a warning naming it; a file that is no Kestrel log exits 2.
pub(crate) fn load_log(paths: &[PathBuf], allow_damaged: bool) -> Result<kestrel_flightlog::LogContents, CliError> {
    match kestrel_flightlog::LogContents::load_segments_with(paths, allow_damaged) {
        Ok(c) => {
            for (file, d) in &c.skipped {
                eprintln!("warning: {file}: {d}: read past it (--allow-damaged); what it held is missing from what follows");
            }
            Ok(c)
        }
        Err(e @ kestrel_flightlog::LoadError::Damaged { .. }) => Err(CliError::Failed(e.to_string())),
        Err(e) => Err(CliError::Input(e.to_string())),
    }
}

pub(crate) fn load(path: &std::path::Path, duration: Option<f64>) -> Result<Config, CliError> {
    load_in_mode(path, duration, None)
}

/// [`load`], to be run in `mode` when `--mode` gave one: the file's `run.mode` is then
/// not the one that runs (`Config::load_in_mode`; the caller checks what the mode
/// rules out, naming the flag).
pub(crate) fn load_in_mode(path: &std::path::Path, duration: Option<f64>, mode: Option<kestrel_common::config::Mode>) -> Result<Config, CliError> {
    let mut cfg = Config::load_in_mode(path, mode).map_err(|e| CliError::Input(e.to_string()))?;
    if let Some(d) = duration {
        let max = kestrel_common::config::MAX_DURATION_S;
        if !(d > cfg.run.window_start_s && d <= max) {
            return Err(CliError::Input(format!(
                "argument `--duration {d}`: must exceed run.window_start_s = {} s of {} and be ≤ {max} s",
                cfg.run.window_start_s,
                path.display()
            )));
        }
        cfg.run.duration_s = d;
    }
    // The reference is flown on paper first: a path that overflows or leaves the
    // position box is a config error, named, before anything starts.
    let r = &cfg.run;
    if let Err(p) = kestrel_common::reference::check_path(&cfg.reference, r.duration_s, r.dt_s, cfg.failsafe.position_box_m) {
        return Err(CliError::Input(format!("{}", kestrel_common::config::ConfigError::at_field(path, &p.field, p.message))));
    }
    Ok(cfg)
}

/// An output file named on the command line must be writable before anything runs
/// (a flight that cannot report is found out at once, not after it flew). Nothing is
/// left behind by the check.
pub(crate) fn check_writable(flag: &str, path: Option<&std::path::Path>) -> Result<(), CliError> {
    let Some(p) = path else { return Ok(()) };
    let existed = p.exists();
    match std::fs::OpenOptions::new().append(true).create(true).open(p) {
        Ok(_) => {
            if !existed {
                let _ = std::fs::remove_file(p);
            }
            Ok(())
        }
        Err(e) => {
            Err(CliError::Input(format!("argument `{flag} {}`: cannot write it: {e}", p.display())))
        }
    }
}

/// The run object of a run that produced no figures: what ran, and why it failed.
#[derive(serde::Serialize)]
pub(crate) struct RunFailure<'a> {
    scenario: &'a str,
    controller: &'static str,
    mode: &'static str,
    error: &'a str,
}

pub(crate) fn write_failure_json(j: Option<&std::path::Path>, cfg: &Config, error: &str) {
    if let Some(j) = j {
        let v = RunFailure { scenario: &cfg.scenario, controller: cfg.controller.as_str(), mode: cfg.run.mode.as_str(), error };
        if let Err(e) = std::fs::write(j, serde_json::to_string_pretty(&v).unwrap_or_default() + "\n") {
            eprintln!("error: cannot write {}: {e}", j.display());
        }
    }
}

pub(crate) fn write_json<T: serde::Serialize>(j: Option<&std::path::Path>, summary: &T) -> Result<(), CliError> {
    if let Some(j) = j {
        let text = serde_json::to_string_pretty(summary).expect("summary serialises");
        if let Err(e) = std::fs::write(j, text + "\n") {
            return Err(CliError::Input(format!("cannot write {}: {e}", j.display())));
        }
    }
    Ok(())
}

pub(crate) fn write_value<T: serde::Serialize>(j: Option<&std::path::Path>, v: &T) -> Result<(), CliError> {
    if let Some(j) = j {
        if let Err(e) = std::fs::write(j, serde_json::to_string_pretty(v).unwrap_or_default() + "\n") {
            return Err(CliError::Input(format!("cannot write {}: {e}", j.display())));
        }
    }
    Ok(())
}

pub(crate) fn verdict(cfg: &Config, summary: &RunSummary) -> Result<(), CliError> {
    let broken = summary.violations(cfg);
    if broken.is_empty() {
        Ok(())
    } else {
        for b in &broken {
            eprintln!("bound broken: {b}");
        }
        Err(CliError::Verdict(1))
    }
}

/// A `--log` flight whose log is not whole fails (exit 1): the flight flew, but a job
/// that records its flight must not pass without the record (a full disk, say).
pub(crate) fn log_verdict(path: Option<&std::path::Path>, summary: &RunSummary) -> Result<(), CliError> {
    match (path, summary.log.as_ref().and_then(|l| l.error.as_deref())) {
        (Some(p), Some(e)) => Err(CliError::Failed(format!("--log {}: the log is incomplete ({e}); the flight itself completed", p.display()))),
        _ => Ok(()),
    }
}

/// Where `--log` wrote, how big it is, and whether it is whole.
pub(crate) fn print_log_line(path: &std::path::Path, summary: &RunSummary) {
    // The file the last logger wrote (a segment, after a restart) and its figures.
    let written = summary.log.as_ref().map_or(path.to_path_buf(), |l| PathBuf::from(&l.path));
    let bytes = match std::fs::metadata(&written) {
        Ok(m) => m.len(),
        Err(e) => {
            println!("log: {}: {e}", written.display());
            return;
        }
    };
    let messages = summary.log.as_ref().map_or(0, |l| l.messages);
    // What a long flight will need on disk, at this log's rate.
    let per_hour = if summary.sim_time_s > 0.0 { bytes as f64 / 1e9 * 3600.0 / summary.sim_time_s } else { 0.0 };
    println!(
        "log: {} ({:.1} MB, {messages} messages, {per_hour:.2} GB per flight-hour; open it in Foxglove, or `kestrel report` it)",
        written.display(),
        bytes as f64 / 1e6
    );
    if let Some(e) = summary.log.as_ref().and_then(|l| l.error.as_deref()) {
        println!("log: incomplete: {e}");
    }
    // After a logger restart the log is in segments; the figures above are the last one's.
    let segments: Vec<&str> = summary.logger_restarts.iter().flatten().filter_map(|r| r.log.as_deref()).collect();
    if !segments.is_empty() {
        println!(
            "log: in {} segments (the logger was restarted); read them as one: kestrel report {} {}",
            segments.len() + 1,
            path.display(),
            segments.join(" ")
        );
    }
}

/// Write a report file named on the command line (checked writable before the run).
pub(crate) fn write_text(flag: &str, path: Option<&std::path::Path>, text: &str) -> Result<(), CliError> {
    let Some(p) = path else { return Ok(()) };
    std::fs::write(p, text).map_err(|e| CliError::Failed(format!("{flag} {}: {e}", p.display())))
}
