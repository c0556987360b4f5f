//! `kestrel flightgear`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// An MCAP log written by `kestrel up --log`; after a logger restart, its
    /// segments in order (x.mcap x.1.mcap …), read as one.
    #[arg(required = true, num_args = 1..)]
    pub log: Vec<PathBuf>,
    /// Where FlightGear listens (`fgfs --fdm=null --native-fdm=socket,in,60,,PORT,udp`).
    #[arg(long, value_name = "HOST:PORT", default_value = kestrel_bridge::DEFAULT_FLIGHTGEAR_ADDR)]
    pub to: String,
    /// Replay this many times as fast as the flight flew (0.001 to 10000).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Send to a non-loopback address (the packets are plain UDP).
    #[arg(long)]
    pub allow_remote: bool,
    #[arg(long, help = ALLOW_DAMAGED_HELP)]
    pub allow_damaged: bool,
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { log, to, speed, allow_remote, allow_damaged } = a;
    let to = kestrel_bridge::parse_peer(&to, allow_remote, kestrel_bridge::Peer::FlightGear)
        .map_err(|e| CliError::Input(format!("argument `--to`: {e}")))?;
    if !(0.001..=10_000.0).contains(&speed) {
        return Err(CliError::Input(format!("argument `--speed {speed}`: must lie in [0.001, 10000]")));
    }
    let c = load_log(&log, allow_damaged)?;
    kestrel_runtime::rt::install_termination_handler();
    let span_s = c.truth.values().last().map_or(0.0, |t| t.header.t_s());
    eprintln!(
        "kestrel flightgear: {} ({span_s:.1} s of flight) to udp://{to} at {} Hz, {speed}× (Ctrl-C ends it)",
        log[0].display(),
        c.cfg.ground.flightgear_rate_hz
    );
    let r = kestrel_tools::ground::flightgear_of_log(&c, to, speed, kestrel_runtime::rt::termination_requested)
        .map_err(|e| CliError::Failed(format!("cannot send to FlightGear at {to}: {e}")))?;
    println!("kestrel flightgear: {} packet(s) sent to {}, {} send error(s)", r.sent, r.to, r.send_errors);
    Ok(())
}
