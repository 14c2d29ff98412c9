//! The group-committing writer between the store and its backend.
//!
//! The store submits each change under the session's lock (so one session's
//! changes arrive in the order they were made) and goes on: a thread of its
//! own collects the changes of up to `commit_interval` (or, with
//! `sync_commit`, whatever is waiting) and commits them in one write, then
//! moves each session's `Mark` and the committed ticket. A queue of
//! `QUEUE` changes bounds the memory a slow disk can take: past it, steps
//! wait for the writer (back-pressure rather than loss).
//!
//! A write that fails is retried (it is logged and counted each time); the
//! changes stay queued meanwhile, so nothing is dropped while the disk is
//! away. `close` commits everything submitted and stops the thread.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tokio::sync::watch;

use super::{Backend, Change};
use crate::session::observer::StoreObserver;

/// Changes waiting for the writer, at most.
const QUEUE: usize = 1 << 16;
/// Changes in one commit, at most (a write stays short).
const MAX_BATCH: usize = 20_000;
/// Pause between two attempts of a write that failed.
const RETRY: Duration = Duration::from_millis(200);
/// Attempts of the last write once the journal is closing.
const CLOSING_ATTEMPTS: u32 = 5;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JournalConfig {
    pub commit_interval: Duration,
    pub sync_commit: bool,
}

pub struct Journal {
    /// `None` once closed. The lock also orders the tickets.
    queue: Mutex<Option<SyncSender<(u64, Change)>>>,
    /// Tickets handed out (shared with the writer, which reports the backlog).
    submitted: Arc<AtomicU64>,
    committed: watch::Receiver<u64>,
    writer: Mutex<Option<JoinHandle<()>>>,
    /// The writer's thread, to wake it before its interval is over.
    waker: std::thread::Thread,
    /// Set before waking it: the wake is meant (`gather`).
    hurry: Arc<AtomicBool>,
    config: JournalConfig,
    describe: String,
}

impl Journal {
    /// Starts the writer thread over `backend`; it tells `observer` of
    /// every commit and failed write.
    pub fn start(
        backend: Arc<dyn Backend>,
        config: JournalConfig,
        observer: Arc<dyn StoreObserver>,
    ) -> std::io::Result<Self> {
        let (tx, rx) = sync_channel(QUEUE);
        let (committed_tx, committed) = watch::channel(0);
        let describe = backend.describe();
        let submitted = Arc::new(AtomicU64::new(0));
        let hurry = Arc::new(AtomicBool::new(false));
        let writer = {
            let submitted = submitted.clone();
            let hurry = hurry.clone();
            std::thread::Builder::new()
                .name("skyhold-journal".into())
                .spawn(move || {
                    let report = Report {
                        observer: &*observer,
                        submitted: &submitted,
                        hurry: &hurry,
                    };
                    write_loop(&*backend, &rx, config, &committed_tx, &report);
                })?
        };
        Ok(Self {
            queue: Mutex::new(Some(tx)),
            submitted,
            committed,
            waker: writer.thread().clone(),
            hurry,
            writer: Mutex::new(Some(writer)),
            config,
            describe,
        })
    }

    pub fn describe(&self) -> &str {
        &self.describe
    }

    pub fn sync_commit(&self) -> bool {
        self.config.sync_commit
    }

    /// Queues `change` (waiting only when the queue is full). After `close`
    /// nothing is written any more and the change is dropped with a warning.
    pub fn submit(&self, change: Change) {
        let queue = self.queue.lock().unwrap_or_else(PoisonError::into_inner);
        let Some(tx) = queue.as_ref() else {
            tracing::warn!(?change, "the state store is closed: change not written");
            return;
        };
        let ticket = self.submitted.load(Ordering::Relaxed) + 1;
        // Counted before the writer can see it, so it never counts down first.
        if let Some(lease) = change.mark().lease() {
            lease.submitted();
        }
        let refused = match tx.try_send((ticket, change)) {
            Ok(()) => None,
            Err(TrySendError::Full(item)) => {
                tracing::debug!("the state store is behind: waiting for it");
                tx.send(item).err().map(|e| e.0)
            }
            Err(TrySendError::Disconnected(item)) => Some(item),
        };
        if let Some((_, change)) = refused {
            if let Some(lease) = change.mark().lease() {
                lease.committed();
            }
            return;
        }
        self.submitted.store(ticket, Ordering::Release);
    }

