//! `kestrel`: the command line (docs/design.md §4 is its contract: subcommands, exit
//! codes 0 / 1 / 2, the `--json` run object).

use clap::{Parser, Subcommand};
use kestrel_common::config::Config;
use kestrel_tools::launcher::{self, UpError, UpOptions};
use kestrel_tools::sim::Simulation;
use kestrel_tools::summary::RunSummary;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "kestrel",
    version,
    about = "Kestrel: the quadrotor flight-control stack of Zhao et al. (IEEE TIE 2015)",
    after_help = "Exit codes: 0 success; 1 the run failed (a process died, a bound was broken); \
                  2 bad input (config or arguments), with the file, line and field named."
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// Help shared by the scenario arguments.
const CONFIG_HELP: &str = "Scenario config (TOML), e.g. config/case1.toml; docs/config.md lists every field";
const DURATION_HELP: &str =
    "Simulated seconds [default: the config's run.duration_s]; must exceed its run.window_start_s";
const JSON_HELP: &str = "Write the run object (docs/design.md §4) to this file";
const JUNIT_HELP: &str = "Write a JUnit XML report (one testcase per bound; for `up` also deadline misses, samples lost and faults) for CI";
const INSTANCE_HELP: &str = "Topology instance name (1..32 of A-Z a-z 0-9 -) [default: the one running]";

