//! From what a backend read back to sessions: each checkpoint decoded and
//! its log replayed (steps are deterministic, so the session answers its
//! next sequence number exactly as it would have without the restart).
//!
//! Nothing unreadable is silently reset. A checkpoint that does not decode
//! (damaged, or of a format this build does not read) is moved aside by the
//! backend and its session comes back FAILED, with the reason, under the
//! kind and preset it was created with, until it is reset (which starts it
//! over from that preset) or deleted. A log record that does not read, or
//! a step that does not replay, fails the session at the last step that
//! did.

use std::sync::Arc;

use skyhold_control::{Controller, ControllerKind};

use super::{Backend, BackendError, Stored};
use crate::session::controller_session::Session;
use crate::session::{checkpoint, step_log};

/// A session as it comes back, and whether the store must write it anew
/// (it changed in coming back: it failed, or it was rebuilt).
pub struct Recovered {
    pub session: Session,
    /// The last sequence read back: durable by definition.
    pub durable: u64,
    pub rewrite: bool,
}

/// The label kept beside a checkpoint: kind, preset, owner (one a line).
pub fn label(kind: ControllerKind, preset: &str, owner: Option<&str>) -> String {
    format!("{kind}\n{preset}\n{}", owner.unwrap_or_default())
}

/// Every stored session, in id order; an error only when the backend
/// cannot be read or written at all.
pub fn recover(backend: &dyn Backend, stored: Vec<Stored>) -> Result<Vec<Recovered>, BackendError> {
    let mut recovered = Vec::with_capacity(stored.len());
    for Stored {
        id,
        checkpoint: bytes,
        label: stored_label,
        log,
    } in stored
    {
        let snapshot = match checkpoint::decode(&bytes) {
            Ok(snapshot) => snapshot,
            Err(unreadable) => {
                let reason = format!("checkpoint unreadable: {unreadable}");
                let place = backend.set_aside(&id, &reason)?;
                tracing::error!(session_id = %id, %reason, moved_to = %place, "session not restored: its checkpoint was moved aside and the session is FAILED");
                match placeholder(&id, stored_label.as_deref(), &reason, &place) {
                    Some(session) => recovered.push(Recovered {
                        session,
                        durable: 0,
                        rewrite: true,
                    }),
                    None => {
                        tracing::error!(session_id = %id, "the session's kind is unknown too: it is not served (its checkpoint is kept aside)")
                    }
                }
                continue;
            }
        };
        let mut session = match Session::restore(snapshot) {
            Ok(session) => session,
            Err(err) => {
                tracing::error!(session_id = %id, %err, "session not restored");
                continue;
            }
        };
        let logged = log.len();
        let mut failed = false;
        for (sequence, record) in log {
            let replayed = step_log::decode(&record)
                .map_err(|e| e.to_string())
                .and_then(|input| {
                    session
                        .step(sequence, 0, Ok(input))
                        .map(drop)
                        .map_err(|e| e.to_string())
                });
            if let Err(why) = replayed {
                let reason = format!(
                    "step {sequence} of the state store's log does not replay ({why}); the session stopped at step {}",
                    session.last_sequence()
                );
                tracing::error!(session_id = %id, %reason, "session restored FAILED");
                session.fail(reason);
                failed = true;
                break;
            }
        }
        tracing::debug!(session_id = %id, logged, "session restored");
        recovered.push(Recovered {
            durable: session.last_sequence(),
            session,
            rewrite: failed,
        });
    }
    Ok(recovered)
}

/// A FAILED session standing for one whose checkpoint is unreadable: the
/// kind and preset it was created with, in their initial state.
fn placeholder(id: &str, label: Option<&str>, reason: &str, place: &str) -> Option<Session> {
    let mut parts = label?.split('\n');
    let kind: ControllerKind = parts.next()?.parse().ok()?;
    let preset = parts.next()?.to_owned();
    let owner = parts.next().filter(|o| !o.is_empty()).map(Arc::<str>::from);
    let config = skyhold_control::preset(kind, &preset).ok()?;
    let controller = Controller::new(&config).ok()?;
    let mut session = Session::new(id.to_owned(), preset, controller, owner);
    session.fail(format!(
        "{reason} (moved to {place}); the configuration shown is the preset's: reset starts the session over from it, or delete it"
    ));
    Some(session)
}
