//! `kestrel kml`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// An MCAP log written by `kestrel up --log`; after a logger restart, its
    /// segments in order (x.mcap x.1.mcap …), read as one.
    #[arg(required = true, num_args = 1..)]
    pub log: Vec<PathBuf>,
    /// The KML file to write (replaced atomically).
    #[arg(short, long, value_name = "FILE")]
    pub out: PathBuf,
    /// Track points per second of flight [default: the log's [ground] kml_rate_hz].
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    #[arg(long, help = ALLOW_DAMAGED_HELP)]
    pub allow_damaged: bool,
}

pub fn run(a: Args) -> Result<(), CliError> {
    let Args { log, out, rate, allow_damaged } = a;
    if let Some(r) = rate {
        if !(r > 0.0 && r <= 500.0) {
            return Err(CliError::Input(format!("argument `--rate {r}`: must lie in (0, 500] Hz")));
        }
    }
    check_writable("--out", Some(&out))?;
    let c = load_log(&log, allow_damaged)?;
    let rate = rate.unwrap_or(c.cfg.ground.kml_rate_hz);
    if kestrel_tools::ground::log_epoch(&c).is_none() {
        eprintln!("warning: {}: the log records no start time (written before Kestrel recorded one): the track is dated from 1970-01-01", log[0].display());
    }
    let (doc, points) = kestrel_tools::ground::kml_of_log(&c, rate);
    kestrel_bridge::clients::write_atomically(&out, doc.as_bytes())
        .map_err(|e| CliError::Failed(format!("{}: {e}", out.display())))?;
    println!("{}: {points} track points at {rate} Hz from {} (open it in Google Earth: File → Open)", out.display(), log[0].display());
    Ok(())
}
