//! The one error type of config loading.

use std::fmt;
use std::path::PathBuf;

/// A config problem, located: `file:line: field: message`.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// The file as given to `Config::load` or `Config::parse`.
    pub file: PathBuf,
    /// 1-based line, when the problem sits somewhere in the file.
    pub line: Option<usize>,
    /// Dotted path of the field (`attitude.k_r[1]`), when one is to blame.
    pub field: Option<String>,
    /// What is wrong, for a person.
    pub message: String,
}

impl ConfigError {
    /// A problem found after loading (by code outside this module, e.g. a check that
    /// flies the reference path), located in the file by its field's dotted path.
    pub fn at_field(file: &std::path::Path, field: &str, message: String) -> ConfigError {
        let line = std::fs::read_to_string(file).ok().and_then(|src| {
            let locator = super::locate::Locator::new(&src);
            locator.line_of_path(field, &src)
        });
        ConfigError { file: file.to_path_buf(), line, field: Some(field.to_string()), message }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if let Some(field) = &self.field {
            write!(f, ": field `{field}`")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for ConfigError {}
