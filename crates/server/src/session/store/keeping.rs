//! What the state store is handed: each session's checkpoints and
//! accepted steps, in the order they were made, under the session's lock;
//! and at shutdown, everything, committed.

use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex, PoisonError};

use skyhold_control::StepInput;

use super::super::controller_session::Session;
use super::super::durability::{Change, Journal, Lease, Mark, Recovered};
use super::{Held, SessionStore, Slot, lock};

impl SessionStore {
    /// Puts a session read back from the state store in the map, written
    /// anew if it changed in coming back.
    pub(super) fn insert_recovered(&self, recovered: Recovered, lease: Option<Lease>) {
        let Recovered {
            session,
            durable,
            rewrite,
        } = recovered;
        let id: Arc<str> = session.id().into();
        let kind = session.kind();
        let mut slot = Slot {
            id: id.clone(),
            session,
            mark: Mark::leased(durable, lease),
            logged: 0,
        };
        if rewrite {
            self.checkpoint(&mut slot);
        }
        self.sessions.insert(id.clone(), Box::new(Mutex::new(slot)));
        self.index
            .write()
            .unwrap_or_else(PoisonError::into_inner)
            .insert(id);
        self.count.fetch_add(1, Ordering::AcqRel);
        self.observer.created(kind);
    }

    /// What keeps the sessions, for the logs; `None` in memory only.
    pub fn describe_state(&self) -> Option<&str> {
        self.journal.as_ref().map(Journal::describe)
    }

    /// Whether steps are kept by a state store (their answers then say how
    /// far it has committed).
    pub fn keeps_steps(&self) -> bool {
        self.journal.is_some()
    }

    /// Whether answers wait for the state store (`--sync-commit`).
    pub fn sync_commit(&self) -> bool {
        self.journal.as_ref().is_some_and(Journal::sync_commit)
    }

    /// Completes once every change made before the call is committed (at
    /// once without a state store).
    pub fn settle(&self) -> impl Future<Output = ()> + Send + 'static + use<> {
        let settled = self.journal.as_ref().map(Journal::settle);
        async move {
            if let Some(settled) = settled {
                settled.await;
            }
        }
    }

    /// At shutdown: checkpoints every session with logged steps, commits
    /// everything and stops the writer. Blocks until it is written.
    pub fn close(&self) {
        let Some(journal) = &self.journal else {
            return;
        };
        let mut written = 0usize;
        for entry in &self.sessions {
            let mut slot = lock(entry.value());
            // A copy whose lease ran out may not be written; its log is
            // committed (it had nothing pending), so its next claim replays it.
            if slot.logged > 0 && slot.mark.held() {
                self.checkpoint(&mut slot);
                written += 1;
            }
        }
        journal.close();
        if let Some(shared) = &self.shared {
            let leases: Vec<Lease> = self
                .sessions
                .iter()
                .filter_map(|entry| lock(entry.value()).mark.lease().cloned())
                .collect();
            shared.release(&leases);
        }
        tracing::info!(
            checkpoints = written,
            sessions = self.len(),
            "state store closed: every session is committed"
        );
    }

    /// A new session's slot, its first checkpoint written (create and
    /// restore: nothing of it is durable yet).
    pub(super) fn admitted(&self, id: Arc<str>, session: Session, lease: Option<Lease>) -> Held {
        let mut slot = Slot {
            id,
            session,
            mark: Mark::leased(0, lease),
            logged: 0,
        };
        self.checkpoint(&mut slot);
        Box::new(Mutex::new(slot))
    }

    /// Hands the whole session to the journal (its log restarts).
    pub(super) fn checkpoint(&self, slot: &mut Slot) {
        if let Some(journal) = &self.journal {
            slot.logged = 0;
            journal.submit(Change::Checkpoint {
                id: slot.id.clone(),
                snapshot: Box::new(slot.session.snapshot()),
                mark: slot.mark.clone(),
            });
        }
    }

    /// Hands one accepted step to the journal, or the whole session when a
    /// checkpoint is due.
    pub(super) fn log_step(&self, slot: &mut Slot, sequence: u64, input: StepInput) {
        if let Some(journal) = &self.journal {
            slot.logged += 1;
            if slot.logged >= self.config.checkpoint_every {
                self.checkpoint(slot);
            } else {
                journal.submit(Change::Step {
                    id: slot.id.clone(),
                    sequence,
                    input,
                    mark: slot.mark.clone(),
                });
            }
        }
    }

    /// Tells the journal a session is gone; called under the map's lock, so
    /// that a session created again under the same id comes after it.
    pub(super) fn gone(&self, slot: &Slot) {
        if let Some(journal) = &self.journal {
            journal.submit(Change::Delete {
                id: slot.id.clone(),
                mark: slot.mark.clone(),
            });
        }
    }
}
