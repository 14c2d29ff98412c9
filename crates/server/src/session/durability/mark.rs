//! How far a session is durable: the highest sequence number of it that the
//! state store has committed, written by the journal's writer after each
//! commit and read by the store into every step's answer; and, in a store
//! that replicas share, the lease under which this replica may write it.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use super::lease::Lease;

#[derive(Debug, Clone, Default)]
pub struct Mark(Arc<Inner>);

#[derive(Debug, Default)]
struct Inner {
    durable: AtomicU64,
    lease: Option<Lease>,
}

impl Mark {
    /// A mark at `sequence` (a session read back from the store is durable
    /// as far as it was read).
    pub fn at(sequence: u64) -> Self {
        Self::leased(sequence, None)
    }

    /// A mark at `sequence` of a session held under `lease`.
    pub fn leased(sequence: u64, lease: Option<Lease>) -> Self {
        Self(Arc::new(Inner {
            durable: AtomicU64::new(sequence),
            lease,
        }))
    }

    pub fn get(&self) -> u64 {
        self.0.durable.load(Ordering::Acquire)
    }

    /// Changes of one session are committed in the order they were made, so
    /// the last one committed is the mark (a reset lowers it to 0).
    pub(super) fn set(&self, sequence: u64) {
        self.0.durable.store(sequence, Ordering::Release);
    }

    /// The lease the session is held under; `None` in a store of its own.
    pub fn lease(&self) -> Option<&Lease> {
        self.0.lease.as_ref()
    }

    /// Whether this replica may still serve the session: always without a
    /// lease; with one, until it runs out or a write finds it taken.
    pub fn held(&self) -> bool {
        self.lease().is_none_or(Lease::held)
    }

    /// Whether the session may be served without renewing its lease first
    /// (`Lease::fresh`); always without a lease.
    pub fn fresh(&self) -> bool {
        self.lease().is_none_or(Lease::fresh)
    }
}
