//! The load drivers: each unit (a session, or a batch of sessions) steps in
//! lockstep, as fast as it goes (closed loop) or at its slots (open loop).
//!
//! Latency is the round trip of one message, measured at the client from the
//! send to the response. In open loop a round trip longer than the period
//! delays the unit's next slots; `record_correct` adds the samples those
//! slots would have measured (HdrHistogram's coordinated-omission correction,
//! as wrk2 does), and the unit resumes at its next slot after the response.

use std::collections::VecDeque;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use tokio::sync::{mpsc, oneshot};
use tonic::Status;
use tonic::transport::Channel;

use super::client::{BatchStream, FormationStream, Service, StepResponses, StepStream, Target};
use super::mode::Form;
use super::pacer::{Pacer, Schedule};
use super::workload::{BatchFeed, FormationFeed, SessionFeed};
use skyhold_proto::{
    FormationAnswer, ResponseView, StepBatchResponse, StepResponse, StepStreamRequest,
    StepStreamResponse, step_batch_result, step_stream_response,
};

/// Highest latency the histograms hold, ns (larger values are clamped).
const MAX_LATENCY_NS: u64 = 60_000_000_000;

/// Time given to open every stream before the clock starts.
const SETUP: Duration = Duration::from_millis(50);

/// What one load run drives.
#[derive(Debug, Clone)]
pub struct LoadSpec {
    pub form: Form,
    pub service: Service,
    /// Session ids, already created on the control server (any ids for echo).
    pub sessions: Vec<String>,
    /// Streams to spread the sessions over (stream form only).
    pub streams: usize,
    /// Sessions per batch message (batch form only).
    pub batch_size: usize,
    /// The response view the batches ask for (batch form only).
    pub view: ResponseView,
    /// Steps per second per session; 0 for closed loop.
    pub rate_hz: f64,
    pub dt: f64,
    pub warmup: Duration,
    pub duration: Duration,
}

/// What one load run measured, over the measured window only.
#[derive(Debug, Clone)]
pub struct LoadOutcome {
    /// Round trip of one message, ns.
    pub latency: Histogram<u64>,
    /// Session-steps answered with a step (errors excluded).
    pub steps: u64,
    /// Messages (unary calls, stream messages or batches) sent and answered.
    pub messages: u64,
    /// Steps answered with an error, and the first such error.
    pub errors: u64,
    pub first_error: Option<String>,
    /// Open loop: slots skipped because the previous round trip overran them.
    pub skipped_slots: u64,
    pub measured: Duration,
    /// When the measured window starts and ends, for the CPU snapshots.
    pub window: Window,
}

#[derive(Debug, Clone, Copy)]
pub struct Window {
    /// The load starts (warm-up first).
    pub begin: Instant,
    /// Measuring starts.
    pub start: Instant,
    pub end: Instant,
}

/// One unit's tally.
struct Tally {
    latency: Histogram<u64>,
    steps: u64,
    messages: u64,
    errors: u64,
    first_error: Option<String>,
    skipped_slots: u64,
}

impl Tally {
    fn new() -> Self {
        Self {
            latency: Histogram::new_with_bounds(1, MAX_LATENCY_NS, 3)
                .expect("valid histogram bounds"),
            steps: 0,
            messages: 0,
            errors: 0,
            first_error: None,
            skipped_slots: 0,
        }
    }

    fn error(&mut self, count: u64, message: impl FnOnce() -> String) {
        self.errors += count;
        if self.first_error.is_none() {
            self.first_error = Some(message());
        }
    }
}

/// The answer to one message: steps answered, and step errors inside it.
struct Answer {
    steps: u64,
    errors: u64,
    first_error: Option<String>,
}

/// One lockstep round trip of a unit.
trait RoundTrip: Send + 'static {
    fn round_trip(&mut self) -> impl Future<Output = Result<Answer, Status>> + Send;
}

fn check_step(response: &StepResponse, id: &str, sequence: u64) -> Answer {
    if response.session_id == id && response.sequence == sequence {
        Answer {
            steps: 1,
            errors: 0,
            first_error: None,
        }
    } else {
        Answer {
            steps: 0,
            errors: 1,
            first_error: Some(format!(
                "expected the answer to {id:?} #{sequence}, got {:?} #{}",
                response.session_id, response.sequence
            )),
        }
    }
}

fn check_stream_response(response: StepStreamResponse, id: &str, sequence: u64) -> Answer {
    match response.result {
        Some(step_stream_response::Result::Step(step)) => check_step(&step, id, sequence),
        Some(step_stream_response::Result::Error(e)) => Answer {
            steps: 0,
            errors: 1,
            first_error: Some(format!("step error {}: {}", e.code, e.message)),
        },
        None => Answer {
            steps: 0,
            errors: 1,
            first_error: Some("empty stream response".into()),
        },
    }
}

