//! The state store a replica set shares: Redis (`--state-url
//! redis://HOST:PORT/DB`).
//!
//! Keys of session ID, under one hash tag so that a Redis Cluster keeps
//! them in one slot: `skyhold:{ID}:lease` (the lease's token, with its
//! expiry; `lease.rs`), `skyhold:{ID}:checkpoint` (the sealed checkpoint),
//! `skyhold:{ID}:label` (kind, preset, owner), `skyhold:{ID}:log` (a
//! hash: sequence -> step record, the steps since the checkpoint) and
//! `skyhold:{ID}:writer` (the token of the last write). A
//! checkpoint set aside goes to `skyhold:aside:{ID}:REASON`.
//!
//! Every write is a script that first compares the lease with the writer's
//! token, and a commit is one MULTI/EXEC of them: all of it or none is
//! applied, and a write whose lease was taken is refused alone (its
//! session is then lost to this replica, which stops serving it). Sessions
//! are not read at start: a replica claims each when it is first asked for
//! it (`Shared::claim`), and a renewer thread keeps the leases of the
//! sessions in use.
//!
//! The client is redis-rs's blocking one, over a few pooled connections:
//! the journal's writer commits, request threads claim, the renewer
//! renews, each on a connection of its own at the time.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError, Weak};
use std::time::{Duration, Instant};

use redis::{Connection, Pipeline, Script, Value};

use super::lease::{Lease, WeakLease};
use super::recover::label;
use super::{Backend, BackendError, Change, Claim, Shared, Stored};
use crate::session::{checkpoint, step_log};

/// Connecting, reading and writing each give up after this.
const IO_TIMEOUT: Duration = Duration::from_secs(2);
/// Connections kept open for reuse, at most.
const POOL: usize = 8;
/// Steps of one session in one script call, at most (Lua's stack bounds
/// the arguments of one call).
const STEPS_PER_CALL: usize = 1000;

/// A commit: each write only under the writer's lease. ARGV: token, the
/// session's expiry in ms (0: none), then `c` checkpoint label |
/// `s` (sequence record)... | `d`.
const WRITE: &str = r"
if redis.call('GET', KEYS[1]) ~= ARGV[1] then return 0 end
if ARGV[3] == 'c' then
  redis.call('SET', KEYS[2], ARGV[4])
  redis.call('SET', KEYS[3], ARGV[5])
  redis.call('DEL', KEYS[4])
elseif ARGV[3] == 's' then
  redis.call('HSET', KEYS[4], unpack(ARGV, 4))
else
  redis.call('DEL', KEYS[1], KEYS[2], KEYS[3], KEYS[4], KEYS[5])
  return 1
end
redis.call('SET', KEYS[5], ARGV[1])
if ARGV[2] ~= '0' then
  for i = 2, 5 do redis.call('PEXPIRE', KEYS[i], ARGV[2]) end
end
return 1
";

/// Takes a lease that ran out locally back under the same token, if it is
/// still this one's, or nobody holds it and the last write was this
/// lease's (nothing changed since: the local copy is the session). ARGV:
/// token, ttl (ms). 1 if taken back, 0 if another replica has the session.
const RECLAIM: &str = r"
local held = redis.call('GET', KEYS[1])
if held == ARGV[1] or (not held and redis.call('GET', KEYS[5]) == ARGV[1]) then
  redis.call('SET', KEYS[1], ARGV[1], 'PX', ARGV[2])
  return 1
end
return 0
";

