//! Session snapshots to proto and back. The `state` bytes are the session
//! (the encoding of `session::checkpoint`); the other fields describe it,
//! and a snapshot whose description disagrees with its state is refused.

use skyhold_proto as proto;

use super::config::kind_from_proto;
use super::session::session_info;
use super::step::step_response;
use crate::error::{Error, FieldViolation, Result};
use crate::session::{SessionSnapshot, SessionSummary, checkpoint};

pub fn snapshot_to_proto(
    summary: SessionSummary,
    snapshot: &SessionSnapshot,
) -> proto::SessionSnapshot {
    proto::SessionSnapshot {
        format_version: checkpoint::FORMAT_VERSION,
        last_response: snapshot
            .last
            .as_ref()
            .map(|record| step_response(summary.id.clone(), record)),
        session: Some(session_info(summary)),
        state: checkpoint::encode(snapshot),
    }
}

/// The session a snapshot holds; every problem is a violation under
/// `snapshot.`.
pub fn snapshot_from_proto(snapshot: Option<proto::SessionSnapshot>) -> Result<SessionSnapshot> {
    let Some(snapshot) = snapshot else {
        return Err(Error::invalid("snapshot", "required"));
    };
    if snapshot.format_version != checkpoint::FORMAT_VERSION {
        return Err(Error::invalid(
            "snapshot.format_version",
            format!(
                "format version {} is not readable by this server (it reads {})",
                snapshot.format_version,
                checkpoint::FORMAT_VERSION
            ),
        ));
    }
    let decoded = checkpoint::decode(&snapshot.state).map_err(|unreadable| {
        let field = if unreadable.is_version() {
            "snapshot.format_version"
        } else {
            "snapshot.state"
        };
        Error::invalid(field, unreadable.to_string())
    })?;
    if let Some(info) = &snapshot.session {
        let last_sequence = decoded.last.map_or(0, |r| r.sequence);
        let mut disagree = Vec::new();
        let mut check = |field: &str, stated: String, actual: String| {
            if stated != actual {
                disagree.push(FieldViolation::new(
                    format!("snapshot.session.{field}"),
                    format!("says {stated}, but the state holds {actual}"),
                ));
            }
        };
        if let Ok(kind) = kind_from_proto(info.kind) {
            check(
                "kind",
                kind.to_string(),
                decoded.controller.kind().to_string(),
            );
        }
        check(
            "step_count",
            info.step_count.to_string(),
            decoded.step_count.to_string(),
        );
        check(
            "last_sequence",
            info.last_sequence.to_string(),
            last_sequence.to_string(),
        );
        if !disagree.is_empty() {
            return Err(Error::InvalidArgument(disagree));
        }
    }
    Ok(decoded)
}
