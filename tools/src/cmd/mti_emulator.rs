//! `kestrel mti-emulator`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, help = CONFIG_HELP)]
    pub config: PathBuf,
    /// Report the emulated ball-joint rig (±40° roll/pitch, free yaw) driven by the
    /// ctrl/actuator of --instance, instead of a fixed attitude.
    #[arg(long)]
    pub rig: bool,
    /// The topology instance whose actuator commands drive the rig (--rig).
    #[arg(long)]
    pub instance: Option<String>,
    /// Create a symlink to the pty's slave here (removed on exit), a stable rig.port.
    #[arg(long)]
    pub link: Option<PathBuf>,
    /// Serve a Unix stream socket here instead of a pty (removed on exit): rig.port
    /// may name it, and no kernel worker stands between the device and the host.
    #[arg(long, conflicts_with = "link")]
    pub socket: Option<PathBuf>,
    /// Without --rig: the fixed attitude to report, Kestrel's η in degrees.
    #[arg(long, value_delimiter = ',', num_args = 3, default_values_t = [0.0, 0.0, 0.0], allow_negative_numbers = true)]
    pub attitude_deg: Vec<f64>,
    /// Line noise before every Nth MTData2 frame.
    #[arg(long)]
    pub garbage_every: Option<u64>,
    /// A bad checksum on every Nth frame.
    #[arg(long)]
    pub corrupt_every: Option<u64>,
    /// Every Nth frame in four pieces, 0.5 ms apart.
    #[arg(long)]
    pub split_every: Option<u64>,
    /// Stop streaming at run time S (--rig: the newest actuator command's tick time) or S seconds after our start.
    #[arg(long)]
    pub stop_after_s: Option<f64>,
    /// Close the pty (an unplug) at run time S (--rig) or S seconds after our start.
    #[arg(long)]
    pub close_after_s: Option<f64>,
    /// End after S seconds [default: on SIGTERM/SIGINT].
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Run the device loop at SCHED_FIFO priority P (1..=99), memory locked, as a
    /// real MTi keeps its own clock whatever the host's load [default: normal
    /// priority]. Below the flight services' priorities (74..80 by default), so
    /// it never delays them.
    #[arg(long, value_parser = clap::value_parser!(i32).range(1..=99))]
    pub priority: Option<i32>,
    /// With --rig: write the rig's true attitude error over the window (max per
    /// axis, deg) as JSON to this file at the end.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { config, rig, instance, link, socket, attitude_deg, garbage_every, corrupt_every, split_every, stop_after_s, close_after_s, duration_s, priority, json } = a;
    let cfg = match Config::load(&config) {
        Ok(c) => c,
        Err(e) => {
            return Err(CliError::Input(format!("{e}")));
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
            Ok(())
        }
        Err(e) => {
            Err(e)
        }
    }
}
