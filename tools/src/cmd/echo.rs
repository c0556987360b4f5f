//! `kestrel echo`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// A topic name, e.g. ctrl/actuator (`kestrel topics` lists them).
    pub topic: String,
    #[arg(long, help = INSTANCE_HELP)]
    pub instance: Option<String>,
    /// Seconds to listen (≥ 0.05).
    #[arg(long, default_value_t = 2.0)]
    pub window: f64,
    /// Print at most this many samples a second (0: every one).
    #[arg(long, visible_alias = "rate", default_value_t = 2.0)]
    pub hz: f64,
    /// One JSON object per line (for jq and scripts).
    #[arg(long)]
    pub json: bool,
    /// Print the first sample and stop (waits up to --window for it).
    #[arg(long)]
    pub once: bool,
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { topic, instance, window, hz, json, once } = a;
    // A wrong topic is bad input whether or not anything is flying.
    let r = kestrel_tools::introspect::known_topic(&topic).and_then(|_| kestrel_tools::introspect::pick_instance(instance)).and_then(|i| {
        let fmt = kestrel_tools::introspect::EchoFormat { max_hz: hz, json, once };
        kestrel_tools::introspect::echo(&i, &topic, std::time::Duration::from_secs_f64(window.max(0.05)), fmt)
    });
    match r {
        Ok(t) if once && t.count == 0 => {
            Err(CliError::Failed(format!("no sample on {} within {window} s", t.topic)))
        }
        Ok(t) => {
            if !once {
                eprintln!("{}: {} samples at {:.1} Hz from {} publisher(s)", t.topic, t.count, t.rate_hz, t.publishers);
            }
            Ok(())
        }
        Err(e) => {
            Err(e)
        }
    }
}