/// Takes the lease unless another process holds it, then reads the
/// session. ARGV: token, ttl (ms), this process's token prefix (a lease of
/// its own that ran out locally is taken over), the session's expiry (ms;
/// 0: none). Returns {0, holder, pttl}, {1} (no such session) or
/// {2, checkpoint, label, log}.
const CLAIM: &str = r"
local held = redis.call('GET', KEYS[1])
if held and string.sub(held, 1, #ARGV[3]) ~= ARGV[3] then
  return {0, held, redis.call('PTTL', KEYS[1])}
end
redis.call('SET', KEYS[1], ARGV[1], 'PX', ARGV[2])
local checkpoint = redis.call('GET', KEYS[2])
if not checkpoint then return {1} end
if ARGV[4] ~= '0' then
  for i = 2, 5 do redis.call('PEXPIRE', KEYS[i], ARGV[4]) end
end
return {2, checkpoint, redis.call('GET', KEYS[3]) or '', redis.call('HGETALL', KEYS[4])}
";

/// ARGV: token, ttl (ms), the session's expiry (ms; 0: none), which a
/// renewal pushes back too (the session is in use). 1 if renewed, 0 if the
/// lease is another's.
const RENEW: &str = r"
if redis.call('GET', KEYS[1]) ~= ARGV[1] then return 0 end
redis.call('PEXPIRE', KEYS[1], ARGV[2])
if ARGV[3] ~= '0' then
  for i = 2, 5 do redis.call('PEXPIRE', KEYS[i], ARGV[3]) end
end
return 1
";

/// ARGV: token.
const RELEASE: &str = r"
if redis.call('GET', KEYS[1]) == ARGV[1] then redis.call('DEL', KEYS[1]) end
return 1
";

struct Scripts {
    write: Script,
    claim: Script,
    reclaim: Script,
    renew: Script,
    release: Script,
}

pub struct RedisStore {
    client: redis::Client,
    url: String,
    pool: Mutex<Vec<Connection>>,
    scripts: Scripts,
    ttl: Duration,
    /// A session's keys expire this long after it was last used by any
    /// replica: written, claimed, or its lease renewed (ms; 0: never).
    expiry: u64,
    /// `REPLICA#NONCE.`: every token of this process starts with it.
    prefix: String,
    claims: AtomicU64,
    /// The leases to renew; a lease whose session is gone drops out.
    leases: Mutex<Vec<WeakLease>>,
}

fn keys(id: &str) -> [String; 5] {
    ["lease", "checkpoint", "label", "log", "writer"].map(|k| format!("skyhold:{{{id}}}:{k}"))
}

fn failed(what: &str) -> impl Fn(redis::RedisError) -> BackendError {
    move |e| BackendError::Write(format!("{what}: {e}"))
}

impl RedisStore {
    /// Connects to `url` (checking that Redis answers) as replica `replica`,
    /// whose leases last `ttl`, and starts the renewer. A session no replica
    /// used for `idle` expires from Redis (`--session-ttl`; `None` keeps it
    /// until deleted).
    pub fn open(
        url: &str,
        replica: &str,
        ttl: Duration,
        idle: Option<Duration>,
    ) -> Result<Arc<Self>, BackendError> {
        let client = redis::Client::open(url)
            .map_err(|e| BackendError::Open(format!("--state-url {url:?}: {e}")))?;
        let nonce = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos())
            ^ u128::from(std::process::id());
        let store = Arc::new(Self {
            client,
            url: url.to_owned(),
            pool: Mutex::new(Vec::new()),
            scripts: Scripts {
                write: Script::new(WRITE),
                claim: Script::new(CLAIM),
                reclaim: Script::new(RECLAIM),
                renew: Script::new(RENEW),
                release: Script::new(RELEASE),
            },
            ttl,
            expiry: idle.map_or(0, ms),
            prefix: format!("{replica}#{nonce:x}."),
            claims: AtomicU64::new(0),
            leases: Mutex::new(Vec::new()),
        });
        store
            .with_connection(|_| Ok(()))
            .map_err(|e| BackendError::Open(format!("cannot reach the state store {url}: {e}")))?;
        let renewer: Weak<Self> = Arc::downgrade(&store);
        std::thread::Builder::new()
            .name("skyhold-leases".into())
            .spawn(move || renew_loop(&renewer, ttl))
            .map_err(|e| BackendError::Open(format!("cannot start the lease renewer: {e}")))?;
        Ok(store)
    }

    /// Runs `f` on a pooled connection (a new one, its scripts loaded, when
    /// none is free); a connection that failed is not reused.
    fn with_connection<T>(
        &self,
        f: impl FnOnce(&mut Connection) -> redis::RedisResult<T>,
    ) -> redis::RedisResult<T> {
        let pooled = self
            .pool
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .pop();
        let mut connection = match pooled {
            Some(connection) => connection,
            None => {
                let mut connection = self.client.get_connection_with_timeout(IO_TIMEOUT)?;
                connection.set_read_timeout(Some(IO_TIMEOUT))?;
                connection.set_write_timeout(Some(IO_TIMEOUT))?;
                let s = &self.scripts;
                for script in [&s.write, &s.claim, &s.reclaim, &s.renew, &s.release] {
                    script.load(&mut connection)?;
                }
                connection
            }
        };
        let result = f(&mut connection);
        if result.is_ok() {
            let mut pool = self.pool.lock().unwrap_or_else(PoisonError::into_inner);
            if pool.len() < POOL {
                pool.push(connection);
            }
        }
        result
    }

    /// A claim's error: the store did not answer it.
    fn unanswered(&self) -> impl Fn(redis::RedisError) -> BackendError + '_ {
        move |e| BackendError::Open(format!("the state store {}: {e}", self.url))
    }

    fn next_token(&self) -> Arc<str> {
        let n = self.claims.fetch_add(1, Ordering::Relaxed);
        format!("{}{n}", self.prefix).into()
    }

    /// Renews the leases in use; forgets those whose session is gone from
    /// this replica or was lost to another. A lease that ran out unused is
    /// kept: its session may take it back (`reclaim`) and be used again.
    fn renew_round(&self) {
        let mut due = Vec::new();
        self.leases
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .retain(|weak| match Lease::upgrade(weak) {
                Some(lease)
                    if (lease.take_touched() || lease.has_pending()) && !lease.is_lost() =>
                {
                    due.push(lease);
                    true
                }
                Some(lease) => !lease.is_lost(),
                None => false,
            });
        if due.is_empty() {
            return;
        }
        let ttl = ms(self.ttl);
        let sent = Instant::now();
        let mut pipe = redis::pipe();
        for lease in &due {
            let keys = keys(lease.id());
            invoke(&mut pipe, &self.scripts.renew, &keys, |cmd| {
                cmd.arg(lease.token()).arg(ttl).arg(self.expiry);
            });
        }
        match self.with_connection(|c| pipe.query::<Vec<i64>>(c)) {
            Ok(answers) => {
                for (lease, renewed) in due.iter().zip(answers) {
                    if renewed == 1 {
                        lease.renewed(sent, self.ttl);
                    } else {
                        tracing::warn!(
                            token = lease.token(),
                            "a session's lease ran out or was taken by another replica: it is not served here any more"
                        );
                        lease.lose();
                    }
                }
            }
            Err(err) => {
                tracing::error!(%err, leases = due.len(), "cannot renew leases; they run out unless the state store answers again");
            }
        }
    }
}

