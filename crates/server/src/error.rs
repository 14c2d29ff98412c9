//! The session layer's errors. The gRPC adapter maps each variant to
//! exactly one `tonic::Status` (see `service/status.rs`); nothing here knows
//! gRPC.

pub use skyhold_control::FieldViolation;

use skyhold_control::echo;

/// Which precondition a request failed: the session's sequence (a step
/// number that went backwards), its state (a step that would have made it
/// non-finite), the session itself (it is FAILED and must be reset), or
/// its progress (it is behind the steps the client saw accepted: a restart
/// or a failover lost steps the state store had not committed yet).
/// Clients tell them apart: the first is a client bug or a stale retry, the
/// second a session fed inputs outside its model, the third a session the
/// server could not keep serving, the fourth a call to re-send the steps
/// after the session's `last_sequence`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Precondition {
    Sequence,
    State,
    Failed,
    Behind,
}

impl Precondition {
    /// The `google.rpc.PreconditionFailure` type of this precondition.
    pub fn type_name(self) -> &'static str {
        match self {
            Precondition::Sequence => "SEQUENCE",
            Precondition::State => "STATE",
            Precondition::Failed => "FAILED",
            Precondition::Behind => "BEHIND",
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// One or more values are invalid; every violation is listed.
    #[error("invalid argument: {}", .0.iter().map(|v| v.to_string()).collect::<Vec<_>>().join("; "))]
    InvalidArgument(Vec<FieldViolation>),
    #[error("session {} not found", echo(.0))]
    SessionNotFound(String),
    #[error("session {} already exists", echo(.0))]
    SessionExists(String),
    /// The caller is known but may not do this to this session.
    #[error("permission denied: {0}")]
    PermissionDenied(String),
    /// The call carries no credentials the server accepts.
    #[error("unauthenticated: {0}")]
    Unauthenticated(String),
    /// The server failed (a step panicked); the request may be retried
    /// after the session is reset.
    #[error("internal error: {0}")]
    Internal(String),
    /// The session cannot be served here now (another replica holds it,
    /// or the shared state store does not answer); retry, after
    /// `retry_after` when it is known.
    #[error("unavailable: {reason}")]
    Unavailable {
        reason: String,
        retry_after: Option<std::time::Duration>,
    },
    /// A configured limit (number of sessions, batch size) is reached.
    #[error("resource exhausted: {0}")]
    ResourceExhausted(String),
    /// The request is valid on its own but not in the session's current
    /// state; `subject` is the field path it concerns.
    #[error("failed precondition on {subject}: {description}")]
    FailedPrecondition {
        precondition: Precondition,
        subject: String,
        description: String,
    },
}

impl Error {
    pub fn invalid(field: impl Into<String>, description: impl Into<String>) -> Self {
        Error::InvalidArgument(vec![FieldViolation::new(field, description)])
    }

    /// Every field path of the error one level down (`steps[3].dt`).
    pub fn prefixed(self, prefix: &str) -> Self {
        match self {
            Error::InvalidArgument(violations) => {
                Error::InvalidArgument(violations.into_iter().map(|v| v.prefixed(prefix)).collect())
            }
            Error::FailedPrecondition {
                precondition,
                subject,
                description,
            } => Error::FailedPrecondition {
                precondition,
                subject: skyhold_control::join_path(prefix, &subject),
                description,
            },
            other @ (Error::SessionNotFound(_)
            | Error::SessionExists(_)
            | Error::ResourceExhausted(_)
            | Error::PermissionDenied(_)
            | Error::Unauthenticated(_)
            | Error::Internal(_)
            | Error::Unavailable { .. }) => other,
        }
    }
}

impl From<skyhold_control::Error> for Error {
    fn from(err: skyhold_control::Error) -> Self {
        match err {
            skyhold_control::Error::InvalidArgument(violations) => {
                Error::InvalidArgument(violations)
            }
            skyhold_control::Error::NonFiniteState => Error::FailedPrecondition {
                precondition: Precondition::State,
                subject: "state".into(),
                description: skyhold_control::Error::NonFiniteState.to_string(),
            },
        }
    }
}

pub type Result<T> = std::result::Result<T, Error>;
