//! `kestrel`: the command line (docs/design.md §4 is its contract: subcommands, exit
//! codes 0 / 1 / 2, the `--json` run object).

mod cmd;

use clap::{Parser, Subcommand};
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

#[derive(Subcommand)]
enum Cmd {
    /// Fly a scenario in one process, deterministically.
    Sim(cmd::sim::Args),
    /// Fly a scenario as five processes over iceoryx2 (plant, rig, position,
    /// attitude, logger), supervised.
    Up(cmd::up::Args),
    /// Serve a running topology live over the Foxglove WebSocket protocol: every
    /// logged topic (the log's schemas), /tf and /scene (the 3D view). Connect
    /// Foxglove to ws://ADDR:PORT and import config/foxglove-layout.json. With
    /// --flightgear and --kml, FlightGear's native FDM and a live KML file too.
    Bridge(cmd::bridge::Args),
    /// Replay a log to FlightGear as its native FDM packet (UDP), at the flight's
    /// own pace or --speed times it: `fgfs --fdm=null
    /// --native-fdm=socket,in,60,,5500,udp` shows the quadrotor fly.
    Flightgear(cmd::flightgear::Args),
    /// A log as a Google Earth KML 2.2 document: the flown path as a gx:Track (time,
    /// absolute position, heading/tilt/roll), the reference path, placemarks at the
    /// start, the end and every failsafe entry.
    Kml(cmd::kml::Args),
    /// Measure side by side: the lockstep topology against `kestrel sim`, and the
    /// realtime state→actuator latency against a raw iceoryx2 ping-pong.
    Bench(cmd::bench::Args),
    /// The run metrics and state_hash from a log alone (the log embeds its scenario).
    Report(cmd::report::Args),
    /// Feed a log's nav/position and imu/sample through today's position and attitude
    /// code in one process and compare its outputs with the logged ctrl/* samples, bit
    /// for bit; with --config, where a control change first diverges and by how much.
    Replay(cmd::replay::Args),
    /// Check this machine's real-time readiness for a scenario: PREEMPT_RT, isolated
    /// CPUs, RT throttling, rlimits and capabilities, SMT, the IMU's IRQ. Prints pass /
    /// warn / fail with the fix for each; exits 0 when all pass, 1 otherwise.
    Doctor(cmd::doctor::Args),
    /// Work on a log file.
    Log(cmd::log::Args),
    /// The topics of a running topology: type, publishers, rate (like `ros2 topic hz`).
    Topics(cmd::topics::Args),
    /// A timing budget from a flight log: per service its worst-case response time
    /// (fixed-priority response-time analysis per CPU, on the log's measured cycle
    /// times), and the state → actuator chain bound against the tick, with the margin.
    Budget(cmd::budget::Args),
    /// Arm the motors of a running instance (`motors.arming = "command"`): granted
    /// only when every preflight check passes (IMU fresh, roll and pitch within
    /// motors.arm_max_tilt_deg, every service running). Exit 0 armed, 1 refused.
    Arm(cmd::arm::Args),
    /// Disarm the motors of a running instance: every motor to its minimum pulse at
    /// once. Exit 0 when disarmed.
    Disarm(cmd::disarm::Args),
    /// Print a topic's samples (like `ros2 topic echo`).
    Echo(cmd::echo::Args),
    /// PNG figures from a log: those the paper draws for its case (Figs. 4–9 from a
    /// case-1 log, 10–11 from case 2, 12–17 from case 3), the rotor forces and the x–y
    /// path; the errors with their bounds and the metrics window, ŝ with the true K.
    Plot(cmd::plot::Args),
    /// Wake-up latency, period jitter, compute time and slack to the deadline per
    /// service, from a log or (without LOG) from a live topology's diag/timing/*.
    Jitter(cmd::jitter::Args),
    /// Per-hop and end-to-end latency distributions from a log.
    Latency(cmd::latency::Args),
    /// An Xsens MTi on a pseudo-terminal (or a Unix socket): XBus like the device,
    /// streaming at its configured rate; with --rig, the paper's ball-joint rig driven by the instance's
    /// ctrl/actuator (docs/design.md §6).
    #[command(name = "mti-emulator")]
    MtiEmulator(cmd::mti_emulator::Args),
    /// A Monte Carlo robustness study: N perturbed runs of the single-process sim.
    ///
    /// Each run flies the scenario with the perturbation file's plant and IMU fields
    /// drawn from (its seed, the run) alone, on every core; prints the pass rate per
    /// bound, p50/p95/max of each error and the worst runs, and writes results.csv,
    /// summary.json, sweep.json and PNG figures into --out. Exits 0 when every run
    /// flew (the pass rates are the answer). `kestrel sweep merge DIR…` combines the
    /// --shard slices of one sweep.
    Sweep(cmd::sweep::Args),
    /// Search a law's gains with CMA-ES on a scenario (case 1, nominal, by default the
    /// one to tune on): every law under the same flight budget and the same objective,
    /// J = ‖pos_rms‖/0.1 m + ‖att_rms‖/0.5° + 10 · the share of clipped ticks + the
    /// bounds broken, over the scenario's window. Prints the start's and the tuned
    /// score and writes a gains file a scenario takes with `gains = "FILE"`; a seed
    /// gives its gains back exactly.
    Tune(cmd::tune::Args),
    /// Several laws over the same runs of one sweep, side by side: per law the pass
    /// rate of every bound, p50/p95/max of the worst-axis position and attitude errors,
    /// the effort (∫‖M‖dt, thrust over hover, clipped ticks) and one step's compute
    /// time; writes compare.md, compare.json and compare.png (the CDFs of every law on
    /// one axis) into --out.
    Compare(cmd::compare::Args),
    /// A realtime chaos run: a seeded schedule of faults, one at a time (nan, inf,
    /// range, stale and drop on every input topic, a SIGSTOP of any service for 1 ms
    /// to 2 s, a SIGKILL of the logger), with the invariants checked: each fault
    /// caught by its watchdog within its tick budget, the normal law back in time, no
    /// process dead but the logger the schedule kills, the log whole and accounted,
    /// memory and descriptors flat, nothing left behind. Prints a table per fault
    /// kind; exits 1 naming any invariant broken.
    Soak(cmd::soak::Args),
    /// (internal) the echo side of `kestrel bench`'s ping-pong.
    #[command(name = "__pingpong-echo", hide = true)]
    PingpongEcho(cmd::pingpong_echo::Args),
    /// (internal) `kestrel bench`'s Foxglove client that subscribes to everything and
    /// reads nothing, for SECONDS.
    #[command(name = "__stalled-client", hide = true)]
    StalledClient(cmd::stalled_client::Args),
}