fn ms(d: Duration) -> u64 {
    u64::try_from(d.as_millis()).unwrap_or(u64::MAX).max(1)
}

/// Adds EVALSHA of `script` over `keys` to `pipe`; `args` appends ARGV.
fn invoke(
    pipe: &mut Pipeline,
    script: &Script,
    keys: &[String],
    args: impl FnOnce(&mut redis::Cmd),
) {
    let mut cmd = redis::cmd("EVALSHA");
    cmd.arg(script.get_hash()).arg(keys.len()).arg(keys);
    args(&mut cmd);
    pipe.add_command(cmd);
}

fn renew_loop(store: &Weak<RedisStore>, ttl: Duration) {
    let period = (ttl / 4).max(Duration::from_millis(10));
    loop {
        std::thread::sleep(period);
        let Some(store) = store.upgrade() else { return };
        store.renew_round();
    }
}

/// One write of a commit, for one lease.
enum Write {
    Checkpoint { bytes: Vec<u8>, label: String },
    Steps(Vec<(u64, Vec<u8>)>),
    Delete,
}

impl Backend for RedisStore {
    fn describe(&self) -> String {
        format!("Redis {} (leases of {} ms)", self.url, ms(self.ttl))
    }

    /// Nothing: a replica claims each session when it is asked for it.
    fn load(&self) -> Result<Vec<Stored>, BackendError> {
        Ok(Vec::new())
    }

