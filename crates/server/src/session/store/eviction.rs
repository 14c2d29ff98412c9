//! Sessions idle past `--session-ttl` removed, by a task of their own.

use std::sync::{Arc, Weak};
use std::time::{Duration, Instant};

use super::super::observer::Removal;
use super::{SessionStore, lock};

impl SessionStore {
    /// Removes every session idle for at least the TTL; returns how many.
    /// A session in use right now is never evicted.
    pub fn evict_idle(&self, now: Instant) -> usize {
        if self.shared.is_some() {
            let unheld: Vec<Arc<str>> = self
                .sessions
                .iter()
                .filter(|e| e.value().try_lock().is_ok_and(|s| !s.mark.held()))
                .map(|e| e.key().clone())
                .collect();
            for key in unheld {
                self.drop_unheld(&key, false);
            }
        }
        let Some(ttl) = self.config.idle_ttl else {
            return 0;
        };
        let expired: Vec<Arc<str>> = self
            .sessions
            .iter()
            .filter(|e| e.value().try_lock().is_ok_and(|s| s.idle_for(now) >= ttl))
            .map(|e| e.key().clone())
            .collect();
        let mut evicted = 0;
        for key in expired {
            let removed = self.sessions.remove_if(&key, |_, s| {
                let Ok(slot) = s.try_lock() else {
                    return false;
                };
                let expired = slot.idle_for(now) >= ttl;
                if expired {
                    self.gone(&slot);
                }
                expired
            });
            if let Some((key, session)) = removed {
                tracing::info!(session_id = %key, "evicted idle session");
                self.forget(&key);
                self.observer
                    .removed(lock(&session).kind(), Removal::Evicted);
                evicted += 1;
            }
        }
        evicted
    }

    /// Starts the background task that evicts idle sessions (none without a
    /// TTL). It stops by itself once the store is dropped.
    pub fn spawn_evictor(self: &Arc<Self>) -> Option<tokio::task::JoinHandle<()>> {
        // With a shared store it also drops the copies whose lease ran out.
        let ttl = match (self.config.idle_ttl, &self.shared) {
            (Some(ttl), _) => ttl,
            (None, Some(_)) => Duration::from_secs(4),
            (None, None) => return None,
        };
        let period = (ttl / 4).clamp(Duration::from_millis(50), Duration::from_secs(30));
        let store: Weak<Self> = Arc::downgrade(self);
        Some(tokio::spawn(async move {
            let mut ticker = tokio::time::interval(period);
            ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                ticker.tick().await;
                let Some(store) = store.upgrade() else { break };
                store.evict_idle(Instant::now());
            }
        }))
    }
}
