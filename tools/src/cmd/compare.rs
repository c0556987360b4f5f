//! `kestrel compare`.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    #[arg(help = CONFIG_HELP)]
    pub config: PathBuf,
    /// The perturbation file (as `kestrel sweep`'s): every law flies the same runs.
    #[arg(long)]
    pub perturb: PathBuf,
    /// Runs per law (≥ 1).
    #[arg(long)]
    pub runs: u64,
    /// A law to fly, LAW or LAW=GAINS.toml (its gains laid over the scenario's), in
    /// table order; repeat for each [default: rise_ii with the scenario's gains, then
    /// each law with config/gains/<law>_case1.toml where that file is].
    #[arg(long = "law", value_name = "LAW[=GAINS]")]
    pub laws: Vec<String>,
    /// Runs flown at once [default: every core].
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Directory for compare.md, compare.json and compare.png (created if missing).
    #[arg(long, default_value = "compare-results")]
    pub out: PathBuf,
}

pub fn run(a: Args) -> Result<(), CliError> {
    use kestrel_tools::compare;
    let mut base = load(&a.config, None)?;
    kestrel_tools::sim::all_emulated(&mut base);
    if a.runs == 0 {
        return Err(CliError::Input("argument `--runs 0`: a comparison flies at least one run".into()));
    }
    let specs = if a.laws.is_empty() {
        let gains = a.config.parent().unwrap_or(std::path::Path::new("")).join("gains");
        compare::default_specs(&gains)
    } else {
        a.laws.clone()
    };
    let contenders = specs.iter().map(|s| compare::contender(&base, s)).collect::<Result<Vec<_>, _>>().map_err(CliError::Input)?;
    let jobs = match a.jobs {
        Some(0) => return Err(CliError::Input("argument `--jobs 0`: at least one".into())),
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    std::fs::create_dir_all(&a.out).map_err(|e| CliError::Input(format!("argument `--out {}`: cannot create it: {e}", a.out.display())))?;
    let t0 = std::time::Instant::now();
    let mut progress = kestrel_tools::sweep::Progress::new();
    let mut law = String::new();
    let results = compare::fly(&contenders, &a.config, &a.perturb, a.runs, jobs, |label, done, total| {
        if label != law {
            law = label.to_string();
            progress = kestrel_tools::sweep::Progress::new();
            eprintln!("{label}:");
        }
        progress.update(done, total);
    })
    .map_err(CliError::from)?;
    let wall_s = t0.elapsed().as_secs_f64();
    let title = format!("{} × {} runs of {}", base.scenario, a.runs, a.perturb.file_name().map_or(String::new(), |f| f.to_string_lossy().into_owned()));
    let table = compare::table(&results);
    println!("{title}, every law on the same runs ({:.0} s on {jobs} jobs):\n\n{table}", wall_s);
    let md = format!("# {title}\n\n`kestrel compare {} --perturb {} --runs {}` ({wall_s:.0} s on {jobs} jobs)\n\n{table}", a.config.display(), a.perturb.display(), a.runs);
    write_text("--out", Some(&a.out.join("compare.md")), &md)?;
    let json: Vec<_> = results.iter().map(|r| serde_json::json!({ "law": r.label, "step_ns": r.step_ns, "summary": r.summary })).collect();
    write_text("--out", Some(&a.out.join("compare.json")), &(serde_json::to_string_pretty(&json).unwrap_or_default() + "\n"))?;
    let bounds = base.bounds.as_ref();
    let tightest = |b: Option<[f64; 3]>| b.map(|b| b.iter().copied().fold(f64::INFINITY, f64::min));
    kestrel_tools::plot::compare_figure(&a.out.join("compare.png"), &title, &compare::law_runs(&results), tightest(bounds.and_then(|b| b.pos_err_max_m)), tightest(bounds.and_then(|b| b.att_err_max_deg)))
        .map_err(|e| CliError::Failed(e.to_string()))?;
    println!("wrote {}/{{compare.md, compare.json, compare.png}}", a.out.display());
    Ok(())
}