    fn set_aside(&self, id: &str, reason: &str) -> Result<String, BackendError> {
        let aside = format!("skyhold:aside:{{{id}}}:{reason}");
        let [_, checkpoint, _, log, _] = keys(id);
        self.with_connection(|c| {
            redis::pipe()
                .atomic()
                .cmd("RENAME")
                .arg(&checkpoint)
                .arg(&aside)
                .ignore()
                .cmd("DEL")
                .arg(&log)
                .ignore()
                .query::<()>(c)
        })
        .map_err(failed("cannot set a checkpoint aside"))?;
        Ok(format!("Redis key {aside:?} of {}", self.url))
    }

    fn commit(&self, changes: &[Change]) -> Result<(), BackendError> {
        // Each lease's writes in order; a checkpoint or a delete makes the
        // writes before it moot.
        let mut groups: Vec<(Lease, Vec<Write>)> = Vec::new();
        let mut by_token: HashMap<&str, usize> = HashMap::new();
        for change in changes {
            let (mark, write) = match change {
                Change::Checkpoint { snapshot, mark, .. } => (
                    mark,
                    Write::Checkpoint {
                        bytes: checkpoint::encode(snapshot),
                        label: label(
                            snapshot.controller.kind(),
                            &snapshot.preset,
                            snapshot.owner.as_deref(),
                        ),
                    },
                ),
                Change::Step {
                    sequence,
                    input,
                    mark,
                    ..
                } => (
                    mark,
                    Write::Steps(vec![(*sequence, step_log::to_bytes(input))]),
                ),
                Change::Delete { mark, .. } => (mark, Write::Delete),
            };
            let Some(lease) = mark.lease() else {
                tracing::error!(
                    ?change,
                    "a change without a lease cannot be written to a shared store"
                );
                continue;
            };
            let at = *by_token.entry(lease.token()).or_insert_with(|| {
                groups.push((lease.clone(), Vec::new()));
                groups.len() - 1
            });
            let writes = &mut groups[at].1;
            match (writes.last_mut(), write) {
                (Some(Write::Steps(run)), Write::Steps(step)) if run.len() < STEPS_PER_CALL => {
                    run.extend(step);
                }
                (_, whole @ (Write::Checkpoint { .. } | Write::Delete)) => {
                    writes.clear();
                    writes.push(whole);
                }
                (_, steps) => writes.push(steps),
            }
        }
        if groups.is_empty() {
            return Ok(());
        }
        let mut pipe = redis::pipe();
        pipe.atomic();
        for (lease, writes) in &groups {
            let keys = keys(lease.id());
            for write in writes {
                invoke(&mut pipe, &self.scripts.write, &keys, |cmd| {
                    cmd.arg(lease.token()).arg(self.expiry);
                    match write {
                        Write::Checkpoint { bytes, label } => {
                            cmd.arg("c").arg(bytes).arg(label);
                        }
                        Write::Steps(run) => {
                            cmd.arg("s");
                            for (sequence, record) in run {
                                cmd.arg(sequence).arg(record);
                            }
                        }
                        Write::Delete => {
                            cmd.arg("d");
                        }
                    }
                });
            }
        }
        let answers: Vec<i64> = self
            .with_connection(|c| pipe.query(c))
            .map_err(failed(&format!("cannot write to {}", self.url)))?;
        let mut answers = answers.into_iter();
        for (lease, writes) in &groups {
            let refused = writes.iter().filter(|_| answers.next() != Some(1)).count();
            if refused > 0 {
                tracing::warn!(
                    session_id = lease.id(),
                    token = lease.token(),
                    "the session's lease ran out or was taken by another replica: its last changes here are not written, and it is not served here any more"
                );
                lease.lose();
            }
        }
        Ok(())
    }
}

/// Bytes as text (a sequence number, a holder's token).
fn text(value: &Value) -> Option<String> {
    match value {
        Value::BulkString(bytes) => String::from_utf8(bytes.clone()).ok(),
        Value::SimpleString(s) => Some(s.clone()),
        Value::Int(n) => Some(n.to_string()),
        _ => None,
    }
}

