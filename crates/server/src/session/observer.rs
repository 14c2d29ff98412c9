//! What the store tells about what happens to its sessions, for whoever
//! counts it (the server's metrics). Only the store knows some of it: a
//! retried sequence is answered from the cache without stepping, and idle
//! sessions are evicted by the store itself.
//!
//! The calls are made on the request path, some under a session's lock:
//! an observer must be quick and must never block.

use std::time::Duration;

use skyhold_control::ControllerKind;

use super::controller_session::StepRecord;
use crate::error::Error;

/// Why a session left the store.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Removal {
    /// `DeleteSession`.
    Deleted,
    /// Idle past the TTL.
    Evicted,
    /// Its lease in a shared store ran out or was taken: the session is
    /// kept there, for another replica (or this one again) to serve.
    Released,
}

/// Every method does nothing unless overridden.
pub trait StoreObserver: Send + Sync {
    /// A session was created.
    fn created(&self, _kind: ControllerKind) {}
    /// A session was deleted or evicted.
    fn removed(&self, _kind: ControllerKind, _why: Removal) {}
    /// A session was refused because the store holds its maximum.
    fn session_limit_reached(&self) {}
    /// The controller took a step (not a retry).
    fn stepped(&self, _kind: ControllerKind, _record: &StepRecord) {}
    /// A retry of the last sequence was answered from the cache.
    fn retried(&self, _kind: ControllerKind) {}
    /// A step was refused (the session, if any, is unchanged).
    fn rejected(&self, _error: &Error) {}
    /// The state store committed `changes` in `took`; `pending` more were
    /// waiting when it finished (called from its writer thread).
    fn state_committed(&self, _changes: usize, _took: Duration, _pending: u64) {}
    /// A write of the state store failed (it is retried).
    fn state_commit_failed(&self) {}
}

/// The observer of a store nobody watches.
#[derive(Debug, Clone, Copy, Default)]
pub struct Unobserved;

impl StoreObserver for Unobserved {}