struct UnaryUnit {
    target: Target,
    feed: SessionFeed,
}

impl RoundTrip for UnaryUnit {
    async fn round_trip(&mut self) -> Result<Answer, Status> {
        let step = self.feed.next_step();
        let response = self.target.step(step).await?;
        Ok(check_step(&response, self.feed.id(), self.feed.sequence()))
    }
}

/// A session that has its stream to itself.
struct StreamUnit {
    stream: StepStream,
    feed: SessionFeed,
}

impl RoundTrip for StreamUnit {
    async fn round_trip(&mut self) -> Result<Answer, Status> {
        self.stream.send(self.feed.next_step()).await?;
        let response = self
            .stream
            .responses
            .next()
            .await?
            .ok_or_else(|| Status::unavailable("stream ended early"))?;
        Ok(check_stream_response(
            response,
            self.feed.id(),
            self.feed.sequence(),
        ))
    }
}

/// A stream several sessions share: responses come in request order, so the
/// reader hands each to the oldest waiting session.
struct SharedStream {
    waiting: Mutex<VecDeque<oneshot::Sender<Result<StepStreamResponse, Status>>>>,
    requests: mpsc::Sender<StepStreamRequest>,
}

struct SharedStreamUnit {
    shared: Arc<SharedStream>,
    feed: SessionFeed,
}

impl RoundTrip for SharedStreamUnit {
    async fn round_trip(&mut self) -> Result<Answer, Status> {
        let step = self.feed.next_step();
        let (tx, rx) = oneshot::channel();
        {
            // Queue and send under one lock so that the queue order is the stream order.
            let mut waiting = self.shared.waiting.lock().expect("shared stream lock");
            waiting.push_back(tx);
            self.shared
                .requests
                .try_send(StepStreamRequest { step: Some(step) })
                .map_err(|_| Status::unavailable("step stream closed or full"))?;
        }
        let response = rx
            .await
            .map_err(|_| Status::unavailable("stream ended early"))??;
        Ok(check_stream_response(
            response,
            self.feed.id(),
            self.feed.sequence(),
        ))
    }
}

async fn read_shared(shared: Arc<SharedStream>, mut responses: StepResponses) {
    loop {
        let next = responses.next().await;
        let waiter = shared
            .waiting
            .lock()
            .expect("shared stream lock")
            .pop_front();
        match (waiter, next) {
            (Some(waiter), Ok(Some(response))) => {
                let _ = waiter.send(Ok(response));
            }
            (waiter, next) => {
                let status = next
                    .err()
                    .unwrap_or_else(|| Status::unavailable("stream ended"));
                if let Some(waiter) = waiter {
                    let _ = waiter.send(Err(status));
                }
                for waiter in shared.waiting.lock().expect("shared stream lock").drain(..) {
                    let _ = waiter.send(Err(Status::unavailable("stream ended")));
                }
                return;
            }
        }
    }
}

struct BatchUnit {
    stream: BatchStream,
    feed: BatchFeed,
    view: ResponseView,
}

/// Counts the steps and errors of a batch answer. A step in the wrong view
/// (a server that ignores `view`) is an error, so that a commands run can
/// never pass off full responses as its own.
fn check_batch(response: StepBatchResponse, expected: usize, view: ResponseView) -> Answer {
    let mut answer = Answer {
        steps: 0,
        errors: 0,
        first_error: None,
    };
    if response.results.len() != expected {
        answer.errors = expected as u64;
        answer.first_error = Some(format!(
            "batch of {expected} answered with {} results",
            response.results.len()
        ));
        return answer;
    }
    for result in response.results {
        match result.result {
            Some(step_batch_result::Result::Step(step))
                if step.estimates.is_some() == (view == ResponseView::Full) =>
            {
                answer.steps += 1
            }
            Some(step_batch_result::Result::Step(_)) => {
                answer.errors += 1;
                answer.first_error.get_or_insert_with(|| {
                    format!("a step answered in another view than {view:?}")
                });
            }
            Some(step_batch_result::Result::Error(e)) => {
                answer.errors += 1;
                answer
                    .first_error
                    .get_or_insert_with(|| format!("step error {}: {}", e.code, e.message));
            }
            None => {
                answer.errors += 1;
                answer
                    .first_error
                    .get_or_insert_with(|| "empty batch result".into());
            }
        }
    }
    answer
}

impl RoundTrip for BatchUnit {
    async fn round_trip(&mut self) -> Result<Answer, Status> {
        let response = self.stream.round_trip(self.feed.next_batch()).await?;
        Ok(check_batch(response, self.feed.len(), self.view))
    }
}

