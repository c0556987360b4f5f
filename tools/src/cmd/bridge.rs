//! `kestrel bridge`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// Where to listen [default: 127.0.0.1:8765, loopback only].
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

pub fn run(a: Args) -> ExitCode {
    let Args { addr, instance, config, allow_remote, json, with_parent } = a;
    bridge(&addr, instance, config, allow_remote, json, with_parent)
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
