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
    let Args { instance, window, watch } = a;
    if !(window >= 0.05) {
        return Err(CliError::Input(format!("argument `--window {window}`: must be ≥ 0.05 s")));
    }
    if watch {
        match kestrel_tools::introspect::pick_instance(instance) {
        Ok(i) => match kestrel_tools::introspect::watch_tables(&i, std::time::Duration::from_secs_f64(window.max(0.05))) {
            Ok(()) => Ok(()),
            Err(e) => {
                Err(e)
            }
        },
        Err(e) => {
            Err(e)
        }
    }
    } else {
        {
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
                Ok(())
            }
            Err(e) => {
                Err(e)
            }
        }
    }
    }
}
