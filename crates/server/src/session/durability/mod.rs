//! Where sessions outlive the process.
//!
//! Steps are deterministic, so a session's exact state is its last
//! checkpoint (the whole session, encoded by `checkpoint`) plus the inputs
//! of the steps accepted after it (`step_log`), replayed in sequence order.
//! A `Backend` keeps both per session; the `Journal` hands it the store's
//! changes from a writer thread that group-commits them, so a step never
//! waits for the disk unless `--sync-commit` asks for it. `recover` turns
//! what a backend read back into sessions.
//!
//! - `redb_backend`: an embedded crash-safe file on one machine
//!   (`--state-dir DIR`, the default). Without a backend (`--state-dir ''`)
//!   the store keeps its sessions in memory only.
//! - `redis_backend`: Redis, shared by a replica set (`--state-url`), where
//!   a replica serves a session only under its lease (`lease`).

mod journal;
mod lease;
mod mark;
mod recover;
mod redb_backend;
mod redis_backend;

use std::sync::Arc;
use std::time::Duration;

use skyhold_control::StepInput;

use super::controller_session::SessionSnapshot;

pub use journal::{Journal, JournalConfig};
pub use lease::Lease;
pub use mark::Mark;
pub use recover::{Recovered, recover};
pub use redb_backend::{DATABASE_FILE, Redb};
pub use redis_backend::RedisStore;

/// One change of the store, in the order the store made it.
#[derive(Debug)]
pub enum Change {
    /// The session as a whole (created, reset, failed, every
    /// `--checkpoint-every` steps, at shutdown): it replaces what was
    /// stored, and the log before it is dropped.
    Checkpoint {
        id: Arc<str>,
        snapshot: Box<SessionSnapshot>,
        mark: Mark,
    },
    /// One accepted step, appended to the session's log.
    Step {
        id: Arc<str>,
        sequence: u64,
        input: StepInput,
        mark: Mark,
    },
    /// The session is gone (deleted, evicted): checkpoint and log.
    Delete { id: Arc<str>, mark: Mark },
}

impl Change {
    fn mark(&self) -> &Mark {
        match self {
            Change::Checkpoint { mark, .. }
            | Change::Step { mark, .. }
            | Change::Delete { mark, .. } => mark,
        }
    }

    /// The sequence number that is durable once this change is committed,
    /// and where to say so.
    fn durable(&self) -> Option<(&Mark, u64)> {
        match self {
            Change::Checkpoint { snapshot, mark, .. } => {
                Some((mark, snapshot.last.map_or(0, |r| r.sequence)))
            }
            Change::Step { sequence, mark, .. } => Some((mark, *sequence)),
            Change::Delete { .. } => None,
        }
    }
}

/// One session as a backend read it back at start.
#[derive(Debug)]
pub struct Stored {
    pub id: String,
    /// The checkpoint's bytes, not yet decoded.
    pub checkpoint: Vec<u8>,
    /// The controller kind and preset the session was created with (kept
    /// beside the checkpoint, so that a damaged checkpoint can still be
    /// shown for what it was).
    pub label: Option<String>,
    /// The steps logged after the checkpoint, in sequence order.
    pub log: Vec<(u64, Vec<u8>)>,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BackendError {
    /// Another server has the state open.
    #[error("{0}")]
    InUse(String),
    /// The state cannot be opened or read.
    #[error("{0}")]
    Open(String),
    /// A write failed; the journal retries it.
    #[error("{0}")]
    Write(String),
}

/// A place sessions are kept. The journal's writer thread is its only
/// writer; `load` and `set_aside` run at start, before the writer exists.
pub trait Backend: Send + Sync + 'static {
    /// What it is and where, for the logs.
    fn describe(&self) -> String;

    /// Every stored session.
    fn load(&self) -> Result<Vec<Stored>, BackendError>;

    /// Moves the checkpoint and log of `id` out of the way (kept apart for
    /// an operator to look at, under a key naming the session and `reason`);
    /// returns where it went.
    fn set_aside(&self, id: &str, reason: &str) -> Result<String, BackendError>;

    /// Writes `changes` in order, all or nothing.
    fn commit(&self, changes: &[Change]) -> Result<(), BackendError>;
}

/// What claiming a session of a shared store found.
#[derive(Debug)]
pub enum Claim {
    /// The store has no such session; this replica holds its lease (to
    /// create it, or to give the lease back).
    Absent(Lease),
    /// The session as stored; this replica holds its lease.
    Stored(Lease, Stored),
    /// Another replica holds the session, for up to `remaining` more.
    Held { holder: String, remaining: Duration },
}

/// A store that replicas share: a replica serves a session only while it
/// holds the session's lease, and writes it only under that lease.
pub trait Shared: Backend {
    /// Takes the lease of `id` unless another replica holds it, and reads
    /// the session back.
    fn claim(&self, id: &str) -> Result<Claim, BackendError>;

    /// Takes back a lease of this replica that ran out here, if no other
    /// replica took the session since (then the copy here is still the
    /// session, its queued changes included); `false`, and the lease
    /// lost, if one did.
    fn reclaim(&self, lease: &Lease) -> Result<bool, BackendError>;

    /// Gives `leases` back (their changes committed), so that another
    /// replica may take the sessions at once.
    fn release(&self, leases: &[Lease]);
}