#[derive(Subcommand)]
enum LogCmd {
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

#[derive(Subcommand)]
enum SweepCmd {
    /// Combine the --out directories of one sweep's shards into the summary, results
    /// and figures a single run of the sweep gives.
    Merge {
        /// The shards' --out directories (each holds sweep.json and results.csv).
        #[arg(required = true, num_args = 1..)]
        dirs: Vec<PathBuf>,
        /// Directory for the merged results (created if missing).
        #[arg(long, default_value = "sweep-merged")]
        out: PathBuf,
    },
}

#[derive(clap::Args)]
struct SweepArgs {
    #[arg(required = true, help = CONFIG_HELP)]
    config: Option<PathBuf>,
    /// Runs in the whole sweep (≥ 1); run k draws from (the perturbation's seed, k).
    #[arg(long, required = true)]
    runs: Option<u64>,
    /// The perturbation file: which plant and IMU fields to draw, how (docs/config.md,
    /// "The perturbation file"; examples in config/sweeps/).
    #[arg(long, required = true)]
    perturb: Option<PathBuf>,
    /// Runs flown at once [default: every core].
    #[arg(long)]
    jobs: Option<usize>,
    /// Directory for results.csv, summary.json, sweep.json and the figures (created if missing).
    #[arg(long, default_value = "sweep-results")]
    out: PathBuf,
    /// Fly only the I-th (from 0) of N disjoint slices of the runs, e.g. 0/4, with the
    /// seeds the whole sweep has; `kestrel sweep merge` combines the slices.
    #[arg(long, value_parser = kestrel_tools::sweep::Shard::parse, value_name = "I/N")]
    shard: Option<kestrel_tools::sweep::Shard>,
    /// Fly nothing: write run K's full scenario to --out/run-K.toml (`kestrel sim` on
    /// it gives the run's state_hash).
    #[arg(long, value_name = "K")]
    write_config: Option<u64>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Fly a scenario in one process, deterministically.
    Sim {
        #[arg(help = CONFIG_HELP)]
        config: PathBuf,
        #[arg(long, help = DURATION_HELP)]
        duration: Option<f64>,
        #[arg(long, help = JSON_HELP)]
        json: Option<PathBuf>,
        #[arg(long, help = JUNIT_HELP)]
        junit: Option<PathBuf>,
    },
    /// Fly a scenario as five processes over iceoryx2 (plant, rig, position,
    /// attitude, logger), supervised.
    Up {
        #[arg(help = CONFIG_HELP)]
        config: PathBuf,
        /// lockstep (as fast as the chain, bit-exact with `sim`) or realtime (500 Hz
        /// deadlines) [default: the config's run.mode, lockstep if unset].
        #[arg(long, value_parser = kestrel_runtime::service::parse_mode)]
        mode: Option<kestrel_common::config::Mode>,
        #[arg(long, help = DURATION_HELP)]
        duration: Option<f64>,
        #[arg(long, help = JSON_HELP)]
        json: Option<PathBuf>,
        /// Record every topic to this MCAP file (open it in Foxglove); about 25 MB per
        /// simulated minute.
        #[arg(long)]
        log: Option<PathBuf>,
        /// Topology instance name (1..32 of A-Z a-z 0-9 -): keeps two topologies on
        /// one machine apart [default: k<pid>, printed at start].
        #[arg(long)]
        instance: Option<String>,
        #[arg(long, help = JUNIT_HELP)]
        junit: Option<PathBuf>,
        /// Serve the flight live to Foxglove (`kestrel bridge` beside the topology)
        /// on ADDR:PORT [default when given alone: 127.0.0.1:8765].
        #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1, default_missing_value = kestrel_bridge::DEFAULT_ADDR)]
        foxglove: Option<String>,
        /// Let --foxglove bind a non-loopback address (the protocol has no
        /// authentication: anyone who reaches it sees the flight).
        #[arg(long)]
        allow_remote: bool,
    },
    /// Serve a running topology live over the Foxglove WebSocket protocol: every
    /// logged topic (the log's schemas), /tf and /scene (the 3D view). Connect
    /// Foxglove to ws://ADDR:PORT and import config/foxglove-layout.json.
    Bridge {
        /// Where to listen [default: 127.0.0.1:8765, loopback only].
        #[arg(value_name = "ADDR:PORT", default_value = kestrel_bridge::DEFAULT_ADDR)]
        addr: String,
        #[arg(long, help = INSTANCE_HELP)]
        instance: Option<String>,
        /// The scenario the instance flies [default: the one its `kestrel up` was given].
        #[arg(long)]
        config: Option<PathBuf>,
        /// Bind a non-loopback address (the protocol has no authentication).
        #[arg(long)]
        allow_remote: bool,
        /// Write what the link did (clients, messages offered per topic, slow-client
        /// reports, peak memory) as JSON to this file at the end.
        #[arg(long)]
        json: Option<PathBuf>,
        /// End with the parent process (how `kestrel up --foxglove` starts it).
        #[arg(long, hide = true)]
        with_parent: bool,
    },
    /// Measure side by side: the lockstep topology against `kestrel sim`, and the
    /// realtime state→actuator latency against a raw iceoryx2 ping-pong.
    Bench {
        #[arg(default_value = "config/case1.toml", help = CONFIG_HELP)]
        config: PathBuf,
        /// Simulated seconds of the lockstep comparison (> 0).
        #[arg(long, default_value_t = 140.0)]
        lockstep_s: f64,
        /// Seconds of the realtime run, and of the ping-pong after it (> 0).
        #[arg(long, default_value_t = 10.0)]
        realtime_s: f64,
        /// Write the figures as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Instead: fly the lockstep topology with this build and with the `kestrel` in
        /// DIR (another build, e.g. before a change), alternately, and compare speeds.
        #[arg(long, value_name = "DIR")]
        against: Option<PathBuf>,
        /// With --against: runs of each build (≥ 1).
        #[arg(long, default_value_t = 5)]
        runs: u32,
        /// Instead: cost as the work grows: lockstep ticks/s of 1, 2 and 4 instances
        /// side by side, and the logger's CPU, MB/s and zstd ratio against one
        /// topology's data rate.
        #[arg(long, conflicts_with = "against")]
        scale: bool,
    },
    /// The run metrics and state_hash from a log alone (the log embeds its scenario).
    Report {
        /// An MCAP log written by `kestrel up --log`; after a logger restart, its
        /// segments in order (x.mcap x.1.mcap …), read as one.
        #[arg(required = true, num_args = 1..)]
        log: Vec<PathBuf>,
        #[arg(long, help = JSON_HELP)]
        json: Option<PathBuf>,
    },
    /// Feed a log's nav/position and imu/sample through today's position and attitude
    /// code in one process and compare its outputs with the logged ctrl/* samples, bit
    /// for bit; with --config, where a control change first diverges and by how much.
    Replay {
        /// An MCAP log written by `kestrel up --log`.
        log: PathBuf,
        /// A scenario whose gains and failsafe settings to replay with [default: the
        /// scenario the log embeds].
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, help = JSON_HELP)]
        json: Option<PathBuf>,
    },
    /// Check this machine's real-time readiness for a scenario: PREEMPT_RT, isolated
    /// CPUs, RT throttling, rlimits and capabilities, SMT, the IMU's IRQ. Prints pass /
    /// warn / fail with the fix for each; exits 0 when all pass, 1 otherwise.
    Doctor {
        /// The scenario to deploy (its [sched] CPUs and priorities are checked).
        #[arg(default_value = "config/case1.toml", help = CONFIG_HELP)]
        config: PathBuf,
        /// The IMU's serial device, e.g. /dev/ttyUSB0 (its IRQ affinity is checked).
        #[arg(long)]
        serial: Option<PathBuf>,
    },
    /// Work on a log file.
    Log {
        #[command(subcommand)]
        cmd: LogCmd,
    },
    /// The topics of a running topology: type, publishers, rate (like `ros2 topic hz`).
    Topics {
        #[arg(long, help = INSTANCE_HELP)]
        instance: Option<String>,
        /// Seconds to measure rates over (≥ 0.05).
        #[arg(long, default_value_t = 1.0)]
        window: f64,
        /// Refresh the tables every window until Ctrl-C or the instance ends (like
        /// PX4's `uorb top`).
        #[arg(long)]
        watch: bool,
    },
    /// A timing budget from a flight log: per service its worst-case response time
    /// (fixed-priority response-time analysis per CPU, on the log's measured cycle
    /// times), and the state → actuator chain bound against the tick, with the margin.
    Budget {
        /// A realtime flight's MCAP log (`kestrel up --mode realtime --log …`).
        log: PathBuf,
        /// The quantile of the measured compute times and release jitters that
        /// stands for the worst case: 1 (the max, a hard budget) or e.g. 0.999.
        #[arg(long, default_value_t = 1.0)]
        quantile: f64,
        #[arg(long, help = JSON_HELP)]
        json: Option<PathBuf>,
    },
    /// Arm the motors of a running instance (`motors.arming = "command"`): granted
    /// only when every preflight check passes (IMU fresh, roll and pitch within
    /// motors.arm_max_tilt_deg, every service running). Exit 0 armed, 1 refused.
    Arm {
        #[arg(long, help = INSTANCE_HELP)]
        instance: Option<String>,
    },
    /// Disarm the motors of a running instance: every motor to its minimum pulse at
    /// once. Exit 0 when disarmed.
    Disarm {
        #[arg(long, help = INSTANCE_HELP)]
        instance: Option<String>,
    },
    /// Print a topic's samples (like `ros2 topic echo`).
    Echo {
        /// A topic name, e.g. ctrl/actuator (`kestrel topics` lists them).
        topic: String,
        #[arg(long, help = INSTANCE_HELP)]
        instance: Option<String>,
        /// Seconds to listen (≥ 0.05).
        #[arg(long, default_value_t = 2.0)]
        window: f64,
        /// Print at most this many samples a second (0: every one).
        #[arg(long, visible_alias = "rate", default_value_t = 2.0)]
        hz: f64,
        /// One JSON object per line (for jq and scripts).
        #[arg(long)]
        json: bool,
        /// Print the first sample and stop (waits up to --window for it).
        #[arg(long)]
        once: bool,
    },
    /// PNG figures like the paper's Figs. 4–17 from a log.
    Plot {
        /// An MCAP log written by `kestrel up --log`.
        log: PathBuf,
        /// Directory for the figures (created if missing).
        #[arg(long)]
        out: PathBuf,
    },
    /// Wake-up latency, period jitter, compute time and slack to the deadline per
    /// service, from a log or (without LOG) from a live topology's diag/timing/*.
    Jitter {
        /// An MCAP log written by `kestrel up --log` [default: listen to the running topology].
        log: Option<PathBuf>,
        #[arg(long, help = INSTANCE_HELP)]
        instance: Option<String>,
        /// Live: seconds to listen (≥ 0.1).
        #[arg(long, default_value_t = 5.0)]
        window: f64,
        /// Also run a bare timer loop (and cyclictest, if installed) at the plant's CPU
        /// and priority, side by side.
        #[arg(long)]
        probe: bool,
        /// Probe length in seconds (0.1 to 60).
        #[arg(long, default_value_t = 4.0)]
        probe_s: f64,
        /// Write the report as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Per-hop and end-to-end latency distributions from a log.
    Latency {
        /// An MCAP log written by `kestrel up --log` (realtime logs say the most).
        log: PathBuf,
        /// Write the distributions as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// An Xsens MTi on a pseudo-terminal (or a Unix socket): XBus like the device,
    /// streaming at its configured rate; with --rig, the paper's ball-joint rig driven by the instance's
    /// ctrl/actuator (docs/design.md §6).
    #[command(name = "mti-emulator")]
    MtiEmulator {
        #[arg(long, help = CONFIG_HELP)]
        config: PathBuf,
        /// Report the emulated ball-joint rig (±40° roll/pitch, free yaw) driven by the
        /// ctrl/actuator of --instance, instead of a fixed attitude.
        #[arg(long)]
        rig: bool,
        /// The topology instance whose actuator commands drive the rig (--rig).
        #[arg(long)]
        instance: Option<String>,
        /// Create a symlink to the pty's slave here (removed on exit), a stable rig.port.
        #[arg(long)]
        link: Option<PathBuf>,
        /// Serve a Unix stream socket here instead of a pty (removed on exit): rig.port
        /// may name it, and no kernel worker stands between the device and the host.
        #[arg(long, conflicts_with = "link")]
        socket: Option<PathBuf>,
        /// Without --rig: the fixed attitude to report, Kestrel's η in degrees.
        #[arg(long, value_delimiter = ',', num_args = 3, default_values_t = [0.0, 0.0, 0.0], allow_negative_numbers = true)]
        attitude_deg: Vec<f64>,
        /// Line noise before every Nth MTData2 frame.
        #[arg(long)]
        garbage_every: Option<u64>,
        /// A bad checksum on every Nth frame.
        #[arg(long)]
        corrupt_every: Option<u64>,
        /// Every Nth frame in four pieces, 0.5 ms apart.
        #[arg(long)]
        split_every: Option<u64>,
        /// Stop streaming at run time S (--rig: the newest actuator command's tick time) or S seconds after our start.
        #[arg(long)]
        stop_after_s: Option<f64>,
        /// Close the pty (an unplug) at run time S (--rig) or S seconds after our start.
        #[arg(long)]
        close_after_s: Option<f64>,
        /// End after S seconds [default: on SIGTERM/SIGINT].
        #[arg(long)]
        duration_s: Option<f64>,
        /// Run the device loop at SCHED_FIFO priority P (1..=99), memory locked, as a
        /// real MTi keeps its own clock whatever the host's load [default: normal
        /// priority]. Below the flight services' priorities (74..80 by default), so
        /// it never delays them.
        #[arg(long, value_parser = clap::value_parser!(i32).range(1..=99))]
        priority: Option<i32>,
        /// With --rig: write the rig's true attitude error over the window (max per
        /// axis, deg) as JSON to this file at the end.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// A Monte Carlo robustness study: N perturbed runs of the single-process sim.
    ///
    /// Each run flies the scenario with the perturbation file's plant and IMU fields
    /// drawn from (its seed, the run) alone, on every core; prints the pass rate per
    /// bound, p50/p95/max of each error and the worst runs, and writes results.csv,
    /// summary.json, sweep.json and PNG figures into --out. Exits 0 when every run
    /// flew (the pass rates are the answer). `kestrel sweep merge DIR…` combines the
    /// --shard slices of one sweep.
    #[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
    Sweep {
        #[command(subcommand)]
        cmd: Option<SweepCmd>,
        #[command(flatten)]
        args: SweepArgs,
    },
    /// (internal) the echo side of `kestrel bench`'s ping-pong.
    #[command(name = "__pingpong-echo", hide = true)]
    PingpongEcho {
        #[arg(long)]
        instance: String,
        #[arg(long)]
        cpu: Option<usize>,
        #[arg(long)]
        priority: Option<i32>,
    },
    /// (internal) `kestrel bench`'s Foxglove client that subscribes to everything and
    /// reads nothing, for SECONDS.
    #[command(name = "__stalled-client", hide = true)]
    StalledClient { addr: std::net::SocketAddr, seconds: f64 },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Sweep { cmd: Some(SweepCmd::Merge { dirs, out }), .. } => sweep_merge(&dirs, &out),
        Cmd::Sweep { cmd: None, args } => sweep(args),
        Cmd::Sim { config, duration, json, junit } => sim(&config, duration, json.as_deref(), junit.as_deref()),
        Cmd::Up { config, mode, duration, json, log, instance, junit, foxglove, allow_remote } => {
            let foxglove = match foxglove.map(|a| kestrel_bridge::parse_addr(&a, allow_remote)).transpose() {
                Ok(a) => a,
                Err(e) => {
                    eprintln!("error: argument `--foxglove`: {e}");
                    return ExitCode::from(2);
                }
            };
            up(config, mode, duration, json, log, instance, junit, foxglove)
        }
        Cmd::Bridge { addr, instance, config, allow_remote, json, with_parent } => {
            bridge(&addr, instance, config, allow_remote, json, with_parent)
        }
        Cmd::Bench { config, lockstep_s, realtime_s, json, against, runs, scale } => {
            let cfg = match load(&config, None) {
                Ok(c) => c,
                Err(code) => return code,
            };
            if !(lockstep_s > 0.0 && realtime_s > 0.0) || runs == 0 {
                eprintln!("error: --lockstep-s and --realtime-s must be > 0, --runs ≥ 1");
                return ExitCode::from(2);
            }
            use kestrel_tools::bench::{self, Measured};
            let result = match &against {
                Some(dir) => bench::against(&config, dir, runs, lockstep_s).map(Measured::Against),
                None if scale => bench::scale(&config, lockstep_s).map(Measured::Scale),
                None => bench::bench(&config, &cfg, lockstep_s, realtime_s).map(|b| Measured::Bench(Box::new(b))),
            };
            match result {
                Ok(v) => {
                    print!("{}", v.human());
                    if let Some(j) = json {
                        if let Err(e) = std::fs::write(&j, serde_json::to_string_pretty(&v).unwrap_or_default()) {
                            eprintln!("error: cannot write {}: {e}", j.display());
                            return ExitCode::from(2);
                        }
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("bench failed: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Cmd::Report { log, json } => match kestrel_flightlog::LogContents::load_segments(&log) {
            Ok(c) => report(&log[0], &c, json.as_deref()),
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Cmd::Replay { log, config, json } => {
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
        Cmd::Log { cmd: LogCmd::Recover { log, output } } => {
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
        Cmd::Doctor { config, serial } => {
            let cfg = match load(&config, None) {
                Ok(c) => c,
                Err(code) => return code,
            };
            let inputs = kestrel_tools::doctor_inputs(&cfg, serial);
            let results = kestrel_doctor::doctor(&inputs);
            print!("{}", kestrel_doctor::render_table(&results));
            ExitCode::from(kestrel_doctor::exit_code(&results) as u8)
        }
        Cmd::Budget { log, quantile, json } => {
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
        Cmd::Arm { instance } => arm_cmd(instance, kestrel_common::samples::ArmCommand::Arm),
        Cmd::Disarm { instance } => arm_cmd(instance, kestrel_common::samples::ArmCommand::Disarm),
        Cmd::Topics { instance, window, watch: true } => match kestrel_tools::introspect::pick_instance(instance) {
            Ok(i) => match kestrel_tools::introspect::watch_tables(&i, std::time::Duration::from_secs_f64(window.max(0.05))) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("error: {e}");
                    e.exit_code()
                }
            },
            Err(e) => {
                eprintln!("error: {e}");
                e.exit_code()
            }
        },
        Cmd::Topics { instance, window, watch: false } => {
            let r = kestrel_tools::introspect::pick_instance(instance).and_then(|i| {
                kestrel_tools::introspect::topics(&i, std::time::Duration::from_secs_f64(window.max(0.05))).map(|t| (i, t))
            });
            match r {
                Ok((inst, t)) => {
                    use std::io::Write;
                    // A closed pipe (`| head`) just ends the output.
                    let _ = write!(std::io::stdout(), "{}", kestrel_tools::introspect::human_topics(&t));
                    // The services' own account, live: state and the faults block.
                    if let Ok(st) = kestrel_tools::introspect::service_statuses(&inst, std::time::Duration::from_millis(1100)) {
                        let _ = write!(std::io::stdout(), "\n{}", kestrel_tools::introspect::human_services(&st));
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    e.exit_code()
                }
            }
        }
        Cmd::Echo { topic, instance, window, hz, json, once } => {
            // A wrong topic is bad input whether or not anything is flying.
            let r = kestrel_tools::introspect::known_topic(&topic).and_then(|_| kestrel_tools::introspect::pick_instance(instance)).and_then(|i| {
                let fmt = kestrel_tools::introspect::EchoFormat { max_hz: hz, json, once };
                kestrel_tools::introspect::echo(&i, &topic, std::time::Duration::from_secs_f64(window.max(0.05)), fmt)
            });
            match r {
                Ok(t) if once && t.count == 0 => {
                    eprintln!("error: no sample on {} within {window} s", t.topic);
                    ExitCode::from(1)
                }
                Ok(t) => {
                    if !once {
                        eprintln!("{}: {} samples at {:.1} Hz from {} publisher(s)", t.topic, t.count, t.rate_hz, t.publishers);
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    e.exit_code()
                }
            }
        }
        Cmd::Plot { log, out } => match kestrel_tools::plot::plot(&log, &out) {
            Ok(files) => {
                for f in files {
                    println!("{}", f.display());
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Cmd::Jitter { log, instance, window, probe, probe_s, json } => jitter(log, instance, window, probe, probe_s, json),
        Cmd::Latency { log, json } => match kestrel_flightlog::LogContents::load(&log) {
            Ok(c) => {
                let r = kestrel_tools::jitter::analyze_latency(&c.timing);
                print!("{}", r.human());
                write_value(json.as_deref(), &serde_json::to_value(&r).unwrap_or_default())
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Cmd::MtiEmulator { config, rig, instance, link, socket, attitude_deg, garbage_every, corrupt_every, split_every, stop_after_s, close_after_s, duration_s, priority, json } => {
            let cfg = match Config::load(&config) {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            let attitude_deg = [attitude_deg[0], attitude_deg[1], attitude_deg[2]];
            let opts = kestrel_tools::mti_emulator::EmulatorOptions {
                config, rig, instance, link, socket, attitude_deg, garbage_every, corrupt_every, split_every, stop_after_s, close_after_s, duration_s, priority,
            };
            match kestrel_tools::mti_emulator::run(&opts, &cfg) {
                Ok(r) => {
                    eprint!("{}", r.human());
                    if r.truth_err_samples > 0 {
                        let v = kestrel_tools::summary::RigTruth { att_err_max_deg: r.truth_err_max_deg, samples: r.truth_err_samples };
                        return write_value(json.as_deref(), &v);
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    e.exit_code()
                }
            }
        }
        Cmd::StalledClient { addr, seconds } => {
            let c = kestrel_tools::stalled_client::StalledClient::start(addr);
            std::thread::sleep(std::time::Duration::from_secs_f64(seconds.max(0.0)));
            match c.finish() {
                Ok(n) => {
                    println!("subscribed to {n} channels and read nothing");
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Cmd::PingpongEcho { instance, cpu, priority } => match kestrel_tools::bench::pingpong_echo(&instance, cpu, priority) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("echo: {e}");
                ExitCode::from(1)
            }
        },
    }
}

/// `kestrel arm` / `kestrel disarm`: the attitude loop's answer, exit 0 when granted.
fn arm_cmd(instance: Option<String>, command: kestrel_common::samples::ArmCommand) -> ExitCode {
    let r = kestrel_tools::introspect::pick_instance(instance)
        .and_then(|i| kestrel_tools::arm::request(&i, command, std::time::Duration::from_millis(1000)));
    match r {
        Ok(a) => {
            print!("{}", a.human(command));
            if a.granted() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    }
}

fn load(path: &std::path::Path, duration: Option<f64>) -> Result<Config, ExitCode> {
    let mut cfg = Config::load(path).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(2)
    })?;
    if let Some(d) = duration {
        let max = kestrel_common::config::MAX_DURATION_S;
        if !(d > cfg.run.window_start_s && d <= max) {
            eprintln!(
                "error: argument `--duration {d}`: must exceed run.window_start_s = {} s of {} and be ≤ {max} s",
                cfg.run.window_start_s,
                path.display()
            );
            return Err(ExitCode::from(2));
        }
        cfg.run.duration_s = d;
    }
    // The reference is flown on paper first: a path that overflows or leaves the
    // position box is a config error, named, before anything starts.
    let r = &cfg.run;
    if let Err(p) = kestrel_common::reference::check_path(&cfg.reference, r.duration_s, r.dt_s, cfg.failsafe.position_box_m) {
        eprintln!("error: {}", kestrel_common::config::ConfigError::at_field(path, &p.field, p.message));
        return Err(ExitCode::from(2));
    }
    Ok(cfg)
}

/// An output file named on the command line must be writable before anything runs
/// (a flight that cannot report is found out at once, not after it flew). Nothing is
/// left behind by the check.
fn check_writable(flag: &str, path: Option<&std::path::Path>) -> Result<(), ExitCode> {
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
            eprintln!("error: argument `{flag} {}`: cannot write it: {e}", p.display());
            Err(ExitCode::from(2))
        }
    }
}

/// The run object of a run that produced no figures: what ran, and why it failed.
/// The run object of a run that failed before it had figures.
#[derive(serde::Serialize)]
struct RunFailure<'a> {
    scenario: &'a str,
    controller: &'static str,
    mode: &'static str,
    error: &'a str,
}

/// `kestrel jitter`'s `--json`: the log's (or instance's) timing, the bare loop beside it.
#[derive(Default, serde::Serialize)]
struct JitterOutput {
    #[serde(skip_serializing_if = "Option::is_none")]
    jitter: Option<kestrel_tools::jitter::JitterReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    probe: Option<kestrel_tools::jitter::SideBySide>,
    #[serde(skip_serializing_if = "Option::is_none")]
    same_window: Option<kestrel_tools::jitter::SameWindow>,
}

fn write_failure_json(j: Option<&std::path::Path>, cfg: &Config, error: &str) {
    if let Some(j) = j {
        let v = RunFailure { scenario: &cfg.scenario, controller: cfg.controller.as_str(), mode: cfg.run.mode.as_str(), error };
        if let Err(e) = std::fs::write(j, serde_json::to_string_pretty(&v).unwrap_or_default() + "\n") {
            eprintln!("error: cannot write {}: {e}", j.display());
        }
    }
}

fn write_json<T: serde::Serialize>(j: Option<&std::path::Path>, summary: &T) -> Result<(), ExitCode> {
    if let Some(j) = j {
        let text = serde_json::to_string_pretty(summary).expect("summary serialises");
        if let Err(e) = std::fs::write(j, text + "\n") {
            eprintln!("error: cannot write {}: {e}", j.display());
            return Err(ExitCode::from(2));
        }
    }
    Ok(())
}

fn write_value<T: serde::Serialize>(j: Option<&std::path::Path>, v: &T) -> ExitCode {
    if let Some(j) = j {
        if let Err(e) = std::fs::write(j, serde_json::to_string_pretty(v).unwrap_or_default() + "\n") {
            eprintln!("error: cannot write {}: {e}", j.display());
            return ExitCode::from(2);
        }
    }
    ExitCode::SUCCESS
}

fn jitter(
    log: Option<PathBuf>,
    instance: Option<String>,
    window: f64,
    probe: bool,
    probe_s: f64,
    json: Option<PathBuf>,
) -> ExitCode {
    use kestrel_tools::jitter;
    // Live with --probe: the bare loop runs *during* the flight, in the same windows.
    if probe && log.is_none() {
        if let Ok(inst) = kestrel_tools::introspect::pick_instance(instance.clone()) {
            return jitter_same_window(&inst, window, json);
        }
    }
    // The timing streams, the tick period and the plant's scheduling; None: nothing
    // to report on (only the probe runs).
    let mut realtime_log = false;
    let source = match &log {
        Some(l) => match kestrel_flightlog::LogContents::load(l) {
            Ok(c) => {
                realtime_log = c.mode == kestrel_common::config::Mode::Realtime.as_str();
                if !realtime_log {
                    println!("note: a {} log: nothing slept on a deadline, so wake-up and period figures describe the lockstep chain, not 500 Hz timing", c.mode);
                }
                Some((c.timing, c.cfg.dt_ns(), c.cfg.sched.plant.clone()))
            }
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
        },
        None => {
            let r = kestrel_tools::introspect::pick_instance(instance.clone())
                .and_then(|i| kestrel_tools::introspect::collect_timing(&i, std::time::Duration::from_secs_f64(window.max(0.1))));
            match r {
                // Live: the tick period from the plant's own stamps; the default scheduling.
                Ok(t) => {
                    let dt = kestrel_tools::introspect::tick_period_ns(&t).unwrap_or(2_000_000);
                    Some((t, dt, kestrel_common::config::SchedConfig::default().plant))
                }
                // `--probe` alone measures the machine's floor: no topology needed.
                Err(_) if probe && instance.is_none() => {
                    println!("no topology is running: the probe alone measures this machine's floor");
                    None
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    return e.exit_code();
                }
            }
        }
    };
    let mut v = JitterOutput::default();
    let lockstep_log = log.is_some() && source.is_some() && !realtime_log;
    let (dt, plant_sched, report) = match source {
        Some((timing, dt, sched)) => {
            let report = jitter::analyze_timing(&timing, dt);
            print!("{}", report.human());
            println!("{}", jitter::text_histogram(&timing, 10, 2000));
            v.jitter = Some(report.clone());
            (dt, sched, Some(report))
        }
        None => (2_000_000, kestrel_common::config::SchedConfig::default().plant, None),
    };
    if probe {
        let s = &plant_sched;
        let cpu = match &s.cpu {
            kestrel_common::config::CpuSel::Index(c) => Some(*c),
            kestrel_common::config::CpuSel::Name(_) => Some(kestrel_runtime::service::auto_cpu_of(kestrel_common::samples::ServiceKind::Plant)),
        };
        let cycles = ((probe_s.clamp(0.1, 60.0) * 1e9) as u64 / dt).max(1);
        if log.is_some() {
            println!("note: the log's flight is over, so the bare loop runs now, not in its windows; `kestrel jitter --probe` on a flying instance compares them window by window");
        }
        // A lockstep log's loops never slept on a timer: beside a bare timer loop they
        // would compare nothing.
        let beside = if lockstep_log { None } else { report.as_ref() };
        let side = jitter::probe_side_by_side(cpu, s.priority, dt, cycles, beside);
        print!("{}", side.human());
        v.probe = Some(side);
    }
    write_value(json.as_deref(), &v)
}

/// `kestrel jitter --probe` on a flying instance: the plant's timer wake-ups and a
/// bare timer loop on the plant's CPU (below every real-time service, half a tick
/// out of phase), with cyclictest when installed, in the same 1 s windows.
fn jitter_same_window(instance: &str, window: f64, json: Option<PathBuf>) -> ExitCode {
    use kestrel_common::samples::ServiceKind;
    // The instance's own scheduling (the scenario its launcher recorded), else the
    // defaults.
    let sched = launcher::instance_scenario(instance)
        .ok()
        .and_then(|p| Config::load(&p).ok())
        .map_or_else(kestrel_common::config::SchedConfig::default, |c| c.sched);
    let cpu = match &sched.plant.cpu {
        kestrel_common::config::CpuSel::Index(c) => Some(*c),
        kestrel_common::config::CpuSel::Name(_) => Some(kestrel_runtime::service::auto_cpu_of(ServiceKind::Plant)),
    };
    let below = kestrel_tools::jitter::priority_below(ServiceKind::REALTIME.iter().filter_map(|k| sched.of(*k).priority).min());
    let listen = std::time::Duration::from_secs_f64(window.clamp(1.0, 60.0));
    match kestrel_tools::jitter::same_window(instance, listen, std::time::Duration::from_secs(1), cpu, below) {
        Ok((timing, same)) => {
            let dt = kestrel_tools::introspect::tick_period_ns(&timing).unwrap_or(2_000_000);
            let report = kestrel_tools::jitter::analyze_timing(&timing, dt);
            print!("{}", report.human());
            print!("{}", same.human());
            let v = JitterOutput { jitter: Some(report), probe: None, same_window: Some(same) };
            write_value(json.as_deref(), &v)
        }
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    }
}

fn verdict(cfg: &Config, summary: &RunSummary) -> ExitCode {
    let broken = summary.violations(cfg);
    if broken.is_empty() {
        ExitCode::SUCCESS
    } else {
        for b in &broken {
            eprintln!("bound broken: {b}");
        }
        ExitCode::from(1)
    }
}

/// `kestrel report`: the metrics a log gives, the window they cover, the verdicts.
/// Exit 1 when a bound broke, the log is cut short, or no tick is in the window.
fn report(path: &std::path::Path, c: &kestrel_flightlog::LogContents, json: Option<&std::path::Path>) -> ExitCode {
    let s = kestrel_tools::report::summarize(c);
    let w = kestrel_tools::report::window(c);
    let dt = c.cfg.run.dt_s;
    match w.ticks {
        Some((a, b)) => println!(
            "{}: ticks {a}..{b} (t = {:.3} to {:.3} s); the metrics are over {} ticks at t ≥ {} s",
            path.display(),
            a as f64 * dt,
            b as f64 * dt,
            w.metric_ticks,
            c.cfg.run.window_start_s
        ),
        None => println!("{}: no plant/truth sample in the log", path.display()),
    }
    if c.segments.len() > 1 {
        for seg in &c.segments {
            let span = seg.ticks.map_or("no plant tick".to_string(), |(a, b)| format!("ticks {a}..{b}"));
            let how = if seg.complete { "complete" } else { "cut short (its logger died)" };
            println!("  segment {}: {span}, {how}", seg.path);
        }
    }
    for (a, b) in c.gaps() {
        println!(
            "  gap: ticks {a}..{b} ({} ticks, {:.3} s) are in no segment: nothing was logged while the logger was down",
            b - a + 1,
            (b - a + 1) as f64 * dt
        );
    }
    print!("{}", s.human(&c.cfg));
    if let Err(code) = write_json(json, &s) {
        return code;
    }
    let mut failed = false;
    if !c.complete {
        eprintln!("log incomplete: its writer did not finish it (killed?); read up to its last whole chunk");
        failed = true;
    }
    if w.metric_ticks == 0 {
        eprintln!(
            "no tick of the log is in the metrics window t ≥ {} s: the errors above describe nothing",
            c.cfg.run.window_start_s
        );
        return ExitCode::from(1);
    }
    if verdict(&c.cfg, &s) != ExitCode::SUCCESS {
        failed = true;
    }
    if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}

/// Where `--log` wrote, how big it is, and whether it is whole.
fn print_log_line(path: &std::path::Path, summary: &RunSummary) {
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

/// `kestrel bridge`: attach the ground link to a running instance.
fn bridge(addr: &str, instance: Option<String>, config: Option<PathBuf>, allow_remote: bool, json: Option<PathBuf>, with_parent: bool) -> ExitCode {
    if with_parent {
        kestrel_runtime::rt::die_with_parent();
    }
    let addr = match kestrel_bridge::parse_addr(addr, allow_remote) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: argument `ADDR:PORT`: {e}");
            return ExitCode::from(2);
        }
    };
    if let Err(code) = check_writable("--json", json.as_deref()) {
        return code;
    }
    let instance = match kestrel_tools::introspect::pick_instance(instance) {
        Ok(i) => i,
        Err(e) => {
            eprintln!("error: {e}");
            return e.exit_code();
        }
    };
    let config = match config.map_or_else(|| launcher::instance_scenario(&instance), Ok) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}; name it with --config");
            return ExitCode::from(2);
        }
    };
    let cfg = match load(&config, None) {
        Ok(c) => c,
        Err(code) => return code,
    };
    match kestrel_bridge::run(&kestrel_bridge::BridgeOptions { instance, cfg, addr, json }) {
        Ok(r) => {
            eprintln!("{}", kestrel_bridge::link::human(&r));
            ExitCode::SUCCESS
        }
        Err(kestrel_bridge::link::BridgeError::Input(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
        Err(kestrel_bridge::link::BridgeError::Failed(e)) => {
            eprintln!("kestrel bridge failed: {e}");
            ExitCode::from(1)
        }
    }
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
    foxglove: Option<std::net::SocketAddr>,
) -> ExitCode {
    let mut cfg = match load(&config, duration) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if let Some(m) = mode {
        cfg.run.mode = m;
    }
    if let Err(code) = check_writable("--json", json.as_deref())
        .and_then(|_| check_writable("--log", log.as_deref()))
        .and_then(|_| check_writable("--junit", junit.as_deref()))
    {
        return code;
    }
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
            eprintln!("error: {msg}");
            return ExitCode::from(2);
        }
    }
    let suite = format!("kestrel up {}", cfg.scenario);
    let opts = UpOptions { config, mode, duration, instance, log, foxglove, ready_timeout: std::time::Duration::from_secs(20) };
    match launcher::up(&opts, &cfg) {
        Ok(summary) => {
            print!("{}", summary.human(&cfg));
            if let Some(l) = &opts.log {
                print_log_line(l, &summary);
            }
            if let Err(c) = write_json(json.as_deref(), &summary) {
                return c;
            }
            if let Err(c) = write_text("--junit", junit.as_deref(), &kestrel_tools::junit::junit_xml(&suite, &cfg, &summary)) {
                return c;
            }
            verdict(&cfg, &summary)
        }
        Err(UpError::Input(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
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
            eprintln!("run failed: {msg}");
            ExitCode::from(1)
        }
    }
}

fn sim(path: &std::path::Path, duration: Option<f64>, json: Option<&std::path::Path>, junit: Option<&std::path::Path>) -> ExitCode {
    let cfg = match load(path, duration) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if let Err(code) = check_writable("--json", json).and_then(|_| check_writable("--junit", junit)) {
        return code;
    }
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
    if let Err(c) = write_json(json, &summary) {
        return c;
    }
    let suite = format!("kestrel sim {}", cfg.scenario);
    if let Err(c) = write_text("--junit", junit, &kestrel_tools::junit::junit_xml(&suite, &cfg, &summary)) {
        return c;
    }
    verdict(&cfg, &summary)
}

/// Write a report file named on the command line (checked writable before the run).
fn write_text(flag: &str, path: Option<&std::path::Path>, text: &str) -> Result<(), ExitCode> {
    let Some(p) = path else { return Ok(()) };
    std::fs::write(p, text).map_err(|e| {
        eprintln!("error: {flag} {}: {e}", p.display());
        ExitCode::from(1)
    })
}

/// `kestrel sweep`: fly the runs (or one slice), write the results, print the table.
fn sweep(a: SweepArgs) -> ExitCode {
    use kestrel_tools::sweep::{Progress, Sweep, SweepError};
    let (Some(config), Some(runs), Some(perturb)) = (a.config, a.runs, a.perturb) else {
        eprintln!("error: kestrel sweep needs CONFIG, --runs and --perturb");
        return ExitCode::from(2);
    };
    let mut cfg = match load(&config, None) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if kestrel_tools::sim::all_emulated(&mut cfg) {
        println!("note: a sweep flies in one process, with no serial IMU: this HILS scenario flies all emulated");
    }
    if !cfg.fault.is_empty() {
        println!("note: the scenario's [[fault]] entries act in `kestrel up`, not in a sweep");
    }
    let code = |e: SweepError| {
        eprintln!("error: {e}");
        ExitCode::from(match e {
            SweepError::Input(_) => 2,
            SweepError::Failed(_) => 1,
        })
    };
    let mut sw = match Sweep::new(cfg, &config, &perturb, runs) {
        Ok(s) => s,
        Err(e) => return code(e),
    };
    sw.plan.shard = a.shard;
    if let Some(k) = a.write_config {
        if k >= runs {
            eprintln!("error: argument `--write-config {k}`: the sweep has runs 0..{runs}");
            return ExitCode::from(2);
        }
        let text = match sw.run_config_file(k) {
            Ok(t) => t,
            Err(e) => return code(e),
        };
        let path = a.out.join(format!("run-{k}.toml"));
        if let Err(e) = std::fs::create_dir_all(&a.out).and_then(|_| std::fs::write(&path, text)) {
            eprintln!("error: cannot write {}: {e}", path.display());
            return ExitCode::from(1);
        }
        println!("{}: run {k}'s scenario; fly it alone with: kestrel sim {}", path.display(), path.display());
        return ExitCode::SUCCESS;
    }
    if let Err(e) = std::fs::create_dir_all(&a.out) {
        eprintln!("error: argument `--out {}`: cannot create it: {e}", a.out.display());
        return ExitCode::from(2);
    }
    let jobs = match a.jobs {
        Some(0) => {
            eprintln!("error: argument `--jobs 0`: at least one");
            return ExitCode::from(2);
        }
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let range = a.shard.map_or(0..runs, |s| s.range(runs));
    let t0 = std::time::Instant::now();
    let mut progress = Progress::new();
    let records = match sw.fly_range(range.clone(), jobs, |done, total| progress.update(done, total)) {
        Ok(r) => r,
        Err(e) => return code(e),
    };
    let wall_s = t0.elapsed().as_secs_f64();
    match kestrel_tools::sweep::write_outputs(&sw, &records, &a.out) {
        Ok((summary, figures)) => {
            print!("{}", summary.human());
            let sim_s = records.len() as f64 * sw.base.run.duration_s;
            println!(
                "flown: runs {}..{} ({} × {} s simulated) in {wall_s:.1} s wall on {jobs} jobs ({:.1} runs/s, {:.0}× real time in all)",
                range.start,
                range.end,
                records.len(),
                sw.base.run.duration_s,
                records.len() as f64 / wall_s.max(1e-9),
                sim_s / wall_s.max(1e-9)
            );
            println!("wrote {}/{{results.csv, summary.json, sweep.json}} and {} figures", a.out.display(), figures.len());
            ExitCode::SUCCESS
        }
        Err(e) => code(e),
    }
}

/// `kestrel sweep merge`: the shards as one sweep.
fn sweep_merge(dirs: &[PathBuf], out: &std::path::Path) -> ExitCode {
    use kestrel_tools::sweep::SweepError;
    let result = kestrel_tools::sweep::merge(dirs).and_then(|(sw, records)| kestrel_tools::sweep::write_outputs(&sw, &records, out));
    match result {
        Ok((summary, figures)) => {
            print!("{}", summary.human());
            println!("merged {} directories; wrote {}/{{results.csv, summary.json, sweep.json}} and {} figures", dirs.len(), out.display(), figures.len());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(match e {
                SweepError::Input(_) => 2,
                SweepError::Failed(_) => 1,
            })
        }
    }
}
