//! The one place sessions live. Everything that creates, finds, steps or
//! removes a session goes through `SessionStore`, and so does everything
//! that keeps them: with a state store (`durability`), each change is
//! handed to the journal under the session's lock, in the order it was
//! made, and each step's answer says how far the session is durable.
//!
//! Sessions sit in a sharded map (stepping one session takes a shard read
//! lock and that session's own mutex, so sessions step in parallel); an
//! ordered index of ids serves stable paging.

use std::collections::BTreeSet;
use std::ops::{Deref, DerefMut};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError, RwLock};
use std::time::Duration;

use dashmap::DashMap;
use dashmap::mapref::entry::Entry;

use skyhold_control::{
    AirframeModel, Controller, ControllerConfig, ControllerKind, FieldViolation, StepInput,
};

use super::batch::batch_pool;
use super::caller::{Access, Caller};
use super::controller_session::{Session, SessionSnapshot, SessionSummary, StepRecord};
use super::durability::{Journal, Mark, Recovered, Shared};
use super::id::{generate_id, id_violation, require_id};
use super::observer::{Removal, StoreObserver, Unobserved};
use super::page_token::PageTokens;
use crate::error::{Error, Result};

mod claims;
mod eviction;
mod keeping;
mod listing;
#[cfg(test)]
mod tests;

/// Page size when a request asks for 0, and the largest page served.
pub const DEFAULT_PAGE_SIZE: usize = 100;
pub const MAX_PAGE_SIZE: usize = 1000;

/// What a new session is made of, as the request gave it.
#[derive(Debug, Clone, PartialEq)]
pub struct NewSession {
    /// Empty lets the store choose one.
    pub id: String,
    pub kind: ControllerKind,
    /// Empty means `default`.
    pub preset: String,
    /// The vehicle the preset is described, when the request gives one.
    pub airframe: Option<AirframeModel>,
}

#[derive(Debug, Clone, Copy)]
pub struct StoreConfig {
    /// Creating a session past this many is `ResourceExhausted`.
    pub max_sessions: usize,
    /// Sessions unused for this long are evicted; `None` keeps them forever.
    pub idle_ttl: Option<Duration>,
    /// With a state store: a session is checkpointed whole after this many
    /// logged steps (at least 1).
    pub checkpoint_every: u64,
    /// Threads a large batch is split over; 1 steps every batch on the
    /// thread that received it.
    pub batch_threads: usize,
}

/// A session in the map, with what keeping it needs.
struct Slot {
    id: Arc<str>,
    session: Session,
    /// How far it is durable (unused without a state store).
    mark: Mark,
    /// Steps logged since its last checkpoint.
    logged: u64,
}

impl Deref for Slot {
    type Target = Session;
    fn deref(&self) -> &Session {
        &self.session
    }
}

impl DerefMut for Slot {
    fn deref_mut(&mut self) -> &mut Session {
        &mut self.session
    }
}

/// One page of `SessionStore::list`.
#[derive(Debug, Clone)]
pub struct Page {
    pub sessions: Vec<SessionSummary>,
    /// The token to pass as `page_token` for the next page; empty on the last page.
    pub next_page_token: String,
    /// Sessions the caller may see: all of them for an admin or with
    /// authentication off, else the caller's own.
    pub total: usize,
}

/// A session as the map holds it. Boxed: the table keeps spare buckets
/// (its load stays between about 45% and 87%), and with the slot itself in
/// the bucket, some kilobytes, those spares were resident memory too
/// (docs/benchmarks.md, "Session memory").
type Held = Box<Mutex<Slot>>;