fn main() -> ExitCode {
    let outcome = match Cli::parse().cmd {
        Cmd::Sim(a) => cmd::sim::run(a),
        Cmd::Up(a) => cmd::up::run(a),
        Cmd::Bridge(a) => cmd::bridge::run(a),
        Cmd::Flightgear(a) => cmd::flightgear::run(a),
        Cmd::Kml(a) => cmd::kml::run(a),
        Cmd::Bench(a) => cmd::bench::run(a),
        Cmd::Report(a) => cmd::report::run(a),
        Cmd::Replay(a) => cmd::replay::run(a),
        Cmd::Doctor(a) => cmd::doctor::run(a),
        Cmd::Log(a) => cmd::log::run(a),
        Cmd::Topics(a) => cmd::topics::run(a),
        Cmd::Budget(a) => cmd::budget::run(a),
        Cmd::Arm(a) => cmd::arm::run(a),
        Cmd::Disarm(a) => cmd::disarm::run(a),
        Cmd::Echo(a) => cmd::echo::run(a),
        Cmd::Plot(a) => cmd::plot::run(a),
        Cmd::Jitter(a) => cmd::jitter::run(a),
        Cmd::Latency(a) => cmd::latency::run(a),
        Cmd::MtiEmulator(a) => cmd::mti_emulator::run(a),
        Cmd::Sweep(a) => cmd::sweep::run(a),
        Cmd::Tune(a) => cmd::tune::run(a),
        Cmd::Compare(a) => cmd::compare::run(a),
        Cmd::Soak(a) => cmd::soak::run(a),
        Cmd::PingpongEcho(a) => cmd::pingpong_echo::run(a),
        Cmd::StalledClient(a) => cmd::stalled_client::run(a),
    };
    // The one place an outcome becomes an exit code.
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if let Some(m) = e.message() {
                eprintln!("error: {m}");
            }
            e.exit_code()
        }
    }
}
