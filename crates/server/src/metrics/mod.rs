//! The server's Prometheus metrics, defined once: every name, its help, its
//! labels and its buckets are in `Metrics::new`; docs/operations.md lists
//! them (tests/service/metrics.rs checks the list against a scrape).
//!
//! Names follow Prometheus' conventions: the `skyhold_` prefix, `_total` on
//! counters, base units in the name (`_seconds`). Labels have few values
//! each (a method, a code, a controller kind, a reason), never a session id.
//! Each server has its own registry (no global state), served by
//! `endpoint` over HTTP when `--metrics-addr` is set.
//!
//! Recorded where the fact is known: the RPCs, streams and sheds by the
//! service's tower layers (`service/telemetry.rs`, `service/concurrency.rs`),
//! the connections by the listener (`service/connections.rs`), the sessions
//! and steps by the session store through `StoreObserver`.

pub mod endpoint;

use std::sync::atomic::AtomicU64;
use std::time::{Duration, SystemTime};

use prometheus_client::encoding::text::encode;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::metrics::info::Info;
use prometheus_client::registry::{Registry, Unit};

use skyhold_control::ControllerKind;

use crate::error::{Error, Precondition};
use crate::options::ServerOptions;
use crate::session::{Removal, StepRecord, StoreObserver};

type Labels<const N: usize> = [(&'static str, &'static str); N];
type Histograms<const N: usize> = Family<Labels<N>, Histogram, fn() -> Histogram>;

/// Upper bounds of the RPC latency buckets, s: from a step on loopback
/// (tens of microseconds) to the default request timeout.
const RPC_SECONDS: [f64; 16] = [
    25e-6, 50e-6, 100e-6, 250e-6, 500e-6, 1e-3, 2.5e-3, 5e-3, 10e-3, 25e-3, 50e-3, 0.1, 0.25, 0.5,
    1.0, 10.0,
];

/// Upper bounds of the step compute time buckets, s: a step takes about a
/// microsecond; the top buckets catch a machine that is far too busy.
const STEP_SECONDS: [f64; 12] = [
    250e-9, 500e-9, 1e-6, 2e-6, 4e-6, 8e-6, 16e-6, 32e-6, 64e-6, 128e-6, 1e-3, 10e-3,
];

/// Upper bounds of the state store's commit time buckets, s: an fsync takes
/// milliseconds; a commit of a large backlog or a slow disk, seconds.
const COMMIT_SECONDS: [f64; 10] = [
    1e-3, 2.5e-3, 5e-3, 10e-3, 25e-3, 50e-3, 0.1, 0.25, 1.0, 10.0,
];

/// The surfaces, in the order of a command's components.
const SURFACES: [&str; 3] = ["aileron", "elevator", "rudder"];

/// Which limit refused a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limit {
    /// `--concurrency-limit`: RPCs in their handlers at once.
    Concurrency,
    /// `--max-sessions`: sessions held at once.
    Sessions,
}

impl Limit {
    fn label(self) -> &'static str {
        match self {
            Limit::Concurrency => "concurrency",
            Limit::Sessions => "sessions",
        }
    }
}

/// The reasons a step can be refused for (`rejection_reason`'s answers to a step).
const REJECTION_REASONS: [&str; 9] = [
    "invalid_argument",
    "session_not_found",
    "sequence",
    "non_finite_state",
    "permission_denied",
    "session_failed",
    "behind",
    "internal",
    "unavailable",
];

fn cause_label(why: Removal) -> &'static str {
    match why {
        Removal::Deleted => "deleted",
        Removal::Evicted => "evicted",
        Removal::Released => "released",
    }
}

/// The label of a refused step: why it was refused.
fn rejection_reason(error: &Error) -> &'static str {
    match error {
        Error::InvalidArgument(_) => "invalid_argument",
        Error::SessionNotFound(_) => "session_not_found",
        Error::SessionExists(_) => "session_exists",
        Error::ResourceExhausted(_) => "resource_exhausted",
        Error::FailedPrecondition {
            precondition: Precondition::Sequence,
            ..
        } => "sequence",
        Error::FailedPrecondition {
            precondition: Precondition::State,
            ..
        } => "non_finite_state",
        Error::FailedPrecondition {
            precondition: Precondition::Failed,
            ..
        } => "session_failed",
        Error::FailedPrecondition {
            precondition: Precondition::Behind,
            ..
        } => "behind",
        Error::PermissionDenied(_) => "permission_denied",
        Error::Unauthenticated(_) => "unauthenticated",
        Error::Internal(_) => "internal",
        Error::Unavailable { .. } => "unavailable",
    }
}