pub struct SessionStore {
    sessions: DashMap<Arc<str>, Held>,
    index: RwLock<BTreeSet<Arc<str>>>,
    count: AtomicUsize,
    config: StoreConfig,
    page_tokens: PageTokens,
    observer: Arc<dyn StoreObserver>,
    journal: Option<Journal>,
    /// The batch threads (`batch.rs`); none for one thread.
    batch_pool: Option<rayon::ThreadPool>,
    /// A store shared with other replicas: sessions are claimed from it.
    shared: Option<Arc<dyn Shared>>,
    /// One held while a session is claimed, chosen by its id, so that one
    /// claim of an id runs at a time while other ids' claims go on.
    claiming: Box<[Mutex<()>]>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // Controllers leave their state unchanged on error and do not panic on
    // bad input; a poisoned lock still holds a consistent session.
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl SessionStore {
    pub fn new(config: StoreConfig) -> Self {
        Self::observed(config, Arc::new(Unobserved))
    }

    /// A store that tells `observer` what happens to its sessions.
    pub fn observed(config: StoreConfig, observer: Arc<dyn StoreObserver>) -> Self {
        Self {
            sessions: DashMap::new(),
            index: RwLock::new(BTreeSet::new()),
            count: AtomicUsize::new(0),
            config,
            page_tokens: PageTokens::new(),
            observer,
            journal: None,
            batch_pool: batch_pool(config.batch_threads),
            shared: None,
            claiming: (0..claims::CLAIM_LOCKS).map(|_| Mutex::new(())).collect(),
        }
    }

    pub(super) fn batch_pool(&self) -> Option<&rayon::ThreadPool> {
        self.batch_pool.as_ref()
    }

    /// A store whose changes go to `journal`, holding the sessions a state
    /// store gave back (`recover`); those that changed in coming back are
    /// written anew.
    pub fn durable(
        config: StoreConfig,
        observer: Arc<dyn StoreObserver>,
        journal: Journal,
        recovered: Vec<Recovered>,
    ) -> Self {
        let mut store = Self::observed(config, observer);
        store.journal = Some(journal);
        if recovered.len() > config.max_sessions {
            tracing::warn!(
                sessions = recovered.len(),
                max_sessions = config.max_sessions,
                "more sessions restored than --max-sessions: none can be created until some are deleted"
            );
        }
        for recovered in recovered {
            store.insert_recovered(recovered, None);
        }
        store
    }

    /// A store whose sessions live in a store shared with other replicas
    /// (`--state-url`): none at start; each is claimed from it when it is
    /// first asked for, and served while this replica holds its lease.
    pub fn shared(
        config: StoreConfig,
        observer: Arc<dyn StoreObserver>,
        journal: Journal,
        shared: Arc<dyn Shared>,
    ) -> Self {
        let mut store = Self::observed(config, observer);
        store.journal = Some(journal);
        store.shared = Some(shared);
        store
    }

    pub fn len(&self) -> usize {
        self.count.load(Ordering::Acquire)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Creates a session: checks the id (empty lets the store choose one),
    /// resolves the configuration (`configure::resolve`: the preset, empty
    /// meaning `default`, the airframe and `configure`, the request's
    /// overrides, which report their own violations) and validates the
    /// result once, with every violation at once. Paths of the configuration
    /// are reported under `config.<kind>`. The session belongs to `caller`.
    pub fn create(
        &self,
        caller: &Caller,
        new: NewSession,
        configure: impl Fn(&mut ControllerConfig) -> Vec<FieldViolation>,
    ) -> Result<SessionSummary> {
        let mut violations = Vec::new();
        if !new.id.is_empty() {
            violations.extend(id_violation("session_id", &new.id));
        }
        let preset = if new.preset.is_empty() {
            skyhold_control::DEFAULT_PRESET.to_owned()
        } else {
            new.preset
        };
        let (config, found) =
            super::configure::resolve(new.kind, &preset, new.airframe.as_ref(), configure);
        violations.extend(found);
        let controller = match config {
            Some(config) if violations.is_empty() => Controller::new(&config)
                .map_err(|e| Error::from(e).prefixed(&format!("config.{}", new.kind)))?,
            _ => return Err(Error::InvalidArgument(violations)),
        };
        let id = (!new.id.is_empty()).then_some(new.id);
        let mut session = Session::new(String::new(), preset, controller, caller.owner());
        self.reserve()?;
        let inserted = loop {
            let key: Arc<str> = id.clone().unwrap_or_else(generate_id).into();
            let _one = self.shared.as_ref().map(|_| self.claim_lock(&key));
            let lease = match self.claim_new(&key) {
                Ok(lease) => lease,
                Err(Error::SessionExists(_)) if id.is_none() => continue,
                Err(err) => break Err(err),
            };
            match self.sessions.entry(key.clone()) {
                Entry::Occupied(_) if id.is_some() => {
                    self.unclaim(lease);
                    break Err(Error::SessionExists(key.to_string()));
                }
                Entry::Occupied(_) => self.unclaim(lease),
                Entry::Vacant(vacant) => {
                    session.set_id(key.to_string());
                    let summary = session.summary();
                    vacant.insert(self.admitted(key.clone(), session, lease));
                    break Ok((key, summary));
                }
            }
        };
        match inserted {
            Ok((key, summary)) => {
                self.index
                    .write()
                    .unwrap_or_else(PoisonError::into_inner)
                    .insert(key);
                self.observer.created(summary.kind);
                Ok(summary)
            }
            Err(err) => {
                self.count.fetch_sub(1, Ordering::AcqRel);
                Err(err)
            }
        }
    }

    /// Takes one unit of the session limit, or says it is exhausted.
    fn reserve(&self) -> Result<()> {
        let max = self.config.max_sessions;
        self.count
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < max).then_some(n + 1)
            })
            .map(|_| ())
            .map_err(|_| self.exhausted())
    }

    fn exhausted(&self) -> Error {
        self.observer.session_limit_reached();
        Error::ResourceExhausted(format!(
            "the server holds its maximum of {} sessions",
            self.config.max_sessions
        ))
    }

    /// A step refused outside `step` (a batch's duplicate), told to the observer.
    pub(super) fn rejected(&self, err: Error) -> Error {
        self.observer.rejected(&err);
        err
    }

    /// Runs `f` on the session under its lock, once `caller` is found to
    /// have `access` to it.
    fn with<T>(
        &self,
        caller: &Caller,
        access: Access,
        id: &str,
        f: impl FnOnce(&mut Slot) -> T,
    ) -> Result<T> {
        require_id("session_id", id)?;
        // One lookup for a session here and fresh (every step in the steady
        // state); `bring` only when it is not (a shared store's claim or
        // lease renewal), then once more.
        let mut brought = false;
        loop {
            match self.sessions.get(id) {
                Some(entry) => {
                    let mut session = lock(entry.value());
                    if !brought && !session.mark.fresh() {
                        drop(session);
                        drop(entry);
                        self.bring(id)?;
                        brought = true;
                        continue;
                    }
                    caller.check(access, session.owner(), id)?;
                    if let Some(lease) = session.mark.lease() {
                        lease.touch();
                    }
                    return Ok(f(&mut session));
                }
                None if !brought && self.shared.is_some() => {
                    self.bring(id)?;
                    brought = true;
                }
                None => return Err(Error::SessionNotFound(id.to_owned())),
            }
        }
    }

    pub fn get(&self, caller: &Caller, id: &str) -> Result<SessionSummary> {
        self.with(caller, Access::Read, id, |s| {
            s.touch();
            s.summary()
        })
    }

    /// Back to the initial state; a failed session is ready again.
    pub fn reset(&self, caller: &Caller, id: &str) -> Result<SessionSummary> {
        self.with(caller, Access::Write, id, |s| {
            s.reset();
            self.checkpoint(s);
            s.summary()
        })
    }

    /// Steps one session (see `Session::step` for the sequence rules and
    /// `previous`); `input` is the step as converted from the request, or
    /// why it could not be. A panic inside the step is contained here: this
    /// request gets `Internal`, the session is marked failed (it is not
    /// trusted again until reset), and every other session goes on.
    pub fn step(
        &self,
        caller: &Caller,
        id: &str,
        sequence: u64,
        previous: u64,
        input: Result<StepInput>,
    ) -> Result<StepRecord> {
        let result = self.with(caller, Access::Write, id, |s| {
            let steps_before = s.step_count();
            let logged = input.as_ref().ok().copied();
            let mut result = match catch_unwind(AssertUnwindSafe(|| {
                s.session.step(sequence, previous, input)
            })) {
                Ok(result) => result,
                Err(panic) => {
                    let what = panic_message(panic.as_ref());
                    tracing::error!(session_id = %id, sequence, panic = %what, "a step panicked: session marked failed");
                    s.fail(format!("step {sequence} panicked: {what}"));
                    self.checkpoint(s);
                    Err(Error::Internal(format!(
                        "step {sequence} of session {} failed inside the server; the session is marked failed until it is reset",
                        skyhold_control::echo(id)
                    )))
                }
            };
            if let Ok(record) = &mut result {
                // A retry answers the cached record and leaves the count.
                if s.step_count() == steps_before {
                    self.observer.retried(s.kind());
                } else {
                    self.observer.stepped(s.kind(), record);
                    if let Some(input) = logged {
                        self.log_step(s, sequence, input);
                    }
                }
                record.durable_sequence = self.journal.as_ref().map(|_| s.mark.get());
            }
            result
        });
        let result = result.and_then(|r| r);
        if let Err(err) = &result {
            self.observer.rejected(err);
        }
        result
    }

    /// The whole session, with what GetSession says of it.
    pub fn snapshot(&self, caller: &Caller, id: &str) -> Result<(SessionSummary, SessionSnapshot)> {
        self.with(caller, Access::Read, id, |s| {
            s.touch();
            (s.summary(), s.session.snapshot())
        })
    }

    /// Creates session `id` (empty: the snapshot's id) from a snapshot, or
    /// with `replace` takes the place of the session of that id. The caller
    /// must be the one the snapshot's session belongs to, and may write the
    /// session it replaces.
    pub fn restore(
        &self,
        caller: &Caller,
        id: &str,
        mut snapshot: SessionSnapshot,
        replace: bool,
    ) -> Result<SessionSummary> {
        if !id.is_empty() {
            snapshot.id = id.to_owned();
        }
        if let Some(violation) = id_violation("session_id", &snapshot.id) {
            return Err(Error::InvalidArgument(vec![violation]));
        }
        // A session that belonged to no one (a server without tokens)
        // belongs to whoever restores it.
        if snapshot.owner.is_none() {
            snapshot.owner = caller.owner().map(|o| o.to_string());
        }
        caller.check(Access::Write, snapshot.owner.as_deref(), &snapshot.id)?;
        let session = Session::restore(snapshot)?;
        let key: Arc<str> = session.id().into();
        let summary = session.summary();
        let kind = session.kind();
        self.bring(&key)?;
        if let Some(entry) = self.sessions.get(&key) {
            if !replace {
                return Err(Error::SessionExists(key.to_string()));
            }
            let mut slot = lock(entry.value());
            caller.check(Access::Write, slot.owner(), &key)?;
            let old = slot.kind();
            slot.session = session;
            self.checkpoint(&mut slot);
            self.observer.removed(old, Removal::Deleted);
            self.observer.created(kind);
            return Ok(summary);
        }
        self.reserve()?;
        let _one = self.shared.as_ref().map(|_| self.claim_lock(&key));
        let lease = match self.claim_new(&key) {
            Ok(lease) => lease,
            Err(err) => {
                self.count.fetch_sub(1, Ordering::AcqRel);
                return Err(err);
            }
        };
        match self.sessions.entry(key.clone()) {
            Entry::Occupied(_) => {
                self.count.fetch_sub(1, Ordering::AcqRel);
                self.unclaim(lease);
                Err(Error::SessionExists(key.to_string()))
            }
            Entry::Vacant(vacant) => {
                vacant.insert(self.admitted(key.clone(), session, lease));
                self.index
                    .write()
                    .unwrap_or_else(PoisonError::into_inner)
                    .insert(key);
                self.observer.created(kind);
                Ok(summary)
            }
        }
    }

    pub fn delete(&self, caller: &Caller, id: &str) -> Result<()> {
        require_id("session_id", id)?;
        self.bring(id)?;
        let mut refused = None;
        let removed = self.sessions.remove_if(id, |_, session| {
            let check = caller.check(Access::Delete, lock(session).owner(), id);
            let allowed = check.is_ok();
            refused = check.err();
            if allowed {
                self.gone(&lock(session));
            }
            allowed
        });
        match (removed, refused) {
            (Some((key, session)), _) => {
                self.forget(&key);
                self.observer
                    .removed(lock(&session).kind(), Removal::Deleted);
                Ok(())
            }
            (None, Some(err)) => Err(err),
            (None, None) => Err(Error::SessionNotFound(id.to_owned())),
        }
    }

    fn forget(&self, key: &Arc<str>) {
        self.index
            .write()
            .unwrap_or_else(PoisonError::into_inner)
            .remove(key);
        self.count.fetch_sub(1, Ordering::AcqRel);
    }
}

/// What a caught panic said, if it said it as text.
fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    let text = panic
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| panic.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("(no message)");
    skyhold_control::echo(text)
}
