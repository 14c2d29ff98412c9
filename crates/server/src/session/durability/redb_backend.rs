//! The embedded state store: one redb file in `--state-dir`.
//!
//! Tables: `checkpoint` (session id -> sealed checkpoint), `label` (session
//! id -> kind, preset and owner, to show a damaged checkpoint for what it
//! was), `log` ((session id, first sequence) -> the session's steps of one
//! commit, each `[sequence u64 LE][length u8][step record]`) and `aside`
//! (checkpoints that could not be read, kept for an operator under "id
//! reason"). One log value per session and commit rather than per step:
//! a B-tree insert costs far more than the bytes, and a stream steps its
//! session several times within a commit interval; steps followed by a
//! checkpoint in the same commit are not written at all. Every commit is
//! `Durability::Immediate`: one fsync per group commit. redb locks the file,
//! so a second server on the same directory is refused.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use redb::{Database, DatabaseError, ReadableDatabase, ReadableTable, TableDefinition};

use super::recover::label;
use super::{Backend, BackendError, Change, Stored};
use crate::session::{checkpoint, step_log};

/// The file inside `--state-dir`.
pub const DATABASE_FILE: &str = "sessions.redb";

const CHECKPOINT: TableDefinition<&str, &[u8]> = TableDefinition::new("checkpoint");
const LABEL: TableDefinition<&str, &str> = TableDefinition::new("label");
const LOG: TableDefinition<(&str, u64), &[u8]> = TableDefinition::new("log");
const ASIDE: TableDefinition<&str, &[u8]> = TableDefinition::new("aside");

/// redb's page cache; its default (1 GiB) is too much for a container.
const CACHE_BYTES: usize = 64 << 20;

pub struct Redb {
    db: Database,
    path: PathBuf,
}

fn io(what: &str, path: &Path) -> impl Fn(redb::Error) -> BackendError {
    move |e| BackendError::Write(format!("{what} {}: {e}", path.display()))
}

impl Redb {
    /// Opens (or creates) the store in `dir`; a directory another server
    /// holds is `InUse`, naming it.
    pub fn open(dir: &Path) -> Result<Self, BackendError> {
        std::fs::create_dir_all(dir).map_err(|e| {
            BackendError::Open(format!(
                "cannot create the state directory {}: {e}",
                dir.display()
            ))
        })?;
        let path = dir.join(DATABASE_FILE);
        let db = Database::builder()
            .set_cache_size(CACHE_BYTES)
            .create(&path)
            .map_err(|e| match e {
                DatabaseError::DatabaseAlreadyOpen => BackendError::InUse(format!(
                    "the state directory {} is in use by another skyhold server (give this one its own --state-dir, or --state-dir '' to keep sessions in memory)",
                    dir.display()
                )),
                other => BackendError::Open(format!(
                    "cannot open the state store {}: {other}",
                    path.display()
                )),
            })?;
        let this = Self { db, path };
        // Every table exists from the start, so readers never meet a missing one.
        this.commit(&[])?;
        Ok(this)
    }
}

impl Backend for Redb {
    fn describe(&self) -> String {
        format!("redb file {}", self.path.display())
    }

    fn load(&self) -> Result<Vec<Stored>, BackendError> {
        let read = || -> Result<Vec<Stored>, redb::Error> {
            let tx = self.db.begin_read()?;
            let checkpoints = tx.open_table(CHECKPOINT)?;
            let labels = tx.open_table(LABEL)?;
            let log = tx.open_table(LOG)?;
            let mut stored = Vec::new();
            for entry in checkpoints.iter()? {
                let (id, bytes) = entry?;
                let id = id.value().to_owned();
                let label = labels.get(id.as_str())?.map(|l| l.value().to_owned());
                let mut steps = Vec::new();
                for entry in log.range((id.as_str(), 0u64)..=(id.as_str(), u64::MAX))? {
                    let (key, value) = entry?;
                    split_run(key.value().1, value.value(), &mut steps);
                }
                stored.push(Stored {
                    checkpoint: bytes.value().to_vec(),
                    id,
                    label,
                    log: steps,
                });
            }
            Ok(stored)
        };
        read().map_err(|e| {
            BackendError::Open(format!(
                "cannot read the state store {}: {e}",
                self.path.display()
            ))
        })
    }