/// The series of one controller kind, resolved once so that a step costs
/// a few atomic additions.
struct KindSeries {
    kind: ControllerKind,
    sessions: Gauge,
    created: Counter,
    steps: Counter,
    retries: Counter,
    compute: Histogram,
    saturated: [Counter; 3],
}

pub struct Metrics {
    registry: Registry,
    rpcs_started: Family<Labels<2>, Counter>,
    rpcs_handled: Family<Labels<3>, Counter>,
    rpc_duration: Histograms<2>,
    streams_open: Family<Labels<2>, Gauge>,
    connections_open: Gauge,
    connections: Counter,
    concurrency_in_use: Gauge,
    shed: Family<Labels<1>, Counter>,
    kinds: Vec<KindSeries>,
    sessions_removed: Family<Labels<2>, Counter>,
    steps_rejected: Family<Labels<1>, Counter>,
    state: StateSeries,
}

/// The state store's writer (with `--state-dir`; zero in memory only).
struct StateSeries {
    commits: Counter,
    changes: Counter,
    failures: Counter,
    commit_seconds: Histogram,
    pending: Gauge,
}

impl Metrics {
    /// Every metric of a server run with `options`, registered with its help.
    pub fn new(options: &ServerOptions) -> Self {
        let mut r = Registry::with_prefix("skyhold");

        let build = Info::new([("version", env!("CARGO_PKG_VERSION"))]);
        r.register("build", "The server's version (always 1)", build);
        let start: Gauge<f64, AtomicU64> = Gauge::default();
        start.set(
            SystemTime::now()
                .duration_since(SystemTime::UNIX_EPOCH)
                .unwrap_or_default()
                .as_secs_f64(),
        );
        r.register_with_unit(
            "start_time",
            "When the server started, Unix time",
            Unit::Seconds,
            start,
        );

        let rpcs_started = Family::default();
        r.register(
            "rpcs_started",
            "RPCs received, by service and method (streams count once, when they open)",
            rpcs_started.clone(),
        );
        let rpcs_handled = Family::default();
        r.register(
            "rpcs_handled",
            "RPCs finished, by service, method and gRPC status code \
             (CANCELLED: the client went away or the request timed out)",
            rpcs_handled.clone(),
        );
        let rpc_duration: Histograms<2> =
            Family::new_with_constructor(|| Histogram::new(RPC_SECONDS));
        r.register_with_unit(
            "rpc_duration",
            "Time from a unary RPC's request to the end of its response",
            Unit::Seconds,
            rpc_duration.clone(),
        );
        let streams_open = Family::default();
        r.register(
            "streams_open",
            "Streams open now, by service and method",
            streams_open.clone(),
        );
        let connections_open = Gauge::default();
        r.register(
            "connections_open",
            "Client connections open now",
            connections_open.clone(),
        );
        let connections = Counter::default();
        r.register(
            "connections",
            "Client connections accepted",
            connections.clone(),
        );
        let concurrency_in_use = Gauge::default();
        r.register(
            "concurrency_in_use",
            "RPCs in their handlers now, counted against the concurrency limit",
            concurrency_in_use.clone(),
        );
        let concurrency_limit: Gauge = Gauge::default();
        concurrency_limit.set(i64::try_from(options.concurrency_limit).unwrap_or(i64::MAX));
        r.register(
            "concurrency_limit",
            "Most RPCs in their handlers at once (--concurrency-limit)",
            concurrency_limit,
        );
        let shed = Family::default();
        r.register(
            "requests_shed",
            "Requests refused with RESOURCE_EXHAUSTED, by the limit that refused them \
             (concurrency, sessions)",
            shed.clone(),
        );

        let sessions: Family<Labels<1>, Gauge> = Family::default();
        r.register(
            "sessions",
            "Sessions held now, by controller kind",
            sessions.clone(),
        );
        let sessions_max: Gauge = Gauge::default();
        sessions_max.set(i64::try_from(options.max_sessions).unwrap_or(i64::MAX));
        r.register(
            "sessions_max",
            "Most sessions held at once (--max-sessions)",
            sessions_max,
        );
        let created: Family<Labels<1>, Counter> = Family::default();
        r.register(
            "sessions_created",
            "Sessions created, by controller kind",
            created.clone(),
        );
        let sessions_removed = Family::default();
        r.register(
            "sessions_removed",
            "Sessions removed, by controller kind and cause (deleted, evicted)",
            sessions_removed.clone(),
        );
        let steps: Family<Labels<1>, Counter> = Family::default();
        r.register(
            "steps",
            "Controller steps taken, by controller kind (retries answered from the cache \
             are not steps)",
            steps.clone(),
        );
        let retries: Family<Labels<1>, Counter> = Family::default();
        r.register(
            "step_retries",
            "Steps that repeated the last sequence and were answered from the cache, \
             by controller kind",
            retries.clone(),
        );
        let steps_rejected = Family::default();
        r.register(
            "steps_rejected",
            "Steps refused, the session unchanged, by reason (invalid_argument, \
             session_not_found, sequence, non_finite_state)",
            steps_rejected.clone(),
        );
        let saturated: Family<Labels<2>, Counter> = Family::default();
        r.register(
            "steps_saturated",
            "Steps whose command for a surface was clipped to its limit, by controller \
             kind and surface",
            saturated.clone(),
        );
        let compute: Histograms<1> = Family::new_with_constructor(|| Histogram::new(STEP_SECONDS));
        r.register_with_unit(
            "step_compute",
            "Time the controller spent on a step (compute_time_ns), by controller kind",
            Unit::Seconds,
            compute.clone(),
        );

        // Series with few label values exist from the start, at 0, so that
        // a rate over them is 0 rather than empty.
        for limit in [Limit::Concurrency, Limit::Sessions] {
            shed.get_or_create_owned(&[("limit", limit.label())]);
        }
        for reason in REJECTION_REASONS {
            steps_rejected.get_or_create_owned(&[("reason", reason)]);
        }
        for kind in ControllerKind::ALL {
            for cause in [Removal::Deleted, Removal::Evicted, Removal::Released] {
                sessions_removed
                    .get_or_create_owned(&[("kind", kind.name()), ("cause", cause_label(cause))]);
            }
        }

        let kinds = ControllerKind::ALL
            .into_iter()
            .map(|kind| {
                let label = [("kind", kind.name())];
                KindSeries {
                    kind,
                    sessions: sessions.get_or_create_owned(&label),
                    created: created.get_or_create_owned(&label),
                    steps: steps.get_or_create_owned(&label),
                    retries: retries.get_or_create_owned(&label),
                    compute: compute.get_or_create_owned(&label),
                    saturated: SURFACES.map(|surface| {
                        saturated
                            .get_or_create_owned(&[("kind", kind.name()), ("surface", surface)])
                    }),
                }
            })
            .collect();

        let state = StateSeries {
            commits: Counter::default(),
            changes: Counter::default(),
            failures: Counter::default(),
            commit_seconds: Histogram::new(COMMIT_SECONDS),
            pending: Gauge::default(),
        };
        r.register(
            "state_commits",
            "Group commits of the state store (checkpoints and logged steps written and synced)",
            state.commits.clone(),
        );
        r.register(
            "state_changes_committed",
            "Changes the state store committed (a checkpoint, a step, a removal each)",
            state.changes.clone(),
        );
        r.register(
            "state_commit_failures",
            "Writes of the state store that failed (each is retried; nothing is dropped)",
            state.failures.clone(),
        );
        r.register_with_unit(
            "state_commit_duration",
            "Time one group commit of the state store took, fsync included",
            Unit::Seconds,
            state.commit_seconds.clone(),
        );
        r.register(
            "state_pending_changes",
            "Changes handed to the state store and not yet committed, after its last commit",
            state.pending.clone(),
        );

        Self {
            registry: r,
            rpcs_started,
            rpcs_handled,
            rpc_duration,
            streams_open,
            connections_open,
            connections,
            concurrency_in_use,
            shed,
            kinds,
            sessions_removed,
            steps_rejected,
            state,
        }
    }

