//! The one mapping from domain errors to gRPC statuses.
//!
//! Unary RPCs return a `tonic::Status`; stream and batch items return a
//! `StepError` built from the same mapping, so a client sees the same code and
//! field violations whichever way it stepped.
//!
//! Every status fits in the response headers whatever the request held:
//! values a message repeats are cut (`skyhold_control::echo`), the message
//! itself to `MAX_MESSAGE_BYTES`, and the field violations to
//! `MAX_VIOLATION_BYTES` (the message then says how many were left out).
//!
//! The transport's own errors (a message over the size limit, one that
//! does not decode) get their codes here too (`from_transport`,
//! `stream_read_error`).

use tonic::{Code, Status};
use tonic_types::{ErrorDetails, PreconditionViolation, StatusExt};

use skyhold_proto as proto;

use crate::error::{Error, FieldViolation};

/// Longest status message, bytes (grpc-message is percent-encoded, so a
/// message may take three times this in the headers).
pub const MAX_MESSAGE_BYTES: usize = 1024;
/// Most bytes of field paths and descriptions a status carries.
pub const MAX_VIOLATION_BYTES: usize = 2048;

/// `ResourceInfo.resource_type` of a session.
const SESSION_RESOURCE: &str = "skyhold.v1.Session";

/// The gRPC code of each domain error; exhaustive so that a new variant
/// cannot be added without choosing its code.
pub fn code_of(err: &Error) -> Code {
    match err {
        Error::InvalidArgument(_) => Code::InvalidArgument,
        Error::SessionNotFound(_) => Code::NotFound,
        Error::SessionExists(_) => Code::AlreadyExists,
        Error::ResourceExhausted(_) => Code::ResourceExhausted,
        Error::FailedPrecondition { .. } => Code::FailedPrecondition,
        Error::PermissionDenied(_) => Code::PermissionDenied,
        Error::Unauthenticated(_) => Code::Unauthenticated,
        Error::Internal(_) => Code::Internal,
        Error::Unavailable { .. } => Code::Unavailable,
    }
}

/// `text` cut to at most `max` bytes, on a character boundary.
fn cut(mut text: String, max: usize) -> String {
    if text.len() > max {
        let mut end = max.saturating_sub(3);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        text.truncate(end);
        text.push_str("...");
    }
    text
}

/// The violations a status carries (as many as fit in
/// `MAX_VIOLATION_BYTES`, each cut), and the message, with a note of
/// how many were left out.
fn fit(message: String, violations: Vec<FieldViolation>) -> (String, Vec<FieldViolation>) {
    let total = violations.len();
    let mut room = MAX_VIOLATION_BYTES;
    let mut kept = Vec::with_capacity(total);
    for v in violations {
        let v = FieldViolation::new(cut(v.field, 256), cut(v.description, 256));
        let size = v.field.len() + v.description.len();
        if size > room {
            break;
        }
        room -= size;
        kept.push(v);
    }
    let message = if kept.len() < total {
        let note = format!(" ({} more field violations left out)", total - kept.len());
        cut(message, MAX_MESSAGE_BYTES - note.len()) + &note
    } else {
        cut(message, MAX_MESSAGE_BYTES)
    };
    (message, kept)
}

impl From<Error> for Status {
    fn from(err: Error) -> Self {
        let code = code_of(&err);
        let message = err.to_string();
        let (message, details) = match err {
            Error::InvalidArgument(violations) => {
                let (message, violations) = fit(message, violations);
                let violations = violations
                    .into_iter()
                    .map(|v| tonic_types::FieldViolation::new(v.field, v.description))
                    .collect::<Vec<_>>();
                (message, ErrorDetails::with_bad_request(violations))
            }
            other => (cut(message, MAX_MESSAGE_BYTES), details_of(other)),
        };
        Status::with_error_details(code, message, details)
    }
}

/// The details of a status other than INVALID_ARGUMENT.
fn details_of(err: Error) -> ErrorDetails {
    match err {
        Error::InvalidArgument(_) => ErrorDetails::new(),
        Error::SessionNotFound(id) => resource_info(
            id,
            "no session with this id (it may have been deleted or evicted)",
        ),
        Error::SessionExists(id) => resource_info(id, "a session with this id exists"),
        Error::ResourceExhausted(_)
        | Error::PermissionDenied(_)
        | Error::Unauthenticated(_)
        | Error::Internal(_) => ErrorDetails::new(),
        Error::Unavailable { retry_after, .. } => retry_after
            .map_or_else(ErrorDetails::new, |delay| {
                ErrorDetails::with_retry_info(Some(delay))
            }),
        Error::FailedPrecondition {
            precondition,
            subject,
            description,
        } => ErrorDetails::with_precondition_failure(vec![PreconditionViolation::new(
            precondition.type_name(),
            cut(subject, 256),
            cut(description, 512),
        )]),
    }
}

fn resource_info(id: String, description: &str) -> ErrorDetails {
    let mut details = ErrorDetails::new();
    details.set_resource_info(SESSION_RESOURCE, cut(id, 256), "", description);
    details
}

/// tonic answers a request message over `--max-message-size` with
/// OUT_OF_RANGE before any handler runs; gRPC specifies RESOURCE_EXHAUSTED
/// for message size limits. No domain error maps to OUT_OF_RANGE, so every
/// OUT_OF_RANGE is tonic's. `None` for a status to leave as it is.
pub fn from_transport(status: &Status) -> Option<Status> {
    (status.code() == Code::OutOfRange).then(|| {
        Status::resource_exhausted(cut(
            format!("{} (--max-message-size)", status.message()),
            MAX_MESSAGE_BYTES,
        ))
    })
}

