//! The Prometheus endpoint of a real server under load: scraped while
//! streams, unary steps and batches run, parsed, and every counter checked
//! against what the load did (the steps, retries, refusals, saturated
//! surfaces and compute times the responses reported).

use crate::common;

use std::collections::HashMap;
use std::time::Duration;

use common::prometheus::Scrape;
use common::{TestServer, create, create_request, step_batch, step_request, stream_step};
use skyhold_proto as proto;
use skyhold_proto::{ControllerKind, step_batch_result, step_stream_response};
use skyhold_server::ServerOptions;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Code;

const STREAM_STEPS: u64 = 400;
const UNARY_STEPS: u64 = 60;
const BATCHES: u64 = 30;
const SURFACES: [&str; 3] = ["aileron", "elevator", "rudder"];

/// What the responses said, per controller kind.
#[derive(Debug, Default, Clone)]
struct Tally {
    steps: u64,
    saturated: [u64; 3],
    compute_ns: u64,
}

impl Tally {
    fn add(&mut self, step: &proto::StepResponse) {
        self.steps += 1;
        let s = step.saturated.unwrap_or_default();
        for (n, flag) in self
            .saturated
            .iter_mut()
            .zip([s.aileron, s.elevator, s.rudder])
        {
            *n += u64::from(flag);
        }
        self.compute_ns += step.compute_time_ns;
    }
}

/// A step far from its reference, so that the surfaces saturate at times.
fn hard_step(id: &str, k: u64) -> proto::StepRequest {
    let mut step = step_request(id, k);
    step.reference = Some(proto::Attitude {
        roll: if k % 50 < 25 { 1.2 } else { -1.2 },
        pitch: 0.4,
        yaw: 0.0,
    });
    step
}