    /// Completes once every change submitted before the call is committed;
    /// the writer commits at once rather than at the end of its interval.
    pub fn settle(&self) -> impl Future<Output = ()> + Send + 'static + use<> {
        let target = self.submitted.load(Ordering::Acquire);
        let mut committed = self.committed.clone();
        if *committed.borrow() < target {
            self.wake();
        }
        async move {
            // An error means the writer has stopped: nothing more will come.
            committed.wait_for(|c| *c >= target).await.ok();
        }
    }

    /// Commits everything submitted and stops the writer; blocks until it
    /// has (call it off the async workers, or at the very end).
    pub fn close(&self) {
        self.queue
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take();
        self.wake();
        let writer = self
            .writer
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take();
        if let Some(writer) = writer
            && writer.join().is_err()
        {
            tracing::error!("the state store's writer panicked");
        }
    }
}

impl Journal {
    /// Cuts the writer's interval short.
    fn wake(&self) {
        self.hurry.store(true, Ordering::Release);
        self.waker.unpark();
    }
}

impl Drop for Journal {
    fn drop(&mut self) {
        self.close();
    }
}

/// Whom the writer tells about its commits, and what it compares them with.
struct Report<'a> {
    observer: &'a dyn StoreObserver,
    submitted: &'a AtomicU64,
    hurry: &'a AtomicBool,
}

/// Waits out the commit interval, parked, unless `settle` or `close` asks
/// for a commit now. The flag is what counts: the channel parks the
/// writer too, and an unpark can be taken by its wait instead of this one.
fn gather(interval: Duration, hurry: &AtomicBool) {
    let deadline = Instant::now() + interval;
    while !hurry.swap(false, Ordering::AcqRel) {
        let now = Instant::now();
        if now >= deadline {
            return;
        }
        std::thread::park_timeout(deadline - now);
    }
}

fn write_loop(
    backend: &dyn Backend,
    rx: &Receiver<(u64, Change)>,
    config: JournalConfig,
    committed: &watch::Sender<u64>,
    report: &Report<'_>,
) {
    let observer = report.observer;
    let mut batch: Vec<(u64, Change)> = Vec::with_capacity(1024);
    let mut changes: Vec<Change> = Vec::with_capacity(1024);
    let mut closing = false;
    while !closing {
        match rx.recv() {
            Ok(first) => batch.push(first),
            Err(_) => break,
        }
        // Let the changes of one interval gather, parked rather than
        // waiting on the queue: a writer waiting on it would be woken by
        // every step (a system call and a context switch per step). `settle`
        // and `close` wake it early.
        if !config.sync_commit {
            gather(config.commit_interval, report.hurry);
        }
        while batch.len() < MAX_BATCH {
            match rx.try_recv() {
                Ok(item) => batch.push(item),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    closing = true;
                    break;
                }
            }
        }
        let ticket = batch.last().map_or(0, |(t, _)| *t);
        changes.extend(batch.drain(..).map(|(_, c)| c));
        let mut attempt = 0;
        let started = Instant::now();
        loop {
            attempt += 1;
            match backend.commit(&changes) {
                Ok(()) => break,
                Err(err) => {
                    observer.state_commit_failed();
                    tracing::error!(%err, attempt, changes = changes.len(), "the state store could not commit; retrying");
                    if closing && attempt >= CLOSING_ATTEMPTS {
                        tracing::error!(
                            changes = changes.len(),
                            "giving up at shutdown: these changes are not durable"
                        );
                        break;
                    }
                    std::thread::sleep(RETRY);
                }
            }
        }
        let pending = report
            .submitted
            .load(Ordering::Acquire)
            .saturating_sub(ticket);
        observer.state_committed(changes.len(), started.elapsed(), pending);
        for change in &changes {
            if let Some((mark, sequence)) = change.durable() {
                mark.set(sequence);
            }
            if let Some(lease) = change.mark().lease() {
                lease.committed();
            }
        }
        changes.clear();
        committed.send_replace(ticket);
    }
}
