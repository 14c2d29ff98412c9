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
use std::ops::{Bound, Deref, DerefMut};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError, RwLock, Weak};
use std::time::{Duration, Instant};

use dashmap::DashMap;
use dashmap::mapref::entry::Entry;

use skyhold_control::{
    AirframeModel, Controller, ControllerConfig, ControllerKind, FieldViolation, StepInput,
};

use super::batch::batch_pool;
use super::caller::{Access, Caller};
use super::controller_session::{Session, SessionSnapshot, SessionSummary, StepRecord};
use super::durability::{Change, Claim, Journal, Lease, Mark, Recovered, Shared, recover};
use super::id::{generate_id, id_violation, require_id};
use super::observer::{Removal, StoreObserver, Unobserved};
use super::page_token::PageTokens;
use crate::error::{Error, Result};

/// Locks that claims of a shared store's sessions take, by id.
const CLAIM_LOCKS: usize = 64;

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
            claiming: (0..CLAIM_LOCKS).map(|_| Mutex::new(())).collect(),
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

    /// Puts a session read back from the state store in the map, written
    /// anew if it changed in coming back.
    fn insert_recovered(&self, recovered: Recovered, lease: Option<Lease>) {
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

    /// With a shared store, makes sure that session `id`, if it exists
    /// anywhere, is here and held with at least half its lease left (a
    /// change made now lands before the lease could end): a copy whose lease
    /// is older is renewed, or, if another replica took the session since,
    /// dropped and the session claimed again. Another replica's session is
    /// `Unavailable` until its lease is given back or runs out. Without a
    /// shared store, nothing to do.
    fn bring(&self, id: &str) -> Result<()> {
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
    fn claim_lock(&self, id: &str) -> MutexGuard<'_, ()> {
        use std::hash::{BuildHasher, RandomState};
        static HASHER: std::sync::OnceLock<RandomState> = std::sync::OnceLock::new();
        let hash = HASHER.get_or_init(RandomState::new).hash_one(id);
        let at = usize::try_from(hash % CLAIM_LOCKS as u64).unwrap_or(0);
        lock(&self.claiming[at])
    }

    /// The lease of this replica's copy of `id`, if it is not fresh and
    /// was not lost to another replica.
    fn lapsed_lease(&self, id: &str) -> Option<Lease> {
        let entry = self.sessions.get(id)?;
        let slot = lock(entry.value());
        let lease = slot.mark.lease()?;
        (!lease.fresh() && !lease.is_lost()).then(|| lease.clone())
    }

    fn held_here(&self, id: &str) -> bool {
        self.sessions
            .get(id)
            .is_some_and(|entry| lock(entry.value()).mark.fresh())
    }

    /// Drops this replica's copy of `id` if its lease is no longer held
    /// (the shared store keeps the session: this is not a delete). Unless
    /// `lost` says another replica has it, a copy whose changes are not all
    /// committed is kept: a claim now would read the session without them.
    fn drop_unheld(&self, id: &str, lost: bool) {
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
    fn claim_new(&self, key: &str) -> Result<Option<Lease>> {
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
    fn unclaim(&self, lease: Option<Lease>) {
        if let (Some(shared), Some(lease)) = (&self.shared, lease) {
            shared.release(&[lease]);
        }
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
    fn admitted(&self, id: Arc<str>, session: Session, lease: Option<Lease>) -> Held {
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
    fn checkpoint(&self, slot: &mut Slot) {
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
    fn log_step(&self, slot: &mut Slot, sequence: u64, input: StepInput) {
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
    fn gone(&self, slot: &Slot) {
        if let Some(journal) = &self.journal {
            journal.submit(Change::Delete {
                id: slot.id.clone(),
                mark: slot.mark.clone(),
            });
        }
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

    /// The sessions `caller` may see, in id order after `page_token` (from
    /// a previous page of the same caller; empty for the first page).
    /// Sessions created or deleted between pages never make a page repeat
    /// or skip the others.
    pub fn list(&self, caller: &Caller, page_size: usize, page_token: &str) -> Result<Page> {
        let page_size = match page_size {
            0 => DEFAULT_PAGE_SIZE,
            n => n.min(MAX_PAGE_SIZE),
        };
        let scope = match caller {
            Caller::Anonymous => "",
            Caller::Named { name, .. } => name,
        };
        let after = if page_token.is_empty() {
            None
        } else {
            Some(self.page_tokens.check(scope, page_token)?)
        };
        let start = after.as_deref().map_or(Bound::Unbounded, Bound::Excluded);
        let visible = |id: &str| -> Option<SessionSummary> {
            let entry = self.sessions.get(id)?;
            let session = lock(entry.value());
            caller
                .may(Access::Read, session.owner())
                .then(|| session.summary())
        };
        let ids: Vec<Arc<str>> = {
            let index = self.index.read().unwrap_or_else(PoisonError::into_inner);
            let range = index.range::<str, _>((start, Bound::Unbounded)).cloned();
            // Everyone's sessions: the page and one more say it all. Only
            // the caller's: they are found by looking at each.
            if caller.sees_all() {
                range.take(page_size + 1).collect()
            } else {
                range.collect()
            }
        };
        let mut sessions = Vec::with_capacity(page_size.min(ids.len()));
        let mut more = false;
        for id in &ids {
            if let Some(summary) = visible(id) {
                if sessions.len() == page_size {
                    more = true;
                    break;
                }
                sessions.push(summary);
            }
        }
        let next_page_token = match (more, sessions.last()) {
            (true, Some(last)) => self.page_tokens.issue(scope, &last.id),
            _ => String::new(),
        };
        let total = if caller.sees_all() {
            self.len()
        } else {
            self.sessions
                .iter()
                .filter(|e| caller.may(Access::Read, lock(e.value()).owner()))
                .count()
        };
        Ok(Page {
            sessions,
            next_page_token,
            total,
        })
    }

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

/// A shared store that did not answer a claim: the call may be retried.
fn unreachable_store(err: super::durability::BackendError) -> Error {
    Error::Unavailable {
        reason: format!("the shared state store did not answer: {err}"),
        retry_after: None,
    }
}

fn held_elsewhere(id: &str, holder: &str, remaining: Duration) -> Error {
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

/// What a caught panic said, if it said it as text.
fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    let text = panic
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| panic.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("(no message)");
    skyhold_control::echo(text)
}

#[cfg(test)]
mod tests {
    use super::*;
    use skyhold_control::ControllerKind;

    fn store(max_sessions: usize, idle_ttl: Option<Duration>) -> SessionStore {
        SessionStore::new(StoreConfig {
            max_sessions,
            idle_ttl,
            checkpoint_every: 1000,
            batch_threads: 1,
        })
    }

    fn cascade(id: &str) -> NewSession {
        NewSession {
            id: id.into(),
            kind: ControllerKind::Cascade,
            preset: String::new(),
            airframe: None,
        }
    }

    const ANYONE: &Caller = &Caller::Anonymous;

    fn create(s: &SessionStore, id: &str) -> Result<SessionSummary> {
        s.create(ANYONE, cascade(id), |_| Vec::new())
    }

    #[test]
    fn create_get_delete_and_limits() {
        let s = store(2, None);
        create(&s, "a").unwrap();
        assert_eq!(create(&s, "a"), Err(Error::SessionExists("a".into())));
        let chosen = create(&s, "").unwrap();
        assert!(chosen.id.starts_with("s-"));
        assert!(matches!(create(&s, "c"), Err(Error::ResourceExhausted(_))));
        assert!(matches!(
            create(&s, "bad id"),
            Err(Error::InvalidArgument(_))
        ));
        s.delete(ANYONE, "a").unwrap();
        assert_eq!(
            s.delete(ANYONE, "a"),
            Err(Error::SessionNotFound("a".into()))
        );
        assert_eq!(s.get(ANYONE, "a"), Err(Error::SessionNotFound("a".into())));
        create(&s, "c").unwrap();
        assert_eq!(s.len(), 2);
    }

    #[test]
    fn pages_are_in_id_order_and_complete() {
        let s = store(100, None);
        for i in (0..25).rev() {
            create(&s, &format!("d{i:02}")).unwrap();
        }
        let (mut seen, mut token) = (Vec::new(), String::new());
        loop {
            let page = s.list(ANYONE, 10, &token).unwrap();
            assert_eq!(page.total, 25);
            seen.extend(page.sessions.into_iter().map(|p| p.id));
            if page.next_page_token.is_empty() {
                break;
            }
            token = page.next_page_token;
        }
        let expected: Vec<String> = (0..25).map(|i| format!("d{i:02}")).collect();
        assert_eq!(seen, expected);
    }

    #[test]
    fn owners_see_and_touch_only_their_own_and_admins_list_and_delete_all() {
        let s = store(100, None);
        let (alice, bob) = (Caller::named("alice", false), Caller::named("bob", false));
        let ops = Caller::named("ops", true);
        for i in 0..5 {
            s.create(&alice, cascade(&format!("a{i}")), |_| Vec::new())
                .unwrap();
            s.create(&bob, cascade(&format!("b{i}")), |_| Vec::new())
                .unwrap();
        }
        let page = s.list(&alice, 2, "").unwrap();
        assert_eq!(page.total, 5);
        let next = s.list(&alice, 10, &page.next_page_token).unwrap();
        let ids: Vec<_> = page
            .sessions
            .iter()
            .chain(&next.sessions)
            .map(|p| p.id.clone())
            .collect();
        assert_eq!(ids, ["a0", "a1", "a2", "a3", "a4"]);
        assert!(s.list(&bob, 2, &page.next_page_token).is_err());
        assert_eq!(s.list(&ops, 100, "").unwrap().total, 10);
        assert!(matches!(s.get(&bob, "a0"), Err(Error::PermissionDenied(_))));
        assert!(matches!(
            s.step(&bob, "a0", 1, 0, Err(Error::invalid("x", "y"))),
            Err(Error::PermissionDenied(_))
        ));
        assert!(matches!(
            s.reset(&ops, "a0"),
            Err(Error::PermissionDenied(_))
        ));
        assert!(matches!(
            s.delete(&bob, "a0"),
            Err(Error::PermissionDenied(_))
        ));
        assert_eq!(s.get(&ops, "a0").unwrap().owner.as_deref(), Some("alice"));
        s.delete(&ops, "a0").unwrap();
        assert_eq!(s.len(), 9);
    }

    #[test]
    fn eviction_removes_only_sessions_idle_past_the_ttl() {
        let s = store(10, Some(Duration::from_secs(60)));
        create(&s, "old").unwrap();
        let later = Instant::now() + Duration::from_secs(61);
        create(&s, "new").unwrap();
        assert_eq!(s.evict_idle(Instant::now()), 0);
        assert_eq!(s.evict_idle(later), 2);
        assert!(s.is_empty());
    }
}