fn rpcs(scrape: &Scrape, method: &str, code: &str) -> f64 {
    scrape.sum(
        "skyhold_rpcs_handled_total",
        &[("method", method), ("code", code)],
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_counters_move_as_the_load_says() {
    let server = TestServer::with_metrics(ServerOptions {
        max_sessions: 4,
        ..ServerOptions::default()
    })
    .await;
    let mut client = server.client().await;

    let idle = server.scrape().await;
    assert!(
        idle.content_type
            .starts_with("application/openmetrics-text"),
        "{}",
        idle.content_type
    );
    assert_eq!(
        idle.sum(
            "skyhold_build_info",
            &[("version", env!("CARGO_PKG_VERSION"))]
        ),
        1.0
    );
    assert_eq!(idle.sum("skyhold_sessions_max", &[]), 4.0);
    assert_eq!(idle.sum("skyhold_steps_total", &[]), 0.0);

    for (id, kind) in [
        ("unary", ControllerKind::Composite),
        ("batched", ControllerKind::Composite),
        ("streamed", ControllerKind::Cascade),
        ("doomed", ControllerKind::Backstepping),
    ] {
        create(&mut client, id, kind).await;
    }
    let full = client
        .create_session(create_request("fifth", ControllerKind::Cascade))
        .await
        .unwrap_err();
    assert_eq!(full.code(), Code::ResourceExhausted);

    // A stream in the background, scraped while it runs.
    let mut streamer = client.clone();
    let stream = tokio::spawn(async move {
        let (tx, rx) = mpsc::channel(8);
        let mut answers = streamer
            .step_stream(ReceiverStream::new(rx))
            .await
            .unwrap()
            .into_inner();
        let mut tally = Tally::default();
        for k in 1..=STREAM_STEPS {
            tx.send(stream_step(hard_step("streamed", k)))
                .await
                .unwrap();
            match answers.message().await.unwrap().unwrap().result.unwrap() {
                step_stream_response::Result::Step(step) => tally.add(&step),
                other => panic!("step expected, got {other:?}"),
            }
        }
        drop(tx);
        assert!(answers.message().await.unwrap().is_none());
        tally
    });
    let mut scrapes = Vec::new();
    while !stream.is_finished() && scrapes.len() < 200 {
        scrapes.push(server.scrape().await);
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    let streamed = stream.await.unwrap();
    assert!(!scrapes.is_empty());
    let cascade_steps: Vec<f64> = scrapes
        .iter()
        .map(|s| s.sum("skyhold_steps_total", &[("kind", "cascade")]))
        .collect();
    assert!(
        cascade_steps.windows(2).all(|w| w[0] <= w[1]),
        "a counter never goes down: {cascade_steps:?}"
    );
    assert!(
        scrapes
            .iter()
            .all(|s| s.sum("skyhold_streams_open", &[("method", "StepStream")]) <= 1.0)
    );
    if scrapes.len() > 2 {
        // The stream was open while the middle scrapes ran.
        let middle = &scrapes[scrapes.len() / 2];
        assert_eq!(
            middle.sum("skyhold_streams_open", &[("method", "StepStream")]),
            1.0,
            "{}",
            middle.text
        );
    }

    // Unary steps, a retry, and each way a step is refused.
    let mut unary = Tally::default();
    for k in 1..=UNARY_STEPS {
        unary.add(
            &client
                .step(hard_step("unary", k))
                .await
                .unwrap()
                .into_inner(),
        );
    }
    client.step(hard_step("unary", UNARY_STEPS)).await.unwrap();
    let refused = [
        (hard_step("unary", 1), Code::FailedPrecondition),
        (hard_step("nobody", 1), Code::NotFound),
        (
            {
                let mut bad = hard_step("unary", UNARY_STEPS + 1);
                bad.attitude.as_mut().unwrap().roll = f64::NAN;
                bad
            },
            Code::InvalidArgument,
        ),
    ];
    for (request, code) in refused {
        assert_eq!(client.step(request).await.unwrap_err().code(), code);
    }

    // Batches, each with a session named twice.
    let mut batched = HashMap::<&str, Tally>::new();
    for k in 1..=BATCHES {
        let steps = vec![
            hard_step("batched", k),
            hard_step("doomed", k),
            hard_step("batched", k + 1000),
        ];
        let answer = step_batch(&mut client, steps).await;
        for (result, kind) in answer
            .results
            .iter()
            .zip(["composite", "backstepping", "dup"])
        {
            match &result.result {
                Some(step_batch_result::Result::Step(step)) => {
                    batched.entry(kind).or_default().add(step)
                }
                Some(step_batch_result::Result::Error(e)) => {
                    assert_eq!((kind, e.code), ("dup", Code::InvalidArgument as i32))
                }
                None => panic!("empty result"),
            }
        }
    }
    client
        .delete_session(proto::DeleteSessionRequest {
            session_id: "doomed".into(),
        })
        .await
        .unwrap();
    for _ in 0..2 {
        common::health_status(server.channel().await, "").await;
    }

    let after = server.scrape().await;
    let expected: [(&str, Tally); 3] = [
        ("composite", {
            let mut t = unary.clone();
            let b = batched["composite"].clone();
            t.steps += b.steps;
            t.compute_ns += b.compute_ns;
            for i in 0..3 {
                t.saturated[i] += b.saturated[i];
            }
            t
        }),
        ("backstepping", batched["backstepping"].clone()),
        ("cascade", streamed),
    ];
    for (kind, tally) in &expected {
        let k = [("kind", *kind)];
        assert_eq!(
            after.sum("skyhold_steps_total", &k),
            tally.steps as f64,
            "{kind}"
        );
        assert_eq!(
            after.sum("skyhold_step_compute_seconds_count", &k),
            tally.steps as f64,
            "{kind}"
        );
        let seconds = after.sum("skyhold_step_compute_seconds_sum", &k);
        let reported = tally.compute_ns as f64 * 1e-9;
        assert!(
            (seconds - reported).abs() <= 1e-9 * reported.max(1e-3),
            "{kind}: {seconds} vs {reported}"
        );
        for (i, surface) in SURFACES.iter().enumerate() {
            assert_eq!(
                after.sum(
                    "skyhold_steps_saturated_total",
                    &[("kind", *kind), ("surface", surface)]
                ),
                tally.saturated[i] as f64,
                "{kind} {surface}"
            );
        }
    }
    assert!(
        expected
            .iter()
            .any(|(_, t)| t.saturated.iter().sum::<u64>() > 0),
        "the load saturates some surfaces"
    );
    assert_eq!(
        after.sum("skyhold_step_retries_total", &[("kind", "composite")]),
        1.0
    );
    for (reason, n) in [
        ("sequence", 1.0),
        ("session_not_found", 1.0),
        ("invalid_argument", 1.0 + BATCHES as f64),
        ("non_finite_state", 0.0),
    ] {
        assert_eq!(
            after.sum("skyhold_steps_rejected_total", &[("reason", reason)]),
            n,
            "{reason}"
        );
    }

    for (kind, held, created) in [
        ("composite", 2.0, 2.0),
        ("cascade", 1.0, 1.0),
        ("backstepping", 0.0, 1.0),
    ] {
        assert_eq!(
            after.sum("skyhold_sessions", &[("kind", kind)]),
            held,
            "{kind}"
        );
        assert_eq!(
            after.sum("skyhold_sessions_created_total", &[("kind", kind)]),
            created,
            "{kind}"
        );
    }
    assert_eq!(
        after.sum(
            "skyhold_sessions_removed_total",
            &[("kind", "backstepping"), ("cause", "deleted")]
        ),
        1.0
    );
    assert_eq!(
        after.sum("skyhold_requests_shed_total", &[("limit", "sessions")]),
        1.0
    );
    assert_eq!(
        after.sum("skyhold_requests_shed_total", &[("limit", "concurrency")]),
        0.0
    );

    let unary_calls = UNARY_STEPS + 1 + 3;
    assert_eq!(rpcs(&after, "Step", "OK"), (UNARY_STEPS + 1) as f64);
    for code in ["FAILED_PRECONDITION", "NOT_FOUND", "INVALID_ARGUMENT"] {
        assert_eq!(rpcs(&after, "Step", code), 1.0, "{code}");
    }
    assert_eq!(rpcs(&after, "CreateSession", "OK"), 4.0);
    assert_eq!(rpcs(&after, "CreateSession", "RESOURCE_EXHAUSTED"), 1.0);
    assert_eq!(rpcs(&after, "StepBatch", "OK"), BATCHES as f64);
    assert_eq!(rpcs(&after, "StepStream", "OK"), 1.0);
    assert_eq!(rpcs(&after, "DeleteSession", "OK"), 1.0);
    assert_eq!(
        after.sum(
            "skyhold_rpcs_handled_total",
            &[
                ("service", "grpc.health.v1.Health"),
                ("method", "Check"),
                ("code", "OK")
            ]
        ),
        2.0
    );
    let step = [("service", "skyhold.v1.ControlService"), ("method", "Step")];
    assert_eq!(
        after.sum("skyhold_rpcs_started_total", &step),
        unary_calls as f64
    );
    assert_eq!(
        after.sum("skyhold_rpc_duration_seconds_count", &step),
        unary_calls as f64
    );
    assert_eq!(
        after.sum(
            "skyhold_rpc_duration_seconds_bucket",
            &[("method", "Step"), ("le", "+Inf")]
        ),
        unary_calls as f64
    );
    // Streams are counted open, not timed.
    assert_eq!(
        after.sum("skyhold_streams_open", &[("method", "StepStream")]),
        0.0
    );
    assert_eq!(
        after.sum(
            "skyhold_rpc_duration_seconds_count",
            &[("method", "StepStream")]
        ),
        0.0
    );
    assert!(after.sum("skyhold_connections_total", &[]) >= 2.0);
    assert!(after.sum("skyhold_connections_open", &[]) >= 1.0);
    assert_eq!(after.sum("skyhold_concurrency_in_use", &[]), 0.0);
    assert_eq!(after.sum("skyhold_concurrency_limit", &[]), 1024.0);
    server.stop().await;
}

/// docs/operations.md lists every metric family a loaded server exposes,
/// with its type, and no other.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn docs_operations_lists_every_metric() {
    let server = TestServer::with_metrics(ServerOptions::default()).await;
    let mut client = server.client().await;
    create(&mut client, "listed", ControllerKind::Composite).await;
    client.step(step_request("listed", 1)).await.unwrap();
    let (tx, rx) = mpsc::channel(1);
    let stream = client.step_stream(ReceiverStream::new(rx)).await.unwrap();
    let exposed = server.scrape().await.families();
    drop((tx, stream));

    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/operations.md"))
        .expect("docs/operations.md");
    let documented: std::collections::BTreeSet<(String, String)> = doc
        .lines()
        .filter(|l| l.starts_with("| `skyhold_"))
        .map(|l| {
            let cells: Vec<&str> = l.trim_matches('|').split('|').map(str::trim).collect();
            let name = cells[0].trim_matches('`');
            // The docs name counters as queried, with `_total`.
            let family = match cells[1] {
                "counter" => name.strip_suffix("_total").unwrap_or(name),
                "info" => name.strip_suffix("_info").unwrap_or(name),
                _ => name,
            };
            (family.to_owned(), cells[1].to_owned())
        })
        .collect();
    assert_eq!(
        documented, exposed,
        "docs/operations.md's table against a scrape"
    );
    server.stop().await;
}
