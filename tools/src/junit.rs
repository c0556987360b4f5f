//! `--junit FILE`: a run as a JUnit XML report, which CI systems (GitHub Actions,
//! GitLab, Jenkins) show natively. One testcase per bound of the scenario (case ×
//! axis), failing with the measured value and the bound; for `kestrel up`, one
//! testcase each for deadline misses, samples lost and watchdog faults, failing when
//! any occurred. The exit code follows the bounds and the processes alone; the JUnit
//! report is the stricter view a CI wants to see.

use crate::summary::RunSummary;
use kestrel_common::config::Config;

/// XML text with the five predefined entities escaped.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;").replace('\'', "&apos;")
}

struct Case {
    name: String,
    failure: Option<String>,
}

/// The JUnit XML of one run; `suite` names it (e.g. "kestrel up case1").
pub fn junit_xml(suite: &str, cfg: &Config, s: &RunSummary) -> String {
    let mut cases: Vec<Case> = s
        .verdicts(cfg)
        .into_iter()
        .map(|v| Case {
            name: format!("{} {}", cfg.scenario, v.name),
            failure: (!v.ok).then(|| format!("measured {} against the bound {}", v.measured, v.bound)),
        })
        .collect();
    if let Some(ipc) = &s.ipc {
        let count = |name: &str, n: u64, what: &str| Case {
            name: format!("{} {name}", cfg.scenario),
            failure: (n > 0).then(|| format!("{n} {what}")),
        };
        cases.push(count("deadline misses", ipc.deadline_misses, "deadline misses"));
        cases.push(count("samples lost", ipc.samples_lost, "samples lost"));
        let faults: Vec<String> = s
            .faults
            .iter()
            .flatten()
            .filter(|(_, f)| f.counts.any() || f.rejected_inputs.values().any(|n| *n > 0))
            .map(|(svc, f)| {
                let rejected: u64 = f.rejected_inputs.values().sum();
                format!(
                    "{svc}: {} held, {} failsafe entries, {} ticks in failsafe, {rejected} rejected",
                    f.counts.held_ticks, f.counts.failsafe_entries, f.counts.failsafe_ticks
                )
            })
            .collect();
        cases.push(Case { name: format!("{} faults", cfg.scenario), failure: (!faults.is_empty()).then(|| faults.join("; ")) });
    }
    let failures = cases.iter().filter(|c| c.failure.is_some()).count();
    let mut x = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    x += &format!(
        "<testsuites tests=\"{}\" failures=\"{failures}\">\n  <testsuite name=\"{}\" tests=\"{}\" failures=\"{failures}\" time=\"{:.3}\">\n",
        cases.len(),
        esc(suite),
        cases.len(),
        s.wall_s
    );
    for c in &cases {
        let name = esc(&c.name);
        match &c.failure {
            None => x += &format!("    <testcase classname=\"{}\" name=\"{name}\"/>\n", esc(suite)),
            Some(f) => {
                x += &format!(
                    "    <testcase classname=\"{}\" name=\"{name}\">\n      <failure message=\"{}\"/>\n    </testcase>\n",
                    esc(suite),
                    esc(f)
                )
            }
        }
    }
    x += &format!("    <system-out>state_hash {}</system-out>\n  </testsuite>\n</testsuites>\n", s.state_hash);
    x
}

/// The JUnit XML of a run that produced no figures (a service died before the end):
/// one failing testcase naming why.
pub fn junit_failed(suite: &str, cfg: &Config, error: &str) -> String {
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites tests=\"1\" failures=\"1\">\n  <testsuite name=\"{s}\" tests=\"1\" failures=\"1\">\n    <testcase classname=\"{s}\" name=\"{} run\">\n      <failure message=\"{}\"/>\n    </testcase>\n  </testsuite>\n</testsuites>\n",
        esc(&cfg.scenario),
        esc(error),
        s = esc(suite)
    )
}
