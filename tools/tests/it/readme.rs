//! The README's quoted commands and outputs, checked against the real thing so the
//! docs cannot drift. A quoted line matches an output line when its pieces between
//! `…` (timings, pids) appear in order on that line.

use std::path::Path;
use std::process::Command;

use crate::support::{root, Scratch};

fn readme() -> String {
    std::fs::read_to_string(root().join("README.md")).unwrap()
}

/// The first fenced block after the line containing `anchor`.
fn block_after(text: &str, anchor: &str) -> Vec<String> {
    let start = text.find(anchor).unwrap_or_else(|| panic!("README has no `{anchor}`"));
    let rest = &text[start..];
    let open = rest.find("```").expect("a fenced block follows");
    let body = &rest[open..];
    let body = &body[body.find('\n').unwrap() + 1..];
    let close = body.find("```").expect("the block closes");
    body[..close].lines().map(str::to_string).filter(|l| !l.trim().is_empty()).collect()
}

fn line_matches(pattern: &str, line: &str) -> bool {
    let mut at = 0;
    for piece in pattern.split('…') {
        match line[at..].find(piece) {
            Some(i) => at += i + piece.len(),
            None => return false,
        }
    }
    true
}

fn assert_quoted_in(quoted: &[String], output: &str) {
    for q in quoted {
        assert!(output.lines().any(|l| line_matches(q, l)), "README quotes\n  {q}\nbut the output has no such line:\n{output}");
    }
}

#[test]
fn the_main_jobs_quoted_output_is_what_it_prints() {
    let _flights = crate::support::shared();
    let quoted = block_after(&readme(), "The main job prints");
    assert!(quoted.len() >= 8, "{quoted:?}");
    // The README's own command, with an instance of this test's so that it never
    // meets another topology.
    let inst = format!("readme{}", std::process::id());
    let out = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .current_dir(root())
        .args(["up", "config/case1.toml", "--instance", &inst])
        .output()
        .unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stderr), String::from_utf8_lossy(&out.stdout));
    assert_eq!(out.status.code(), Some(0), "{text}");
    assert_quoted_in(&quoted, &text);
}

#[test]
fn the_config_error_example_is_what_kestrel_says() {
    let text = readme();
    let quoted = block_after(&text, "A config error names the file, line and field");
    let s = Scratch::new("readme-err");
    let cfg = std::fs::read_to_string(root().join("config/case1.toml")).unwrap();
    let edited = cfg.replace("k_r = [6.0, 6.0, 4.0]", "k_r = [6.0, -1.0, 4.0]");
    assert_ne!(edited, cfg, "case1.toml's k_r line moved");
    let p = s.0.join("case1.toml");
    std::fs::write(&p, edited).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_kestrel")).arg("sim").arg(&p).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    // The README names the file as `case1.toml`; the real message has its full path.
    let err = String::from_utf8_lossy(&out.stderr).replace(&format!("{}/", s.0.display()), "");
    assert_quoted_in(&quoted, &err);
    // The same example in the other documents.
    for doc in ["docs/config.md", "docs/design.md"] {
        let text = std::fs::read_to_string(root().join(doc)).unwrap();
        for q in &quoted {
            let line = q.trim_start_matches("error: ");
            assert!(text.contains(line), "{doc} quotes another config error than `{line}`");
        }
    }
}

#[test]
fn the_ideal_profile_instruction_works_as_written() {
    let text = readme();
    let quoted = block_after(&text, "For eq. (1) exactly");
    assert_eq!(quoted, ["profile = \"ideal\""]);
    let cfg = std::fs::read_to_string(root().join("config/case1.toml")).unwrap();
    // "change the `[plant]` line `profile = "realistic"` to" the quoted line.
    assert!(text.contains("`profile = \"realistic\"`"));
    let edited = cfg.replacen("profile = \"realistic\"", &quoted[0], 1);
    let c = kestrel_common::Config::parse(&edited, Path::new("case1.toml")).expect("the edited scenario parses");
    assert_eq!(c.plant.profile, kestrel_common::config::Profile::Ideal);
}

/// The README with its line breaks as spaces (a claim may wrap).
fn readme_flat() -> String {
    readme().split_whitespace().collect::<Vec<_>>().join(" ")
}

fn number_word(n: usize) -> &'static str {
    ["zero", "one", "two", "three", "four", "five", "six"][n]
}

#[test]
fn the_benchs_account_of_what_it_flies_is_what_it_flies() {
    use kestrel_tools::bench::{LOCKSTEP_S, OBSERVED, REALTIME_S, ROUNDS, WAIT_RUNS};
    let claim = format!(
        "per wake-up backend {} rounds of the single-process sim and a {LOCKSTEP_S} s lockstep flight, and {} rounds of a \
         {REALTIME_S} s realtime flight and a {} s ping-pong; then {} lockstep flights each of waits that yield and waits that \
         sleep, one of each under `perf`, and {} {REALTIME_S} s realtime flights observed {} ways",
        number_word(ROUNDS),
        number_word(ROUNDS),
        REALTIME_S * 0.5,
        number_word(WAIT_RUNS as usize),
        number_word(OBSERVED.len()),
        number_word(OBSERVED.len()),
    );
    assert!(readme_flat().contains(&claim), "the README should say what `kestrel bench` runs:\n  {claim}");
}

#[test]
fn echos_defaults_are_the_ones_the_readme_states() {
    let help = Command::new(env!("CARGO_BIN_EXE_kestrel")).args(["echo", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&help.stdout).to_string();
    let default_of = |flag: &str| -> String {
        let line = help.lines().find(|l| l.trim_start().starts_with(flag)).unwrap_or_else(|| panic!("no {flag} in:\n{help}"));
        let d = &line[line.find("[default: ").unwrap_or_else(|| panic!("{flag} has no default: {line}")) + 10..];
        d[..d.find(']').unwrap()].to_string()
    };
    let (window, hz) = (default_of("--window"), default_of("--hz"));
    let claim = format!("`echo` listens {window} s (`--window S`) and prints at most {hz} samples a second (`--rate HZ`");
    assert!(readme_flat().contains(&claim), "the README should state echo's defaults:\n  {claim}");
}
