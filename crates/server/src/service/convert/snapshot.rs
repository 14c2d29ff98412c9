//! Session snapshots to proto and back. The `state` bytes are the session
//! (the encoding of `session::checkpoint`); the other fields describe it,
//! and a snapshot whose description disagrees with its state is refused.

use skyhold_control::echo;
use skyhold_proto as proto;

use super::config::{kind_from_proto, overlay, proto_kind};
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
    let Some(info) = &snapshot.session else {
        return Err(Error::invalid(
            "snapshot.session",
            "required: the description of the state, as SnapshotSession gave it",
        ));
    };
    let disagree = disagreements(info, snapshot.last_response.as_ref(), &decoded);
    if !disagree.is_empty() {
        return Err(Error::InvalidArgument(disagree));
    }
    Ok(decoded)
}

/// Every field of the description that is not what the state says: the
/// state is what is restored, so an edited description would be ignored
/// silently otherwise.
fn disagreements(
    info: &proto::SessionInfo,
    last_response: Option<&proto::StepResponse>,
    decoded: &SessionSnapshot,
) -> Vec<FieldViolation> {
    let summary = decoded.summary();
    let held = summary.config.clone();
    let actual = session_info(summary);
    let mut disagree = Vec::new();
    let mut check = |field: &str, stated: String, actual: String| {
        if stated != actual {
            disagree.push(FieldViolation::new(
                format!("snapshot.session.{field}"),
                format!(
                    "says {}, but the state holds {}",
                    echo(&stated),
                    echo(&actual)
                ),
            ));
        }
    };
    let kind_name = |k: i32| match kind_from_proto(k) {
        Ok(kind) => kind.to_string(),
        Err(_) => format!("unknown kind {k}"),
    };
    check("session_id", info.session_id.clone(), actual.session_id);
    check("kind", kind_name(info.kind), kind_name(actual.kind));
    check("preset", info.preset.clone(), actual.preset);
    check(
        "step_count",
        info.step_count.to_string(),
        actual.step_count.to_string(),
    );
    check(
        "last_sequence",
        info.last_sequence.to_string(),
        actual.last_sequence.to_string(),
    );
    let state_name = |s: i32| match proto::SessionState::try_from(s) {
        Ok(state) => state.as_str_name().to_owned(),
        Err(_) => format!("unknown state {s}"),
    };
    check("state", state_name(info.state), state_name(actual.state));
    check(
        "state_reason",
        info.state_reason.clone(),
        actual.state_reason,
    );
    check("owner", info.owner.clone(), actual.owner);
    // The stated configuration laid over the state's must change nothing: a
    // description written before a field existed leaves it out, and one
    // written before a field was retired may still set it; both agree.
    let mut overlaid = held.clone();
    // (What today's contract refuses of it is not a disagreement.)
    let _ = overlay(&mut overlaid, info.config.as_ref());
    let stated_kind = info
        .config
        .as_ref()
        .and_then(|c| c.kind.as_ref())
        .map(proto_kind);
    if stated_kind.is_some_and(|k| k != held.kind()) || overlaid != held {
        disagree.push(FieldViolation::new(
            "snapshot.session.config",
            "is not the configuration the state holds",
        ));
    }
    let answer = decoded
        .last
        .as_ref()
        .map(|record| step_response(decoded.id.clone(), record));
    if last_response != answer.as_ref() {
        disagree.push(FieldViolation::new(
            "snapshot.last_response",
            match answer {
                Some(_) => "is not the answer the state holds for its last sequence",
                None => "must be unset: the state has not stepped",
            },
        ));
    }
    disagree
}