    /// The text exposition of every metric (OpenMetrics, which Prometheus reads).
    pub fn render(&self) -> String {
        let mut text = String::new();
        encode(&mut text, &self.registry).expect("writing into a String does not fail");
        text
    }

    fn kind(&self, kind: ControllerKind) -> Option<&KindSeries> {
        self.kinds.iter().find(|k| k.kind == kind)
    }

    /// An RPC of `service`/`method` arrived; `streaming` ones stay open until finished.
    pub fn rpc_started(&self, service: &'static str, method: &'static str, streaming: bool) {
        let labels = [("service", service), ("method", method)];
        self.rpcs_started.get_or_create(&labels).inc();
        if streaming {
            self.streams_open.get_or_create(&labels).inc();
        }
    }

    /// An RPC ended with `code` (its canonical name) after `elapsed`.
    pub fn rpc_finished(
        &self,
        service: &'static str,
        method: &'static str,
        streaming: bool,
        code: &'static str,
        elapsed: Duration,
    ) {
        let labels = [("service", service), ("method", method)];
        self.rpcs_handled
            .get_or_create(&[("service", service), ("method", method), ("code", code)])
            .inc();
        if streaming {
            self.streams_open.get_or_create(&labels).dec();
        } else {
            self.rpc_duration
                .get_or_create(&labels)
                .observe(elapsed.as_secs_f64());
        }
    }

