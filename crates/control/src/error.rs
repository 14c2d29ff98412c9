//! The control core's errors. Callers map each variant to their own
//! transport's codes; nothing here knows gRPC.

use std::fmt;

/// One invalid value, named by its path in the configuration or the step
/// input (`tracking.ke1.roll`, `attitude.pitch`, `dt`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldViolation {
    pub field: String,
    pub description: String,
}

impl FieldViolation {
    pub fn new(field: impl Into<String>, description: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            description: description.into(),
        }
    }

    /// The same violation one level down: `prefix.field` (`field` alone
    /// when the prefix is empty). The one place paths are joined.
    pub fn prefixed(self, prefix: &str) -> Self {
        Self {
            field: join_path(prefix, &self.field),
            description: self.description,
        }
    }
}

/// `prefix.name`, or `name` when the prefix is empty.
pub fn join_path(prefix: &str, name: &str) -> String {
    match (prefix.is_empty(), name.is_empty()) {
        (true, _) => name.to_owned(),
        (false, true) => prefix.to_owned(),
        (false, false) => format!("{prefix}.{name}"),
    }
}

/// Most characters of a caller's value that an error message repeats.
pub const MAX_ECHO_CHARS: usize = 64;

/// A number as an error message repeats it: as written when short, in
/// exponent form when its digits would run long (`1e300`, not 301 digits).
pub fn number(v: f64) -> String {
    let plain = v.to_string();
    if plain.len() <= 24 {
        plain
    } else {
        format!("{v:e}")
    }
}

/// `text` as an error message repeats it: quoted, and cut to
/// `MAX_ECHO_CHARS` characters (with `...` and the full length) so that a
/// huge value cannot make the error itself too large to deliver.
pub fn echo(text: &str) -> String {
    match text.char_indices().nth(MAX_ECHO_CHARS) {
        None => format!("{text:?}"),
        Some((cut, _)) => format!("{:?}... ({} bytes)", &text[..cut], text.len()),
    }
}

impl fmt::Display for FieldViolation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.description)
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// One or more values are invalid; every violation is listed.
    #[error("invalid argument: {}", .0.iter().map(|v| v.to_string()).collect::<Vec<_>>().join("; "))]
    InvalidArgument(Vec<FieldViolation>),
    /// The inputs were valid, but the step would have made the state
    /// non-finite (inputs far outside the model's range); nothing was committed.
    #[error(
        "the step produced a non-finite value (inputs far outside the model's range?); state left unchanged"
    )]
    NonFiniteState,
}

impl Error {
    pub fn invalid(field: impl Into<String>, description: impl Into<String>) -> Self {
        Error::InvalidArgument(vec![FieldViolation::new(field, description)])
    }

    /// Every field path of an `InvalidArgument` one level down (see
    /// `FieldViolation::prefixed`).
    pub fn prefixed(self, prefix: &str) -> Self {
        match self {
            Error::InvalidArgument(violations) => {
                Error::InvalidArgument(violations.into_iter().map(|v| v.prefixed(prefix)).collect())
            }
            other @ Error::NonFiniteState => other,
        }
    }
}

pub type Result<T> = std::result::Result<T, Error>;