struct FormationUnit {
    stream: FormationStream,
    feed: FormationFeed,
}

/// Counts the rows of a formation answer: every column whole, the rows in
/// `errors` failed.
fn check_formation(answer: FormationAnswer, rows: usize) -> Answer {
    if answer.command.len() != 24 * rows || answer.step_index.len() != 8 * rows {
        return Answer {
            steps: 0,
            errors: rows as u64,
            first_error: Some(format!(
                "a formation of {rows} rows answered {} command bytes",
                answer.command.len()
            )),
        };
    }
    let errors = answer.errors.len().min(rows);
    Answer {
        steps: (rows - errors) as u64,
        errors: errors as u64,
        first_error: answer.errors.first().map(|e| {
            let error = e.error.clone().unwrap_or_default();
            format!("row {}: error {}: {}", e.row, error.code, error.message)
        }),
    }
}

impl RoundTrip for FormationUnit {
    async fn round_trip(&mut self) -> Result<Answer, Status> {
        let answer = self.stream.round_trip(self.feed.next_step()).await?;
        Ok(check_formation(answer, self.feed.len()))
    }
}

/// Runs one unit until the window ends.
async fn run_unit(
    mut unit: impl RoundTrip,
    index: usize,
    window: Window,
    pacer: Option<Arc<Pacer>>,
) -> Tally {
    let mut tally = Tally::new();
    let interval_ns = pacer
        .as_ref()
        .map_or(0, |p| p.schedule().interval.as_nanos() as u64);
    let mut slot = 0u64;
    if pacer.is_none() {
        tokio::time::sleep_until(window.begin.into()).await;
    }
    loop {
        if let Some(pacer) = &pacer {
            if pacer.schedule().slot_time(index, slot) >= window.end {
                break;
            }
            pacer.wait(index, slot).await;
        }
        let sent = Instant::now();
        if sent >= window.end {
            break;
        }
        let answer = match unit.round_trip().await {
            Ok(answer) => answer,
            Err(status) => {
                tally.error(1, || format!("{}: {}", status.code(), status.message()));
                break;
            }
        };
        let done = Instant::now();
        let measured = sent >= window.start;
        if measured {
            let ns = (done - sent).as_nanos().min(MAX_LATENCY_NS as u128) as u64;
            let recorded = if interval_ns > 0 {
                tally.latency.record_correct(ns, interval_ns)
            } else {
                tally.latency.record(ns)
            };
            recorded.expect("latency within the histogram bounds");
            tally.steps += answer.steps;
            tally.messages += 1;
            if answer.errors > 0 {
                tally.error(answer.errors, || answer.first_error.unwrap_or_default());
            }
        }
        if let Some(pacer) = &pacer {
            let next = pacer.schedule().next_slot_after(index, done).max(slot + 1);
            if measured {
                tally.skipped_slots += next - slot - 1;
            }
            slot = next;
        }
    }
    tally
}

/// Runs `spec` over `channels` (one per connection) and merges the units' tallies.
/// `window` is told when the measured window starts and ends, once known.
pub async fn drive(
    spec: &LoadSpec,
    channels: &[Channel],
    window_tx: oneshot::Sender<Window>,
) -> Result<LoadOutcome, Box<dyn std::error::Error + Send + Sync>> {
    let targets: Vec<Target> = channels
        .iter()
        .map(|c| Target::new(spec.service, c.clone()))
        .collect();
    let feeds = SessionFeed::many(&spec.sessions, spec.dt);
    let units = match spec.form {
        Form::Unary | Form::Stream => feeds.len(),
        Form::Batch | Form::Formation => feeds.len().div_ceil(spec.batch_size.max(1)),
    };
    let start = Instant::now() + SETUP;
    let window = Window {
        begin: start,
        start: start + spec.warmup,
        end: start + spec.warmup + spec.duration,
    };
    let _ = window_tx.send(window);
    let pacer = if spec.rate_hz > 0.0 {
        let schedule = Schedule {
            start,
            interval: Duration::from_secs_f64(1.0 / spec.rate_hz),
            units,
        };
        Some(Arc::new(Pacer::start(schedule, window.end)?))
    } else {
        None
    };
    let launch = Launch {
        targets: &targets,
        window,
        pacer,
    };
    let tasks = match spec.form {
        Form::Unary => launch.unary(feeds),
        Form::Stream => launch.streams(feeds, spec.streams).await?,
        Form::Batch => launch.batches(feeds, spec.batch_size, spec.view).await?,
        Form::Formation => launch.formations(feeds, spec.batch_size).await?,
    };
    merge(tasks, spec.duration, window).await
}

type UnitTask = tokio::task::JoinHandle<Tally>;
type LoadError = Box<dyn std::error::Error + Send + Sync>;

