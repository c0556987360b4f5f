//! The range checks every section runs after deserialization; the first failure wins
//! and is located by the field's dotted path.

use super::error::ConfigError;
use super::locate::Locator;
use std::path::Path;

pub(super) struct Validator<'a> {
    file: &'a Path,
    locator: &'a Locator,
    src: &'a str,
    first: Option<ConfigError>,
}

impl<'a> Validator<'a> {
    pub(super) fn new(file: &'a Path, locator: &'a Locator, src: &'a str) -> Self {
        Self { file, locator, src, first: None }
    }

    /// The first failure, if any.
    pub(super) fn finish(self) -> Result<(), ConfigError> {
        match self.first {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    pub(super) fn fail(&mut self, field: &str, msg: &str) {
        if self.first.is_some() {
            return;
        }
        let line = self.locator.line_of_path(field, self.src);
        self.first = Some(ConfigError {
            file: self.file.to_path_buf(),
            line,
            field: Some(field.to_string()),
            message: msg.to_string(),
        });
    }

    pub(super) fn check(&mut self, field: &str, ok: bool, msg: &str) {
        if !ok {
            self.fail(field, msg);
        }
    }

    pub(super) fn pos(&mut self, field: &str, x: f64) {
        self.check(field, x > 0.0 && x.is_finite(), &format!("must be > 0 (got {x})"));
    }

    pub(super) fn nonneg(&mut self, field: &str, x: f64) {
        self.check(field, x >= 0.0 && x.is_finite(), &format!("must be ≥ 0 (got {x})"));
    }

    pub(super) fn finite(&mut self, field: &str, x: f64) {
        self.check(field, x.is_finite(), &format!("must be finite (got {x})"));
    }

    pub(super) fn pos_arr(&mut self, field: &str, xs: &[f64]) {
        for (i, &x) in xs.iter().enumerate() {
            self.pos(&format!("{field}[{i}]"), x);
        }
    }

    pub(super) fn nonneg_arr(&mut self, field: &str, xs: &[f64]) {
        for (i, &x) in xs.iter().enumerate() {
            self.nonneg(&format!("{field}[{i}]"), x);
        }
    }

    pub(super) fn finite_arr(&mut self, field: &str, xs: &[f64]) {
        for (i, &x) in xs.iter().enumerate() {
            self.finite(&format!("{field}[{i}]"), x);
        }
    }
}
