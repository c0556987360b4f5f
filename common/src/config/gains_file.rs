//! `gains = "FILE"`: a scenario's gain tables from a file beside it, such as the one
//! `kestrel tune` writes. The file holds gain tables only (`[position]`, `[attitude]`,
//! `[pd]`, `[px4]`, `[geometric]`), and a table it writes may not be in the scenario
//! too: no gain is set in two places. Its text is appended to the scenario's, with
//! the `gains` line commented out so that every scenario line keeps its number, and
//! an error located past the scenario's last line names the gains file and its line.

use super::locate::{line_of, Locator};
use super::ConfigError;
use std::path::{Path, PathBuf};

/// The tables a gains file may hold.
pub const GAIN_TABLES: [&str; 5] = ["position", "attitude", "pd", "px4", "geometric"];

/// A scenario's text with its gains file appended.
pub(super) struct WithGains {
    pub text: String,
    /// The gains file and the number of lines before its text.
    gains: Option<(PathBuf, usize)>,
}

impl WithGains {
    /// `err`, located in the gains file when its line is there.
    pub fn relocate(&self, mut err: ConfigError) -> ConfigError {
        if let (Some((path, before)), Some(line)) = (&self.gains, err.line) {
            if line > *before {
                err.file = path.clone();
                err.line = Some(line - before);
            }
        }
        err
    }
}

fn error(file: &Path, line: Option<usize>, field: &str, message: String) -> ConfigError {
    ConfigError { file: file.to_path_buf(), line, field: Some(field.to_string()), message }
}

/// `src` (the scenario `file`) with the gains file it names appended; unchanged
/// without a `gains` key (and when it is no TOML: parsing it again says where).
pub(super) fn resolve(src: &str, file: &Path) -> Result<WithGains, ConfigError> {
    let unchanged = || WithGains { text: src.to_string(), gains: None };
    let Ok(table) = toml::from_str::<toml::Table>(src) else { return Ok(unchanged()) };
    let Some(value) = table.get("gains") else { return Ok(unchanged()) };
    let locator = Locator::new(src);
    let line = locator.line_of_path("gains", src);
    let Some(name) = value.as_str() else {
        return Err(error(file, line, "gains", "expected a file name, such as \"gains/px4_case1.toml\" (beside this scenario)".into()));
    };
    let path = file.parent().unwrap_or(Path::new("")).join(name);
    let gains_src = std::fs::read_to_string(&path)
        .map_err(|e| error(file, line, "gains", format!("cannot read the gains file {}: {e}", path.display())))?;
    let gains: toml::Table = toml::from_str(&gains_src).map_err(|e| ConfigError {
        file: path.clone(),
        line: e.span().map(|s| line_of(&gains_src, s.start)),
        field: None,
        message: e.message().trim().to_string(),
    })?;
    let gains_locator = Locator::new(&gains_src);
    for (key, v) in &gains {
        let at = gains_locator.line_of_path(key, &gains_src);
        if !v.is_table() || !GAIN_TABLES.contains(&key.as_str()) {
            return Err(error(&path, at, key, format!("a gains file holds gain tables only: {}", GAIN_TABLES.map(|t| format!("[{t}]")).join(", "))));
        }
        if table.contains_key(key) {
            let there = locator.line_of_path(key, src).map_or(String::new(), |l| format!(":{l}"));
            return Err(error(&path, at, key, format!("[{key}] is in the scenario too ({}{there}): write each gain table in one place", file.display())));
        }
    }
    // The `gains` line commented out (a string fits on its line), so no line moves.
    let n = line.unwrap_or(0);
    let mut text: String = src.lines().enumerate().map(|(i, l)| if i + 1 == n { format!("# {l}\n") } else { format!("{l}\n") }).collect();
    let before = text.lines().count();
    text.push_str(&gains_src);
    Ok(WithGains { text, gains: Some((path, before)) })
}