/// What every unit of a run shares: the connections, the window, the pacer.
struct Launch<'a> {
    targets: &'a [Target],
    window: Window,
    pacer: Option<Arc<Pacer>>,
}

impl Launch<'_> {
    fn spawn(&self, unit: impl RoundTrip, index: usize) -> UnitTask {
        tokio::spawn(run_unit(unit, index, self.window, self.pacer.clone()))
    }

    fn target(&self, k: usize) -> Target {
        self.targets[k % self.targets.len()].clone()
    }

    /// One unary unit per session, spread over the connections.
    fn unary(&self, feeds: Vec<SessionFeed>) -> Vec<UnitTask> {
        feeds
            .into_iter()
            .enumerate()
            .map(|(i, feed)| {
                let unit = UnaryUnit {
                    target: self.target(i),
                    feed,
                };
                self.spawn(unit, i)
            })
            .collect()
    }

    /// The sessions spread over `streams` streams; a stream of one session
    /// is driven alone, one of several shares its requests and responses.
    async fn streams(
        &self,
        feeds: Vec<SessionFeed>,
        streams: usize,
    ) -> Result<Vec<UnitTask>, LoadError> {
        let streams = streams.clamp(1, feeds.len().max(1));
        let mut per_stream: Vec<Vec<(usize, SessionFeed)>> =
            (0..streams).map(|_| Vec::new()).collect();
        for (i, feed) in feeds.into_iter().enumerate() {
            per_stream[i % streams].push((i, feed));
        }
        let mut tasks = Vec::new();
        for (s, sessions) in per_stream.into_iter().enumerate() {
            let stream = self.target(s).step_stream().await?;
            if sessions.len() == 1 {
                let (i, feed) = sessions.into_iter().next().expect("one session");
                tasks.push(self.spawn(StreamUnit { stream, feed }, i));
                continue;
            }
            let StepStream {
                requests,
                responses,
            } = stream;
            let shared = Arc::new(SharedStream {
                waiting: Mutex::new(VecDeque::new()),
                requests,
            });
            tokio::spawn(read_shared(shared.clone(), responses));
            for (i, feed) in sessions {
                let unit = SharedStreamUnit {
                    shared: shared.clone(),
                    feed,
                };
                tasks.push(self.spawn(unit, i));
            }
        }
        Ok(tasks)
    }

    /// The sessions in batches of `size`, one batch stream each.
    async fn batches(
        &self,
        feeds: Vec<SessionFeed>,
        size: usize,
        view: ResponseView,
    ) -> Result<Vec<UnitTask>, LoadError> {
        let mut tasks = Vec::new();
        for (g, group) in groups(feeds, size).enumerate() {
            let stream = self.target(g).batch_stream().await?;
            let unit = BatchUnit {
                stream,
                feed: BatchFeed::new(group).with_view(view),
                view,
            };
            tasks.push(self.spawn(unit, g));
        }
        Ok(tasks)
    }

    /// The sessions in formations of `size`, one formation stream each.
    async fn formations(
        &self,
        feeds: Vec<SessionFeed>,
        size: usize,
    ) -> Result<Vec<UnitTask>, LoadError> {
        let mut tasks = Vec::new();
        for (g, group) in groups(feeds, size).enumerate() {
            let feed = FormationFeed::new(group);
            let stream = self.target(g).formation_stream(&feed.ids()).await?;
            tasks.push(self.spawn(FormationUnit { stream, feed }, g));
        }
        Ok(tasks)
    }
}

/// The feeds in consecutive groups of `size` (at least one), the last one
/// holding what is left.
fn groups(feeds: Vec<SessionFeed>, size: usize) -> impl Iterator<Item = Vec<SessionFeed>> {
    let size = size.max(1);
    let mut feeds = feeds.into_iter().peekable();
    std::iter::from_fn(move || {
        feeds.peek()?;
        Some(feeds.by_ref().take(size).collect())
    })
}

/// Waits for every unit and merges their tallies into one outcome.
async fn merge(
    tasks: Vec<UnitTask>,
    measured: Duration,
    window: Window,
) -> Result<LoadOutcome, LoadError> {
    let mut outcome = LoadOutcome {
        latency: Tally::new().latency,
        steps: 0,
        messages: 0,
        errors: 0,
        first_error: None,
        skipped_slots: 0,
        measured,
        window,
    };
    for task in tasks {
        let tally = task.await?;
        outcome.latency.add(&tally.latency)?;
        outcome.steps += tally.steps;
        outcome.messages += tally.messages;
        outcome.errors += tally.errors;
        outcome.skipped_slots += tally.skipped_slots;
        if outcome.first_error.is_none() {
            outcome.first_error = tally.first_error;
        }
    }
    Ok(outcome)
}
