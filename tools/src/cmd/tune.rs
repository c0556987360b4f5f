//! `kestrel tune`.

use super::*;
use kestrel_common::config::ControllerKind;

#[derive(clap::Args)]
pub struct Args {
    #[arg(help = CONFIG_HELP)]
    pub config: PathBuf,
    /// The law whose gains to search: rise_ii, pd, px4_cascade or geometric [default: the
    /// scenario's]; the scenario's own gains table for it is the start (or the law's
    /// defaults, if the scenario has none).
    #[arg(long, value_parser = parse_controller)]
    pub controller: Option<ControllerKind>,
    /// Flights the search may fly, the start's included (every law gets the same).
    #[arg(long)]
    pub budget: usize,
    /// The search's seed: the same seed gives the same gains.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the gains file here (a scenario takes it with `gains = "FILE"`)
    /// [default: print it].
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long, help = DURATION_HELP)]
    pub duration: Option<f64>,
}

fn parse_controller(s: &str) -> Result<ControllerKind, String> {
    ControllerKind::from_name(s).ok_or_else(|| format!("`{s}` is no law: rise_ii, pd, px4_cascade or geometric"))
}

pub fn run(a: Args) -> Result<(), CliError> {
    let mut cfg = load(&a.config, a.duration)?;
    check_writable("--out", a.out.as_deref())?;
    if let Some(k) = a.controller {
        cfg.controller = k;
    }
    kestrel_tools::sim::all_emulated(&mut cfg);
    let t0 = std::time::Instant::now();
    let r = kestrel_tools::tune::tune(&cfg, a.budget, a.seed).map_err(CliError::Input)?;
    let wall_s = t0.elapsed().as_secs_f64();
    let line = |e: &kestrel_tools::tune::Evaluation| {
        format!(
            "J {:.4}  (position rms {:.5} {:.5} {:.5} m, attitude rms {:.3} {:.3} {:.3}°, clipped {:.2} %, bounds broken {})",
            e.objective, e.errors.pos_err_rms_m[0], e.errors.pos_err_rms_m[1], e.errors.pos_err_rms_m[2],
            e.errors.att_err_rms_deg[0], e.errors.att_err_rms_deg[1], e.errors.att_err_rms_deg[2],
            100.0 * e.effort.saturated_share, e.bounds_broken
        )
    };
    println!("tune {} on {} ({} s): {} flights in {wall_s:.1} s, seed {}", cfg.controller, cfg.scenario, cfg.run.duration_s, r.evaluations, a.seed);
    println!("  start  {}", line(&r.start));
    println!("  tuned  {}", line(&r.best));
    let head = format!(
        "# Gains for controller = \"{}\", tuned by `kestrel tune {} --controller {} --budget {} --seed {}{}`\n\
         # on {} ({} s): J {:.4} → {:.4} ({} flights, {wall_s:.0} s). J = ‖pos_rms‖/0.1 m + ‖att_rms‖/0.5°\n\
         # + 10 · clipped share + broken bounds (docs/design.md §1.11). A scenario flies them with\n\
         # gains = \"<this file>\" (and then writes none of these tables itself).\n\n",
        cfg.controller, a.config.display(), cfg.controller, a.budget, a.seed,
        a.duration.map_or(String::new(), |d| format!(" --duration {d}")),
        cfg.scenario, cfg.run.duration_s, r.start.objective, r.best.objective, r.evaluations,
    );
    match &a.out {
        Some(p) => {
            write_text("--out", Some(p), &(head + &r.gains_toml))?;
            println!("wrote {}", p.display());
        }
        None => print!("\n{head}{}", r.gains_toml),
    }
    Ok(())
}