    fn set_aside(&self, id: &str, reason: &str) -> Result<String, BackendError> {
        let key = format!("{id} {reason}");
        let write = || -> Result<(), redb::Error> {
            let tx = self.db.begin_write()?;
            {
                let mut checkpoints = tx.open_table(CHECKPOINT)?;
                let mut aside = tx.open_table(ASIDE)?;
                let bytes = checkpoints.remove(id)?.map(|b| b.value().to_vec());
                if let Some(bytes) = bytes {
                    aside.insert(key.as_str(), bytes.as_slice())?;
                }
                clear_log(&mut tx.open_table(LOG)?, id)?;
            }
            tx.commit()?;
            Ok(())
        };
        write().map_err(io("cannot set a checkpoint aside in", &self.path))?;
        Ok(format!(
            "table `aside` of {}, key {key:?}",
            self.path.display()
        ))
    }

    fn commit(&self, changes: &[Change]) -> Result<(), BackendError> {
        // Each session's steps of this commit after its last checkpoint in
        // it, as one value keyed by the first of them.
        let mut runs: HashMap<Arc<str>, (u64, Vec<u8>)> = HashMap::new();
        let mut write = || -> Result<(), redb::Error> {
            let tx = self.db.begin_write()?;
            {
                let mut checkpoints = tx.open_table(CHECKPOINT)?;
                let mut labels = tx.open_table(LABEL)?;
                let mut log = tx.open_table(LOG)?;
                tx.open_table(ASIDE)?;
                for change in changes {
                    match change {
                        Change::Checkpoint { id, snapshot, .. } => {
                            runs.remove(id);
                            let id: &str = id;
                            clear_log(&mut log, id)?;
                            checkpoints.insert(id, checkpoint::encode(snapshot).as_slice())?;
                            let label = label(
                                snapshot.controller.kind(),
                                &snapshot.preset,
                                snapshot.owner.as_deref(),
                            );
                            labels.insert(id, label.as_str())?;
                        }
                        Change::Step {
                            id,
                            sequence,
                            input,
                            ..
                        } => {
                            let (_, run) = runs
                                .entry(id.clone())
                                .or_insert_with(|| (*sequence, Vec::with_capacity(8 * RUN_ENTRY)));
                            run.extend_from_slice(&sequence.to_le_bytes());
                            let at = run.len();
                            run.push(0);
                            step_log::encode(input, run);
                            run[at] =
                                u8::try_from(run.len() - at - 1).expect("a record fits a byte");
                        }
                        Change::Delete { id, .. } => {
                            runs.remove(id);
                            let id: &str = id;
                            clear_log(&mut log, id)?;
                            checkpoints.remove(id)?;
                            labels.remove(id)?;
                        }
                    }
                }
                for (id, (first, run)) in runs.drain() {
                    log.insert((&*id, first), run.as_slice())?;
                }
            }
            tx.commit()?;
            Ok(())
        };
        write().map_err(io("cannot write to", &self.path))
    }
}

/// Removes the log of `id`: its values, found by their range (a few per
/// session, one per commit since its checkpoint), one by one.
fn clear_log(log: &mut redb::Table<(&str, u64), &[u8]>, id: &str) -> Result<(), redb::Error> {
    let firsts = log
        .range((id, 0u64)..=(id, u64::MAX))?
        .map(|e| e.map(|(key, _)| key.value().1))
        .collect::<Result<Vec<u64>, _>>()?;
    for first in firsts {
        log.remove((id, first))?;
    }
    Ok(())
}

/// Bytes of one step in a log value, at most.
const RUN_ENTRY: usize = 8 + 1 + step_log::MAX_RECORD;

/// The steps of one log value (keyed `first`), appended to `steps`; a value
/// cut short ends in a record that does not decode, so the session fails
/// there rather than skipping it.
fn split_run(first: u64, mut run: &[u8], steps: &mut Vec<(u64, Vec<u8>)>) {
    while !run.is_empty() {
        let Some((head, rest)) = run.split_at_checked(9) else {
            steps.push((first, run.to_vec()));
            return;
        };
        let sequence = u64::from_le_bytes(head[..8].try_into().expect("8 bytes"));
        let len = usize::from(head[8]);
        let Some((record, rest)) = rest.split_at_checked(len) else {
            steps.push((sequence, rest.to_vec()));
            return;
        };
        steps.push((sequence, record.to_vec()));
        run = rest;
    }
}
