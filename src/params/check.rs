//! Validation of loaded parameter values: every failure names the file, the
//! key, the value, the unit and the allowed range.

use std::fmt;
use std::path::{Path, PathBuf};

/// Why a parameter, aircraft, scenario or sites file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ParamError {
    #[error("{}: cannot read: {source}", file.display())]
    Read {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Syntax errors, wrong types and unknown keys, as the loader reports them
    /// (the message names the key).
    #[error("{}: {message}", file.display())]
    Parse { file: PathBuf, message: String },
    #[error("{}: `{key}` = {value} {unit} is out of range: allowed {range} {unit}", file.display())]
    OutOfRange {
        file: PathBuf,
        key: String,
        value: String,
        unit: &'static str,
        range: String,
    },
    #[error("{}: `{key}` = {value}: {reason}", file.display())]
    Invalid {
        file: PathBuf,
        key: String,
        value: String,
        reason: String,
    },
    /// Several problems at once: all of them are reported, not just the first.
    #[error("{}", list(.0))]
    Many(Vec<ParamError>),
}

fn list(errors: &[ParamError]) -> String {
    errors
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join("\n")
}

impl ParamError {
    /// The keys this error names (for tests and tooling).
    pub fn keys(&self) -> Vec<&str> {
        match self {
            ParamError::OutOfRange { key, .. } | ParamError::Invalid { key, .. } => vec![key],
            ParamError::Many(all) => all.iter().flat_map(ParamError::keys).collect(),
            ParamError::Read { .. } | ParamError::Parse { .. } => vec![],
        }
    }
}

/// Collects every validation failure of one file.
pub struct Checker<'a> {
    file: &'a Path,
    errors: Vec<ParamError>,
}

/// An inclusive numeric range printed as "a to b".
struct Range(f64, f64);

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} to {}", self.0, self.1)
    }
}

impl<'a> Checker<'a> {
    pub fn new(file: &'a Path) -> Self {
        Self {
            file,
            errors: Vec::new(),
        }
    }

    pub fn file(&self) -> &Path {
        self.file
    }

    /// `value` must be finite and within [min, max].
    pub fn range(&mut self, key: &str, value: f64, unit: &'static str, min: f64, max: f64) {
        if !(value.is_finite() && value >= min && value <= max) {
            self.errors.push(ParamError::OutOfRange {
                file: self.file.to_path_buf(),
                key: key.to_string(),
                value: value.to_string(),
                unit,
                range: Range(min, max).to_string(),
            });
        }
    }

    /// Integer flavour of [`Checker::range`].
    pub fn range_int(&mut self, key: &str, value: i64, unit: &'static str, min: i64, max: i64) {
        if value < min || value > max {
            self.errors.push(ParamError::OutOfRange {
                file: self.file.to_path_buf(),
                key: key.to_string(),
                value: value.to_string(),
                unit,
                range: format!("{min} to {max}"),
            });
        }
    }

    /// A failure that is not a simple range (ordering between keys, formats).
    pub fn invalid(&mut self, key: &str, value: impl fmt::Display, reason: impl Into<String>) {
        self.errors.push(ParamError::Invalid {
            file: self.file.to_path_buf(),
            key: key.to_string(),
            value: value.to_string(),
            reason: reason.into(),
        });
    }

    /// `Ok` when nothing failed; otherwise every failure at once.
    ///
    /// # Errors
    /// The collected failures.
    pub fn finish(mut self) -> Result<(), ParamError> {
        match self.errors.len() {
            0 => Ok(()),
            1 => Err(self.errors.remove(0)),
            _ => Err(ParamError::Many(self.errors)),
        }
    }
}

/// Turns the `config` crate's error into ours, keeping its text (which names
/// the key and the expected type) but with the file in front.
pub(crate) fn from_config(file: &Path, err: config::ConfigError) -> ParamError {
    match err {
        config::ConfigError::Foreign(inner) => {
            // io::Error from a missing or unreadable file.
            match inner.downcast::<std::io::Error>() {
                Ok(io) => ParamError::Read {
                    file: file.to_path_buf(),
                    source: *io,
                },
                Err(other) => ParamError::Parse {
                    file: file.to_path_buf(),
                    message: other.to_string(),
                },
            }
        }
        other => {
            let mut message = other.to_string();
            // The crate appends " in <file>" (as a relative path); we already
            // lead with the file.
            let name = file.file_name().map(|n| n.to_string_lossy().to_string());
            if let (Some(i), Some(name)) = (message.rfind(" in "), name) {
                if message.ends_with(&name) {
                    message.truncate(i);
                }
            }
            ParamError::Parse {
                file: file.to_path_buf(),
                message,
            }
        }
    }
}

impl Checker<'_> {
    /// `value` must name an aircraft profile file: letters, digits, `-`, `_`
    /// (no path separators, so it cannot reach outside `aircraft/`).
    pub fn profile_name(&mut self, key: &str, value: &str) {
        let ok = !value.is_empty()
            && value
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_');
        if !ok {
            self.invalid(
                key,
                format!("{value:?}"),
                "must be a profile name (letters, digits, - and _) under aircraft/",
            );
        }
    }

    /// How many failures have been collected so far.
    pub fn error_count(&self) -> usize {
        self.errors.len()
    }
}
