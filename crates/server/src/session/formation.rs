//! Formations: a fixed list of sessions stepped together, row by row, for
//! as long as the stream that opened it lives.
//!
//! The rules, in one place: a formation holds at least one and at most
//! `MAX_BATCH_STEPS` sessions, each named once by a valid id, and is
//! refused whole otherwise (INVALID_ARGUMENT, each bad id named). Whether
//! the sessions exist is asked per row, at the open and at every step, so a
//! formation may be opened before all of its sessions are created. Each
//! step of a formation is a batch of one step per row under the batch
//! rules, its errors named under `rows[i]`.

use std::collections::HashMap;
use std::collections::hash_map::Entry;

use skyhold_control::{FieldViolation, StepInput};

use super::batch::{AnswerSize, BatchStep, MAX_BATCH_STEPS};
use super::caller::Caller;
use super::controller_session::StepRecord;
use super::id::id_violation;
use super::store::SessionStore;
use crate::error::{Error, Result};

/// Most ids named in the error refusing a formation: enough to fix them,
/// few enough that the status fits in its trailer.
const MAX_NAMED_IDS: usize = 16;

/// The sessions of one formation, in row order, checked by `open`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Formation {
    ids: Vec<String>,
}

/// One row of a formation step, as converted from the request.
#[derive(Debug, Clone)]
pub struct FormationRow {
    pub sequence: u64,
    /// The last sequence the client saw accepted (0: not said).
    pub previous_sequence: u64,
    pub input: StepInput,
}

impl Formation {
    /// Checks `ids` under the rules above; `field` names them in errors.
    /// `answer` is the transport's bound on the answer to one step of this
    /// formation: if it cannot fit, no step could be answered, so the open
    /// is refused (RESOURCE_EXHAUSTED).
    pub fn open(ids: Vec<String>, field: &str, answer: AnswerSize) -> Result<Self> {
        let mut violations = Vec::new();
        if ids.is_empty() {
            violations.push(FieldViolation::new(field, "names no session"));
        }
        if ids.len() > MAX_BATCH_STEPS {
            violations.push(FieldViolation::new(
                field,
                format!(
                    "{} sessions; a formation holds at most {MAX_BATCH_STEPS}",
                    ids.len()
                ),
            ));
        }
        let mut first: HashMap<&str, usize> = HashMap::with_capacity(ids.len());
        let mut bad = 0usize;
        for (i, id) in ids.iter().enumerate() {
            let path = format!("{field}[{i}]");
            let violation = id_violation(&path, id).or_else(|| match first.entry(id) {
                Entry::Occupied(e) => Some(FieldViolation::new(
                    &path,
                    format!(
                        "the session is already in the formation as {field}[{}]",
                        e.get()
                    ),
                )),
                Entry::Vacant(e) => {
                    e.insert(i);
                    None
                }
            });
            if let Some(violation) = violation {
                bad += 1;
                if bad <= MAX_NAMED_IDS {
                    violations.push(violation);
                }
            }
        }
        if bad > MAX_NAMED_IDS {
            violations.push(FieldViolation::new(
                field,
                format!("{} more ids are invalid or repeated", bad - MAX_NAMED_IDS),
            ));
        }
        if !violations.is_empty() {
            return Err(Error::InvalidArgument(violations));
        }
        answer.fits(
            &format!("a step of these {} sessions", ids.len()),
            "open a smaller formation, or one without estimates",
        )?;
        Ok(Self { ids })
    }

    pub fn ids(&self) -> &[String] {
        &self.ids
    }

    pub fn len(&self) -> usize {
        self.ids.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }
}

impl SessionStore {
    /// Each row's last accepted sequence number, or why its session cannot
    /// be read.
    pub fn open_formation(&self, caller: &Caller, formation: &Formation) -> Vec<Result<u64>> {
        formation
            .ids
            .iter()
            .enumerate()
            .map(|(i, id)| {
                self.get(caller, id)
                    .map(|summary| summary.last_sequence)
                    .map_err(|e| e.prefixed(&format!("rows[{i}]")))
            })
            .collect()
    }

    /// Steps every row of `formation` once; `rows` holds one entry per row,
    /// in order (the caller checked the count when it decoded them).
    pub fn step_formation(
        &self,
        caller: &Caller,
        formation: &Formation,
        rows: Vec<FormationRow>,
    ) -> Vec<Result<StepRecord>> {
        debug_assert_eq!(rows.len(), formation.len());
        let steps = formation
            .ids
            .iter()
            .zip(rows)
            .map(|(id, row)| BatchStep {
                session_id: id,
                sequence: row.sequence,
                previous_sequence: row.previous_sequence,
                input: Ok(row.input),
            })
            .collect();
        // The ids are distinct (`open`): no row is stepped by another.
        self.step_each(caller, steps, vec![None; formation.len()], "rows")
    }
}
