//! `kestrel bridge`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// Where to listen (loopback only, unless --allow-remote).
    #[arg(value_name = "ADDR:PORT", default_value = kestrel_bridge::DEFAULT_ADDR)]
    pub addr: String,
    #[arg(long, help = INSTANCE_HELP)]
    pub instance: Option<String>,
    /// The scenario the instance flies [default: the one its `kestrel up` was given].
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Bind a non-loopback address (the protocol has no authentication).
    #[arg(long)]
    pub allow_remote: bool,
    /// Write what the link did (clients, messages offered per topic, slow-client
    /// reports, peak memory) as JSON to this file at the end.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// End with the parent process (how `kestrel up --foxglove` starts it).
    #[arg(long, hide = true)]
    pub with_parent: bool,
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { addr, instance, config, allow_remote, json, with_parent } = a;
    bridge(&addr, instance, config, allow_remote, json, with_parent)
}

/// `kestrel bridge`: attach the ground link to a running instance.
fn bridge(addr: &str, instance: Option<String>, config: Option<PathBuf>, allow_remote: bool, json: Option<PathBuf>, with_parent: bool) -> Result<(), CliError> {
    if with_parent {
        kestrel_runtime::rt::die_with_parent();
    }
    let addr = match kestrel_bridge::parse_addr(addr, allow_remote) {
        Ok(a) => a,
        Err(e) => {
            return Err(CliError::Input(format!("argument `ADDR:PORT`: {e}")));
        }
    };
    check_writable("--json", json.as_deref())?;
    let instance = match kestrel_tools::introspect::pick_instance(instance) {
        Ok(i) => i,
        Err(e) => {
            return Err(e);
        }
    };
    let config = match config.map_or_else(|| launcher::instance_scenario(&instance), Ok) {
        Ok(c) => c,
        Err(e) => {
            return Err(CliError::Input(format!("{e}; name it with --config")));
        }
    };
    let cfg = match load(&config, None) {
        Ok(c) => c,
        Err(e) => return Err(e),
    };
    match kestrel_bridge::run(&kestrel_bridge::BridgeOptions { instance, cfg, addr, json }) {
        Ok(r) => {
            eprintln!("{}", kestrel_bridge::link::human(&r));
            Ok(())
        }
        Err(kestrel_bridge::link::BridgeError::Input(e)) => {
            Err(CliError::Input(format!("{e}")))
        }
        Err(kestrel_bridge::link::BridgeError::Failed(e)) => {
            Err(CliError::Failed(format!("kestrel bridge failed: {e}")))
        }
    }
}
