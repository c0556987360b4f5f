//! `kestrel bridge`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// Serve Foxglove on this address (loopback only, unless --allow-remote)
    /// [default: 127.0.0.1:8765; with --flightgear or --kml alone, no Foxglove].
    #[arg(value_name = "ADDR:PORT")]
    pub addr: Option<String>,
    #[command(flatten)]
    pub links: ClientArgs,
    #[arg(long, help = INSTANCE_HELP)]
    pub instance: Option<String>,
    /// The scenario the instance flies [default: the one its `kestrel up` was given].
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Bind or send to a non-loopback address (none of the links' protocols has
    /// authentication or encryption).
    #[arg(long)]
    pub allow_remote: bool,
    /// Write what the links did (clients, messages offered per topic, slow-client
    /// reports, packets sent, KML writes, peak memory) as JSON to this file at the end.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// End with the parent process (how `kestrel up --foxglove` starts it).
    #[arg(long, hide = true)]
    pub with_parent: bool,
}

/// The virtual clients and the ground station, as `kestrel up` and `kestrel bridge`
/// both take them.
#[derive(clap::Args)]
pub struct ClientArgs {
    /// Stream FlightGear's native FDM packet (FGNetFDM v24, UDP) to HOST:PORT at
    /// [ground] flightgear_rate_hz [default when given alone: 127.0.0.1:5500;
    /// `kestrel up` without the flag: the config's [ground] flightgear].
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, default_missing_value = kestrel_bridge::DEFAULT_FLIGHTGEAR_ADDR)]
    pub flightgear: Option<String>,
    /// Keep a KML file of the flight so far for Google Earth, rewritten atomically
    /// every second (open it through a NetworkLink).
    #[arg(long, value_name = "FILE")]
    pub kml: Option<PathBuf>,
    /// Send MAVLink 2 to a ground station (QGroundControl, MAVProxy) and take its
    /// arm and disarm through the arming path [default when given alone:
    /// udpout:127.0.0.1:14550; `kestrel up` without the flag: the config's
    /// [ground] mavlink].
    #[arg(long, value_name = "udpout:HOST:PORT", num_args = 0..=1, default_missing_value = kestrel_bridge::DEFAULT_MAVLINK_ADDR)]
    pub mavlink: Option<String>,
}

/// The links a command line asks for: Foxglove on its address, or on its default
/// when nothing else is asked for.
pub(crate) fn ground_links(
    foxglove: Option<&str>,
    foxglove_by_default: bool,
    flightgear: Option<&str>,
    kml: Option<PathBuf>,
    mavlink: Option<&str>,
    allow_remote: bool,
) -> Result<kestrel_bridge::GroundLinks, CliError> {
    use kestrel_bridge::{parse_peer, Peer};
    let alone = flightgear.is_none() && kml.is_none() && mavlink.is_none();
    let foxglove = foxglove.or((foxglove_by_default && alone).then_some(kestrel_bridge::DEFAULT_ADDR));
    let foxglove = foxglove
        .map(|a| parse_peer(a, allow_remote, Peer::Foxglove))
        .transpose()
        .map_err(|e| CliError::Input(format!("argument `ADDR:PORT`: {e}")))?;
    let flightgear = flightgear
        .map(|a| parse_peer(a, allow_remote, Peer::FlightGear))
        .transpose()
        .map_err(|e| CliError::Input(format!("argument `--flightgear`: {e}")))?;
    let mavlink = mavlink
        .map(|a| parse_peer(a, allow_remote, Peer::Mavlink))
        .transpose()
        .map_err(|e| CliError::Input(format!("argument `--mavlink`: {e}")))?;
    check_writable("--kml", kml.as_deref())?;
    Ok(kestrel_bridge::GroundLinks { foxglove, flightgear, kml, mavlink })
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { addr, links: ClientArgs { flightgear, kml, mavlink }, instance, config, allow_remote, json, with_parent } = a;
    if with_parent {
        kestrel_runtime::rt::die_with_parent();
    }
    let links = ground_links(addr.as_deref(), true, flightgear.as_deref(), kml, mavlink.as_deref(), allow_remote)?;
    check_writable("--json", json.as_deref())?;
    bridge(links, instance, config, json)
}

/// A ground station's arm and disarm, through `kestrel arm`'s path: the same
/// preflight checks, the same answer.
fn arm_requester(instance: &str) -> kestrel_bridge::clients::ArmRequester {
    let instance = instance.to_string();
    std::sync::Arc::new(move |command| match kestrel_tools::arm::request(&instance, command, std::time::Duration::from_millis(1000)) {
        Ok(a) => kestrel_bridge::clients::ArmReply { granted: a.granted(), answered: true, text: a.human(command) },
        Err(e) => kestrel_bridge::clients::ArmReply { granted: false, answered: false, text: e.to_string() },
    })
}

/// `kestrel bridge`: attach the ground links to a running instance.
fn bridge(links: kestrel_bridge::GroundLinks, instance: Option<String>, config: Option<PathBuf>, json: Option<PathBuf>) -> Result<(), CliError> {
    let instance = kestrel_tools::introspect::pick_instance(instance)?;
    let config = config
        .map_or_else(|| launcher::instance_scenario(&instance), Ok)
        .map_err(|e| CliError::Input(format!("{e}; name it with --config")))?;
    let cfg = load(&config, None)?;
    let arm = arm_requester(&instance);
    match kestrel_bridge::run(&kestrel_bridge::BridgeOptions { instance, cfg, links, arm: Some(arm), json }) {
        Ok(r) => {
            eprintln!("{}", kestrel_bridge::link::human(&r));
            Ok(())
        }
        Err(kestrel_bridge::link::BridgeError::Input(e)) => Err(CliError::Input(e)),
        Err(kestrel_bridge::link::BridgeError::Failed(e)) => Err(CliError::Failed(format!("kestrel bridge failed: {e}"))),
    }
}
