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
