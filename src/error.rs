//! Domain errors. The gRPC adapter maps each variant to exactly one
//! `tonic::Status` code (see `service/status.rs`); nothing here knows gRPC.

use std::fmt;

/// One invalid value, named by its path in the request or configuration
/// (`config.tracking.ke1.roll`, `attitude.pitch`, `dt`).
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
    #[error("session {0:?} not found")]
    SessionNotFound(String),
    #[error("session {0:?} already exists")]
    SessionExists(String),
    /// A configured limit (number of sessions, batch size) is reached.
    #[error("resource exhausted: {0}")]
    ResourceExhausted(String),
    /// The request is valid on its own but not in the session's current state
    /// (a sequence number that goes backwards).
    #[error("failed precondition on {field}: {description}")]
    FailedPrecondition { field: String, description: String },
}

impl Error {
    pub fn invalid(field: impl Into<String>, description: impl Into<String>) -> Self {
        Error::InvalidArgument(vec![FieldViolation::new(field, description)])
    }
}

pub type Result<T> = std::result::Result<T, Error>;