/// The status a stream ends with when its next request cannot be read
/// (`Streaming::message` failed), and whether the client caused it (rather
/// than went away). Oversized: RESOURCE_EXHAUSTED; undecodable
/// (INVALID_ARGUMENT from the codec) or cut short (tonic's INTERNAL
/// "unexpected EOF"): INVALID_ARGUMENT; a broken connection or reset
/// stream as tonic reports it.
pub fn stream_read_error(status: Status, answered: u64) -> (Status, bool) {
    // A transport failure carries the error it came from; tonic's decoding
    // checks do not.
    if std::error::Error::source(&status).is_some() {
        return (status, false);
    }
    let code = match status.code() {
        Code::OutOfRange | Code::ResourceExhausted => Code::ResourceExhausted,
        Code::InvalidArgument | Code::Internal => Code::InvalidArgument,
        _ => return (status, false),
    };
    let limit = if code == Code::ResourceExhausted {
        " (--max-message-size)"
    } else {
        ""
    };
    let message = format!(
        "request {} of this stream cannot be read: {}{limit}; the {answered} before it were answered",
        answered + 1,
        status.message()
    );
    (Status::new(code, cut(message, MAX_MESSAGE_BYTES)), true)
}

impl From<Error> for proto::StepError {
    fn from(err: Error) -> Self {
        let code = code_of(&err) as i32;
        let message = err.to_string();
        let retry_delay = match &err {
            Error::Unavailable {
                retry_after: Some(delay),
                ..
            } => prost_types::Duration::try_from(*delay).ok(),
            _ => None,
        };
        let violations = match err {
            Error::InvalidArgument(violations) => violations,
            Error::FailedPrecondition {
                subject: field,
                description,
                ..
            } => vec![FieldViolation::new(field, description)],
            Error::SessionNotFound(_)
            | Error::SessionExists(_)
            | Error::ResourceExhausted(_)
            | Error::PermissionDenied(_)
            | Error::Unauthenticated(_)
            | Error::Internal(_)
            | Error::Unavailable { .. } => Vec::new(),
        };
        let (message, violations) = fit(message, violations);
        proto::StepError {
            code,
            message,
            field_violations: violations
                .into_iter()
                .map(|v| proto::FieldViolation {
                    field: v.field,
                    description: v.description,
                })
                .collect(),
            retry_delay,
        }
    }
}

/// A short form of a batch item's error, when the batch's answer must
/// shrink to fit the message size limit: the code and the start of the
/// message, no field violations. At most `SHORT_ERROR_BYTES` of message.
pub fn shortened(error: &proto::StepError) -> proto::StepError {
    proto::StepError {
        code: error.code,
        message: cut(
            format!(
                "(shortened to fit the message size limit) {}",
                error.message
            ),
            SHORT_ERROR_BYTES,
        ),
        field_violations: Vec::new(),
        retry_delay: error.retry_delay,
    }
}

/// Most bytes of the message of a `shortened` error.
pub const SHORT_ERROR_BYTES: usize = 160;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Precondition;

    #[test]
    fn invalid_argument_carries_every_field_violation() {
        let err = Error::InvalidArgument(vec![
            FieldViolation::new("dt", "must be positive"),
            FieldViolation::new("attitude.roll", "must be finite"),
        ]);
        let status = Status::from(err);
        assert_eq!(status.code(), Code::InvalidArgument);
        let details = status.get_error_details();
        let fields: Vec<_> = details
            .bad_request()
            .expect("bad request details")
            .field_violations
            .iter()
            .map(|v| v.field.as_str())
            .collect();
        assert_eq!(fields, ["dt", "attitude.roll"]);
    }

    #[test]
    fn huge_statuses_are_cut_to_fit_the_headers() {
        let violations = (0..500)
            .map(|i| FieldViolation::new(format!("steps[{i}].attitude.roll"), "x".repeat(300)))
            .collect();
        let status = Status::from(Error::InvalidArgument(violations));
        assert!(status.message().len() <= MAX_MESSAGE_BYTES);
        assert!(
            status.message().ends_with("field violations left out)"),
            "{}",
            status.message()
        );
        let kept = violated_count(&status);
        assert!(kept > 0 && kept < 500);
        assert!(status.details().len() < 2 * (MAX_MESSAGE_BYTES + MAX_VIOLATION_BYTES));
        let status = Status::from(Error::SessionNotFound("é".repeat(10_000)));
        assert!(status.message().len() < 200, "{}", status.message());
    }

    fn violated_count(status: &Status) -> usize {
        status
            .get_error_details()
            .bad_request()
            .map_or(0, |b| b.field_violations.len())
    }

    #[test]
    fn step_error_uses_the_unary_code() {
        let err = Error::FailedPrecondition {
            precondition: Precondition::Sequence,
            subject: "sequence".into(),
            description: "went backwards".into(),
        };
        let step_error = proto::StepError::from(err);
        assert_eq!(step_error.code, Code::FailedPrecondition as i32);
        assert_eq!(step_error.field_violations[0].field, "sequence");
        assert_eq!(
            proto::StepError::from(Error::SessionNotFound("a".into())).code,
            Code::NotFound as i32
        );
    }
}
