//! Batches: many sessions stepped by one request (a formation of a swarm).
//!
//! The rules, in one place: a batch holds at most `MAX_BATCH_STEPS` steps;
//! one that is too large, or that the caller found malformed as a whole, is
//! refused before any session is stepped (INVALID_ARGUMENT), and so is one
//! whose answer could exceed the message size limit (RESOURCE_EXHAUSTED:
//! a step taken whose answer cannot be delivered would be lost); a session named twice is stepped
//! once, by its first occurrence, and each later one is answered with an
//! INVALID_ARGUMENT that names the first. Every step is answered, in
//! request order, with errors named under `steps[i]`.
//!
//! A batch's steps are independent (no session appears twice), so a large
//! one is split over the store's batch threads (`--batch-threads`): each
//! session's step is the same computation on whichever thread takes it, so
//! the answers are the same bits whatever the thread count.

use std::collections::HashMap;
use std::collections::hash_map::Entry;

use rayon::prelude::*;

use skyhold_control::{FieldViolation, StepInput};

use super::caller::Caller;
use super::controller_session::StepRecord;
use super::store::SessionStore;
use crate::error::{Error, Result};

/// Most steps in one batch: enough for a large swarm, small enough that one
/// request cannot hold the session locks for long.
pub const MAX_BATCH_STEPS: usize = 10_000;

/// Fewest steps one batch thread takes (about 30 µs of composite steps),
/// so that handing a share to another thread stays a small part of it.
pub const MIN_STEPS_PER_THREAD: usize = 32;

/// Name prefix of the batch threads (a Linux thread name holds 15 bytes).
pub const BATCH_THREAD: &str = "skyhold-batch";

pub(super) fn batch_pool(threads: usize) -> Option<rayon::ThreadPool> {
    if threads <= 1 {
        return None;
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("{BATCH_THREAD}-{i}"))
        .build()
        .inspect_err(|err| {
            tracing::warn!(%err, threads, "no batch threads: every batch is stepped on one thread");
        })
        .ok()
}

/// How large the answer to a batch can get, as the transport computed it
/// from the request, and the most it may be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AnswerSize {
    pub bound: usize,
    pub limit: usize,
}

impl AnswerSize {
    /// RESOURCE_EXHAUSTED, saying so and what to do (`advice`), when the
    /// answer to `what` could exceed the limit.
    pub(super) fn fits(self, what: &str, advice: &str) -> Result<()> {
        if self.bound <= self.limit {
            return Ok(());
        }
        Err(Error::ResourceExhausted(format!(
            "the answer to {what} could take {} bytes, over the message size limit of {} bytes (--max-message-size); {advice}",
            self.bound, self.limit
        )))
    }
}

/// One step of a batch, as converted from the request.
#[derive(Debug, Clone)]
pub struct BatchStep<'a> {
    pub session_id: &'a str,
    pub sequence: u64,
    /// The last sequence the client saw accepted (0: not said).
    pub previous_sequence: u64,
    pub input: Result<StepInput>,
}

impl SessionStore {
    /// Steps every session of a batch under the rules above. `violations`
    /// are the problems the caller found with the batch as a whole (an
    /// unknown response view, say): any of them, or too many steps, refuses
    /// the batch whole, with every violation named; so does an `answer`
    /// whose bound exceeds its limit.
    pub fn step_batch(
        &self,
        caller: &Caller,
        steps: Vec<BatchStep<'_>>,
        mut violations: Vec<FieldViolation>,
        answer: AnswerSize,
    ) -> Result<Vec<Result<StepRecord>>> {
        if steps.len() > MAX_BATCH_STEPS {
            violations.insert(
                0,
                FieldViolation::new(
                    "steps",
                    format!(
                        "{} steps; a batch holds at most {MAX_BATCH_STEPS}",
                        steps.len()
                    ),
                ),
            );
        }
        if !violations.is_empty() {
            return Err(Error::InvalidArgument(violations));
        }
        answer.fits(
            &format!("these {} steps", steps.len()),
            "no session was stepped: send fewer steps per batch",
        )?;
        let mut first: HashMap<&str, usize> = HashMap::with_capacity(steps.len());
        let earlier: Vec<Option<usize>> = steps
            .iter()
            .enumerate()
            .map(|(i, step)| {
                if step.session_id.is_empty() {
                    return None;
                }
                match first.entry(step.session_id) {
                    Entry::Occupied(e) => Some(*e.get()),
                    Entry::Vacant(e) => {
                        e.insert(i);
                        None
                    }
                }
            })
            .collect();
        Ok(self.step_each(caller, steps, earlier, "steps"))
    }

    /// Steps each of `steps` on its own, over the batch threads when there
    /// are enough of them: one answered with an error naming `earlier` when
    /// its session is stepped by an earlier one, errors named under
    /// `label[i]`, answers in request order.
    pub(super) fn step_each(
        &self,
        caller: &Caller,
        steps: Vec<BatchStep<'_>>,
        earlier: Vec<Option<usize>>,
        label: &str,
    ) -> Vec<Result<StepRecord>> {
        let one = |(i, (step, earlier)): (usize, (BatchStep<'_>, Option<usize>))| {
            match earlier {
                Some(j) => Err(self.rejected(Error::invalid(
                    "session_id",
                    format!(
                        "the session is already in {label}[{j}] of this batch (a session is \
                         stepped at most once per batch, whether or not that item is accepted)"
                    ),
                ))),
                None => self.step(
                    caller,
                    step.session_id,
                    step.sequence,
                    step.previous_sequence,
                    step.input,
                ),
            }
            .map_err(|e| e.prefixed(&format!("{label}[{i}]")))
        };
        match self.batch_pool() {
            Some(pool) if steps.len() >= 2 * MIN_STEPS_PER_THREAD => pool.install(|| {
                steps
                    .into_par_iter()
                    .zip(earlier)
                    .enumerate()
                    .with_min_len(MIN_STEPS_PER_THREAD)
                    .map(one)
                    .collect()
            }),
            _ => steps
                .into_iter()
                .zip(earlier)
                .enumerate()
                .map(one)
                .collect(),
        }
    }
}
