//! The two error types of everything hubo-rs reads: [`FileError`], where in a file and why
//! (hubod's config, the joint and CAN tables, scenes, stances, trajectories), and
//! [`SettingError`], a value out of its range (`can.reply_timeout_s = 0.9: must be between ...`),
//! wherever it came from (a file, a flag).

use std::fmt;

/// A file that cannot be used: `file:line[:column]: [field: ]why`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileError {
    /// The file (or what the text came from).
    pub file: String,
    /// 1-based line; 0 when the whole file is meant (unreadable, empty, a rule across entries).
    pub line: usize,
    /// 1-based column, when known.
    pub column: Option<usize>,
    /// The field: a dotted key (`safety.ref_timeout_s`) or an entry's field (`joint 'REB', field
    /// 'upper'`); `None` when the parser could not tell.
    pub field: Option<String>,
    /// What is wrong, naming the value and the limit.
    pub reason: String,
}

impl FileError {
    /// An error about `file`, line `line` (0: the whole file).
    pub fn new(file: &str, line: usize, reason: impl Into<String>) -> Self {
        Self {
            file: file.to_owned(),
            line,
            column: None,
            field: None,
            reason: reason.into(),
        }
    }

    /// The same, about `field`.
    pub fn field(mut self, field: impl Into<String>) -> Self {
        self.field = Some(field.into());
        self
    }

    /// The same, at `column`.
    pub fn column(mut self, column: usize) -> Self {
        self.column = Some(column);
        self
    }

    /// `file` could not be read.
    pub fn unreadable(file: &str, e: &std::io::Error) -> Self {
        Self::new(file, 0, e.to_string())
    }

    /// `text` (the contents of `file`) is not the TOML it should be: the parser's message, at its
    /// line.
    pub fn toml(file: &str, text: &str, e: &toml::de::Error) -> Self {
        Self::new(
            file,
            e.span().map_or(0, |s| line_of(text, s.start)),
            e.message().trim(),
        )
    }
}

impl fmt::Display for FileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.file)?;
        if self.line > 0 {
            write!(f, ":{}", self.line)?;
            if let Some(c) = self.column {
                write!(f, ":{c}")?;
            }
        }
        if let Some(field) = &self.field {
            write!(f, ": {field}")?;
        }
        write!(f, ": {}", self.reason)
    }
}

impl std::error::Error for FileError {}

/// A setting out of its range: `key = value: limit`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key} = {value}: {limit}")]
pub struct SettingError {
    /// Dotted key, e.g. `filter.time_constant_s`.
    pub key: &'static str,
    /// The value given, as written.
    pub value: String,
    /// The limit it breaks, in words.
    pub limit: &'static str,
}

impl SettingError {
    /// `key = value` breaks `limit`.
    pub fn new(key: &'static str, value: impl fmt::Display, limit: &'static str) -> Self {
        Self {
            key,
            value: value.to_string(),
            limit,
        }
    }

    /// `Ok` if `value` is finite and within `lo..=hi`, else the error naming `key` and `limit`.
    pub fn check_range(
        key: &'static str,
        value: f64,
        lo: f64,
        hi: f64,
        limit: &'static str,
    ) -> Result<(), Self> {
        if value.is_finite() && (lo..=hi).contains(&value) {
            Ok(())
        } else {
            Err(Self::new(key, value, limit))
        }
    }
}

/// The 1-based line of byte `offset` in `text` (for errors on TOML entries).
pub fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())]
        .bytes()
        .filter(|b| *b == b'\n')
        .count()
        + 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_errors_read_file_line_field_why() {
        let e = FileError::new("limits.toml", 3, "0.5 must be greater than lower (1)")
            .field("joint 'REB', field 'upper'");
        assert_eq!(
            e.to_string(),
            "limits.toml:3: joint 'REB', field 'upper': 0.5 must be greater than lower (1)"
        );
        let e = FileError::new("a.csv", 2, "'RSX' is not a joint name").column(3);
        assert_eq!(e.to_string(), "a.csv:2:3: 'RSX' is not a joint name");
        assert_eq!(
            FileError::new("x.toml", 0, "no waypoints").to_string(),
            "x.toml: no waypoints"
        );
        assert_eq!(
            SettingError::new("period_s", -1.0, "must be between 0.0005 and 1 s").to_string(),
            "period_s = -1: must be between 0.0005 and 1 s"
        );
    }
}
