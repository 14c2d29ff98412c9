//! A replica's hold on one session of a store that replicas share.
//!
//! Exactly one replica steps a session at a time: it holds the session's
//! lease, a key in the shared store set only if absent, with an expiry,
//! whose value is a token fresh to each claim. Every write of the session
//! is made only if the key still holds that token (the store's scripts
//! check it in the same atomic step), so a replica that lost its lease,
//! paused past its expiry, say, cannot overwrite what the next holder wrote.
//! A sequence number could not fence this: a reset takes it back to 0.
//!
//! The holder renews the lease while the session is in use or has changes
//! the journal has not committed yet, and lets it run out otherwise: a session whose requests now reach another replica
//! (the router's ring changed) is free for it one lease later. Locally, a
//! lease counts as held until its deadline, set from the time a claim or a
//! renewal was *sent* (the store's expiry starts later), minus a margin for
//! clocks that run at different rates.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, OnceLock, Weak};
use std::time::{Duration, Instant};

#[derive(Debug, Clone)]
pub struct Lease(Arc<Inner>);

#[derive(Debug)]
pub(super) struct Inner {
    /// The session's id.
    id: Arc<str>,
    token: Arc<str>,
    /// Milliseconds since `origin()` after which the lease is not held.
    deadline: AtomicU64,
    /// The lease's time, ms.
    ttl: u64,
    /// Used since the last renewal.
    touched: AtomicBool,
    /// Changes submitted to the journal and not yet committed: the lease
    /// is renewed until they are, used or not.
    pending: AtomicU64,
    /// A write or renewal found another token: never held again.
    lost: AtomicBool,
}

/// The share of the lease's time kept as a margin against clock drift.
const MARGIN_DIVISOR: u32 = 10;

fn origin() -> Instant {
    static ORIGIN: OnceLock<Instant> = OnceLock::new();
    *ORIGIN.get_or_init(Instant::now)
}

fn millis(at: Instant) -> u64 {
    u64::try_from(at.saturating_duration_since(origin()).as_millis()).unwrap_or(u64::MAX)
}

impl Lease {
    /// A lease on session `id` under `token`, claimed by a request sent at
    /// `sent`, for `ttl`.
    pub fn new(id: Arc<str>, token: Arc<str>, sent: Instant, ttl: Duration) -> Self {
        let lease = Self(Arc::new(Inner {
            id,
            token,
            deadline: AtomicU64::new(0),
            ttl: u64::try_from(ttl.as_millis()).unwrap_or(u64::MAX),
            touched: AtomicBool::new(true),
            pending: AtomicU64::new(0),
            lost: AtomicBool::new(false),
        }));
        lease.renewed(sent, ttl);
        lease
    }

    pub fn id(&self) -> &str {
        &self.0.id
    }

    pub fn token(&self) -> &str {
        &self.0.token
    }

    pub fn held(&self) -> bool {
        !self.0.lost.load(Ordering::Acquire)
            && millis(Instant::now()) < self.0.deadline.load(Ordering::Acquire)
    }

    /// Whether at least half the lease's time is left: a change made now is
    /// committed, or the lease renewed by the next round, before it ends.
    /// A lease held but not fresh is renewed before the session is served.
    pub fn fresh(&self) -> bool {
        !self.0.lost.load(Ordering::Acquire)
            && millis(Instant::now()).saturating_add(self.0.ttl / 2)
                < self.0.deadline.load(Ordering::Acquire)
    }

    /// The session was used: renew the lease at the next round.
    pub fn touch(&self) {
        if !self.0.touched.load(Ordering::Relaxed) {
            self.0.touched.store(true, Ordering::Relaxed);
        }
    }

    /// Whether the session was used since the last call.
    pub(super) fn take_touched(&self) -> bool {
        self.0.touched.swap(false, Ordering::Relaxed)
    }

    /// A change under this lease was handed to the journal.
    pub(super) fn submitted(&self) {
        self.0.pending.fetch_add(1, Ordering::AcqRel);
    }

    /// The journal wrote (or was refused) a change under this lease.
    pub(super) fn committed(&self) {
        self.0.pending.fetch_sub(1, Ordering::AcqRel);
    }

    pub fn has_pending(&self) -> bool {
        self.0.pending.load(Ordering::Acquire) > 0
    }

    /// The store confirmed the lease by a request sent at `sent`.
    pub(super) fn renewed(&self, sent: Instant, ttl: Duration) {
        let until = sent + ttl - ttl / MARGIN_DIVISOR;
        self.0.deadline.store(millis(until), Ordering::Release);
    }

    /// The store holds another token: this replica must not serve the
    /// session any more.
    pub(super) fn lose(&self) {
        self.0.lost.store(true, Ordering::Release);
    }

    pub fn is_lost(&self) -> bool {
        self.0.lost.load(Ordering::Acquire)
    }

    pub(super) fn downgrade(&self) -> WeakLease {
        Arc::downgrade(&self.0)
    }

    pub(super) fn upgrade(weak: &WeakLease) -> Option<Self> {
        weak.upgrade().map(Self)
    }
}

/// A lease the renewer keeps track of without keeping it alive: once its
/// session is gone from this replica, it is not renewed.
pub(super) type WeakLease = Weak<Inner>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lease_is_held_until_its_deadline_unless_lost() {
        let lease = Lease::new(
            "a".into(),
            "r#1".into(),
            Instant::now(),
            Duration::from_secs(60),
        );
        assert!(lease.held());
        let stale = Lease::new(
            "a".into(),
            "r#2".into(),
            Instant::now() - Duration::from_secs(61),
            Duration::from_secs(60),
        );
        assert!(!stale.held());
        lease.lose();
        assert!(!lease.held());
        assert!(lease.take_touched());
        assert!(!lease.take_touched());
        lease.touch();
        assert!(lease.take_touched());
    }
}
