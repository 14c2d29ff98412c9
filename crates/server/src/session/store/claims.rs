//! Sessions of a store shared with other replicas (`--state-url`): a
//! replica claims a session when first asked for it, serves it while it
//! holds its lease, and drops its copy once the lease is another's.

use std::sync::MutexGuard;
use std::time::Duration;

use super::super::durability::{Claim, Lease, recover};
use super::super::observer::Removal;
use super::{SessionStore, lock};
use crate::error::{Error, Result};

/// Locks that claims of a shared store's sessions take, by id.
pub(super) const CLAIM_LOCKS: usize = 64;

impl SessionStore {
    /// With a shared store, makes sure that session `id`, if it exists
    /// anywhere, is here and held with at least half its lease left (a
    /// change made now lands before the lease could end): a copy whose lease
    /// is older is renewed, or, if another replica took the session since,
    /// dropped and the session claimed again. Another replica's session is
    /// `Unavailable` until its lease is given back or runs out. Without a
    /// shared store, nothing to do.
    pub(super) fn bring(&self, id: &str) -> Result<()> {
        let Some(shared) = &self.shared else {
            return Ok(());
        };
        if self.held_here(id) {
            return Ok(());
        }
        let _one = self.claim_lock(id);
        if self.held_here(id) {
            return Ok(());
        }
        // A lease that is old or ran out here, while no other replica took
        // the session, is renewed as it is: the copy here, and the changes it
        // has queued, are still the session.
        if let Some(lease) = self.lapsed_lease(id)
            && shared.reclaim(&lease).map_err(unreachable_store)?
        {
            return Ok(());
        }
        self.drop_unheld(id, true);
        match shared.claim(id).map_err(unreachable_store)? {
            Claim::Absent(lease) => {
                shared.release(&[lease]);
                Ok(())
            }
            Claim::Held { holder, remaining } => Err(held_elsewhere(id, &holder, remaining)),
            Claim::Stored(lease, stored) => {
                if self.len() >= self.config.max_sessions {
                    shared.release(&[lease]);
                    return Err(self.exhausted());
                }
                match recover(&**shared, vec![stored]) {
                    Ok(recovered) if !recovered.is_empty() => {
                        for recovered in recovered {
                            tracing::debug!(session_id = %id, sequence = recovered.durable, "session claimed from the shared state store");
                            self.insert_recovered(recovered, Some(lease.clone()));
                        }
                        Ok(())
                    }
                    // Unservable (its checkpoint is set aside): not found.
                    Ok(_) => {
                        shared.release(&[lease]);
                        Ok(())
                    }
                    Err(err) => {
                        shared.release(&[lease]);
                        Err(unreachable_store(err))
                    }
                }
            }
        }
    }

    /// The lock a claim of `id` holds.
    pub(super) fn claim_lock(&self, id: &str) -> MutexGuard<'_, ()> {
        use std::hash::{BuildHasher, RandomState};
        static HASHER: std::sync::OnceLock<RandomState> = std::sync::OnceLock::new();
        let hash = HASHER.get_or_init(RandomState::new).hash_one(id);
        let at = usize::try_from(hash % CLAIM_LOCKS as u64).unwrap_or(0);
        lock(&self.claiming[at])
    }

    /// The lease of this replica's copy of `id`, if it is not fresh and
    /// was not lost to another replica.
    pub(super) fn lapsed_lease(&self, id: &str) -> Option<Lease> {
        let entry = self.sessions.get(id)?;
        let slot = lock(entry.value());
        let lease = slot.mark.lease()?;
        (!lease.fresh() && !lease.is_lost()).then(|| lease.clone())
    }

    pub(super) fn held_here(&self, id: &str) -> bool {
        self.sessions
            .get(id)
            .is_some_and(|entry| lock(entry.value()).mark.fresh())
    }

    /// Drops this replica's copy of `id` if its lease is no longer held
    /// (the shared store keeps the session: this is not a delete). Unless
    /// `lost` says another replica has it, a copy whose changes are not all
    /// committed is kept: a claim now would read the session without them.
    pub(super) fn drop_unheld(&self, id: &str, lost: bool) {
        let removed = self.sessions.remove_if(id, |_, slot| {
            let mark = &lock(slot).mark;
            !mark.held() && (lost || !mark.lease().is_some_and(Lease::has_pending))
        });
        if let Some((key, slot)) = removed {
            tracing::debug!(session_id = %key, "session released: its lease ran out or was taken");
            self.forget(&key);
            self.observer.removed(lock(&slot).kind(), Removal::Released);
        }
    }

    /// With a shared store, the lease a new session `key` is created under
    /// (`SessionExists` when it exists here or in the store, or another
    /// replica holds it); `None` without one. Called under `claiming`.
    pub(super) fn claim_new(&self, key: &str) -> Result<Option<Lease>> {
        let Some(shared) = &self.shared else {
            return Ok(None);
        };
        if self.sessions.contains_key(key) {
            return Err(Error::SessionExists(key.to_owned()));
        }
        match shared.claim(key).map_err(unreachable_store)? {
            Claim::Absent(lease) => Ok(Some(lease)),
            Claim::Stored(lease, _) => {
                shared.release(&[lease]);
                Err(Error::SessionExists(key.to_owned()))
            }
            Claim::Held { .. } => Err(Error::SessionExists(key.to_owned())),
        }
    }

    /// Gives a lease back that no session took.
    pub(super) fn unclaim(&self, lease: Option<Lease>) {
        if let (Some(shared), Some(lease)) = (&self.shared, lease) {
            shared.release(&[lease]);
        }
    }
}

/// A shared store that did not answer a claim: the call may be retried.
pub(super) fn unreachable_store(err: super::super::durability::BackendError) -> Error {
    Error::Unavailable {
        reason: format!("the shared state store did not answer: {err}"),
        retry_after: None,
    }
}

pub(super) fn held_elsewhere(id: &str, holder: &str, remaining: Duration) -> Error {
    Error::Unavailable {
        reason: format!(
            "session {} is held by replica {} for up to {} ms more (its lease); retry",
            skyhold_control::echo(id),
            skyhold_control::echo(holder),
            remaining.as_millis()
        ),
        retry_after: Some(remaining),
    }
}
