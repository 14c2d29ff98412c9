//! How far a session is durable: the highest sequence number of it that the
//! state store has committed, written by the journal's writer after each
//! commit and read by the store into every step's answer.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

#[derive(Debug, Clone, Default)]
pub struct Mark(Arc<AtomicU64>);

impl Mark {
    /// A mark at `sequence` (a session read back from the store is durable
    /// as far as it was read).
    pub fn at(sequence: u64) -> Self {
        Self(Arc::new(AtomicU64::new(sequence)))
    }

    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Acquire)
    }

    /// Changes of one session are committed in the order they were made, so
    /// the last one committed is the mark (a reset lowers it to 0).
    pub(super) fn set(&self, sequence: u64) {
        self.0.store(sequence, Ordering::Release);
    }
}
