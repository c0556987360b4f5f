//! `kestrel topics`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, help = INSTANCE_HELP)]
    pub instance: Option<String>,
    /// Seconds to measure rates over (≥ 0.05).
    #[arg(long, default_value_t = 1.0)]
    pub window: f64,
    /// Refresh the tables every window until Ctrl-C or the instance ends (like
    /// PX4's `uorb top`).
    #[arg(long)]
    pub watch: bool,
}

pub fn run(a: Args) -> Result<(), CliError> {
    use kestrel_tools::introspect;
    use std::io::Write;
    let Args { instance, window, watch } = a;
    if !(window >= 0.05) {
        return Err(CliError::Input(format!("argument `--window {window}`: must be ≥ 0.05 s")));
    }
    let inst = introspect::pick_instance(instance)?;
    let window = std::time::Duration::from_secs_f64(window);
    if watch {
        return introspect::watch_tables(&inst, window);
    }
    let (topics, statuses) = introspect::snapshot(&inst, window)?;
    // A closed pipe (`| head`) just ends the output. Below the topics, the services'
    // own account, live: state and the faults block.
    let services = statuses.as_deref().map(|s| format!("\n{}", introspect::human_services(s))).unwrap_or_default();
    let _ = write!(std::io::stdout(), "{}{services}", introspect::human_topics(&topics));
    Ok(())
}