    pub fn connection_opened(&self) {
        self.connections.inc();
        self.connections_open.inc();
    }

    pub fn connection_closed(&self) {
        self.connections_open.dec();
    }

    /// An RPC entered (`+1`) or left (`-1`) its handler under the concurrency limit.
    pub fn concurrency_changed(&self, by: i64) {
        self.concurrency_in_use.inc_by(by);
    }

    pub fn shed(&self, limit: Limit) {
        self.shed.get_or_create(&[("limit", limit.label())]).inc();
    }
}

impl StoreObserver for Metrics {
    fn created(&self, kind: ControllerKind) {
        if let Some(k) = self.kind(kind) {
            k.created.inc();
            k.sessions.inc();
        }
    }

    fn removed(&self, kind: ControllerKind, why: Removal) {
        if let Some(k) = self.kind(kind) {
            k.sessions.dec();
        }
        self.sessions_removed
            .get_or_create(&[("kind", kind.name()), ("cause", cause_label(why))])
            .inc();
    }

    fn session_limit_reached(&self) {
        self.shed(Limit::Sessions);
    }

    fn stepped(&self, kind: ControllerKind, record: &StepRecord) {
        if let Some(k) = self.kind(kind) {
            k.steps.inc();
            k.compute.observe(record.compute_time_ns as f64 * 1e-9);
            for (counter, &saturated) in k.saturated.iter().zip(&record.output.saturated) {
                if saturated {
                    counter.inc();
                }
            }
        }
    }

    fn retried(&self, kind: ControllerKind) {
        if let Some(k) = self.kind(kind) {
            k.retries.inc();
        }
    }

    fn state_committed(&self, changes: usize, took: Duration, pending: u64) {
        self.state.commits.inc();
        self.state.changes.inc_by(changes as u64);
        self.state.commit_seconds.observe(took.as_secs_f64());
        self.state
            .pending
            .set(i64::try_from(pending).unwrap_or(i64::MAX));
    }

    fn state_commit_failed(&self) {
        self.state.failures.inc();
    }

    fn rejected(&self, error: &Error) {
        self.steps_rejected
            .get_or_create(&[("reason", rejection_reason(error))])
            .inc();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_family_is_named_by_the_conventions() {
        let metrics = Metrics::new(&ServerOptions::default());
        metrics.rejected(&Error::SessionNotFound("a".into()));
        metrics.rpc_started("skyhold.v1.ControlService", "StepStream", true);
        metrics.rpc_finished(
            "skyhold.v1.ControlService",
            "Step",
            false,
            "OK",
            Duration::ZERO,
        );
        let text = metrics.render();
        let families: Vec<&str> = text
            .lines()
            .filter_map(|l| l.strip_prefix("# TYPE "))
            .collect();
        assert_eq!(families.len(), 25, "{text}");
        for family in families {
            let (name, kind) = family.split_once(' ').unwrap();
            assert!(name.starts_with("skyhold_"), "{family}");
            assert!(
                !name.ends_with("_total"),
                "{family}: the exposition adds _total"
            );
            if kind == "histogram" {
                assert!(name.ends_with("_seconds"), "{family}");
            }
        }
        assert!(text.contains("skyhold_steps_rejected_total{reason=\"session_not_found\"} 1"));
        assert!(text.contains("skyhold_sessions_max 100000"));
        assert!(text.contains("skyhold_build_info{version="));
    }
}