fn bytes(value: Value) -> Option<Vec<u8>> {
    match value {
        Value::BulkString(bytes) => Some(bytes),
        Value::SimpleString(s) => Some(s.into_bytes()),
        _ => None,
    }
}

fn unexpected_claim(id: &str) -> BackendError {
    BackendError::Open(format!(
        "the state store answered a claim of {id:?} with something unexpected"
    ))
}

impl Shared for RedisStore {
    fn claim(&self, id: &str) -> Result<Claim, BackendError> {
        let token = self.next_token();
        let keys = keys(id);
        let sent = Instant::now();
        let answer: Value = self
            .with_connection(|c| {
                self.scripts
                    .claim
                    .key(&keys[..])
                    .arg(&*token)
                    .arg(ms(self.ttl))
                    .arg(&self.prefix)
                    .arg(self.expiry)
                    .invoke(c)
            })
            .map_err(self.unanswered())?;
        let Value::Array(parts) = answer else {
            return Err(unexpected_claim(id));
        };
        let mut parts = parts.into_iter();
        let lease = || {
            let lease = Lease::new(id.into(), token.clone(), sent, self.ttl);
            self.leases
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .push(lease.downgrade());
            lease
        };
        match parts.next() {
            Some(Value::Int(0)) => {
                let holder = parts.next().as_ref().and_then(text).unwrap_or_default();
                let remaining = match parts.next() {
                    Some(Value::Int(ms)) => Duration::from_millis(u64::try_from(ms).unwrap_or(0)),
                    _ => self.ttl,
                };
                let holder = holder.split('#').next().unwrap_or_default().to_owned();
                Ok(Claim::Held { holder, remaining })
            }
            Some(Value::Int(1)) => Ok(Claim::Absent(lease())),
            Some(Value::Int(2)) => {
                let checkpoint = parts.next().and_then(bytes).unwrap_or_default();
                let label = parts
                    .next()
                    .and_then(bytes)
                    .and_then(|l| String::from_utf8(l).ok());
                let mut log = Vec::new();
                if let Some(Value::Array(fields)) = parts.next() {
                    let mut fields = fields.into_iter();
                    while let (Some(sequence), Some(record)) = (fields.next(), fields.next()) {
                        // A field that is not a number reads as step 0, which
                        // does not replay: the session fails there.
                        let sequence = text(&sequence).and_then(|s| s.parse().ok()).unwrap_or(0);
                        log.push((sequence, bytes(record).unwrap_or_default()));
                    }
                }
                log.sort_by_key(|(sequence, _)| *sequence);
                Ok(Claim::Stored(
                    lease(),
                    Stored {
                        id: id.to_owned(),
                        checkpoint,
                        label: label.filter(|l| !l.is_empty()),
                        log,
                    },
                ))
            }
            _ => Err(unexpected_claim(id)),
        }
    }

    fn reclaim(&self, lease: &Lease) -> Result<bool, BackendError> {
        let keys = keys(lease.id());
        let sent = Instant::now();
        let taken: i64 = self
            .with_connection(|c| {
                self.scripts
                    .reclaim
                    .key(&keys[..])
                    .arg(lease.token())
                    .arg(ms(self.ttl))
                    .invoke(c)
            })
            .map_err(self.unanswered())?;
        if taken == 1 {
            lease.renewed(sent, self.ttl);
        } else {
            lease.lose();
        }
        Ok(taken == 1)
    }

    fn release(&self, leases: &[Lease]) {
        if leases.is_empty() {
            return;
        }
        let mut pipe = redis::pipe();
        for lease in leases {
            invoke(
                &mut pipe,
                &self.scripts.release,
                &keys(lease.id())[..1],
                |cmd| {
                    cmd.arg(lease.token());
                },
            );
            lease.lose();
        }
        if let Err(err) = self.with_connection(|c| pipe.query::<()>(c)) {
            tracing::warn!(%err, leases = leases.len(), "leases not released: other replicas take the sessions when they run out");
        }
    }
}
