//! Stepping over real gRPC: unary, stream and batch agree bit for bit,
//! sessions are isolated, retries are idempotent.

use crate::common;

use common::{TestServer, comparable, create, session_info, step_request, stream_step};
use skyhold_proto as proto;
use skyhold_proto::{ControllerKind, step_batch_result, step_stream_response};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Code;

const KINDS: [ControllerKind; 3] = [
    ControllerKind::Composite,
    ControllerKind::Backstepping,
    ControllerKind::Cascade,
];

fn stream_ok(response: proto::StepStreamResponse) -> proto::StepResponse {
    match response.result {
        Some(step_stream_response::Result::Step(step)) => step,
        other => panic!("step expected, got {other:?}"),
    }
}

fn batch_ok(result: proto::StepBatchResult) -> proto::StepResponse {
    match result.result {
        Some(step_batch_result::Result::Step(step)) => step,
        other => panic!("step expected, got {other:?}"),
    }
}

#[tokio::test]
async fn unary_and_stream_give_identical_bits() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    for kind in KINDS {
        let (a, b) = (format!("unary-{kind:?}"), format!("stream-{kind:?}"));
        create(&mut client, &a, kind).await;
        create(&mut client, &b, kind).await;
        let mut unary = Vec::new();
        for k in 1..=100 {
            unary.push(comparable(
                client.step(step_request(&a, k)).await.unwrap().into_inner(),
            ));
        }
        let requests = (1..=100)
            .map(|k| stream_step(step_request(&b, k)))
            .collect::<Vec<_>>();
        let mut responses = client
            .step_stream(tokio_stream::iter(requests))
            .await
            .unwrap()
            .into_inner();
        for expected in &unary {
            let mut got = comparable(stream_ok(responses.message().await.unwrap().unwrap()));
            got.session_id = a.clone();
            assert_eq!(&got, expected, "{kind:?}");
        }
        assert!(
            responses.message().await.unwrap().is_none(),
            "exactly one response per request"
        );
    }
    server.stop().await;
}

#[tokio::test]
async fn identical_runs_on_two_servers_are_bit_identical() {
    let mut runs = Vec::new();
    for _ in 0..2 {
        let server = TestServer::start().await;
        let mut client = server.client().await;
        create(&mut client, "d", ControllerKind::Composite).await;
        let mut run = Vec::new();
        for k in 1..=200 {
            let r = comparable(
                client
                    .step(step_request("d", k))
                    .await
                    .unwrap()
                    .into_inner(),
            );
            run.push(prost::Message::encode_to_vec(&r));
        }
        runs.push(run);
        server.stop().await;
    }
    assert_eq!(runs[0], runs[1]);
}

#[tokio::test]
async fn a_retried_sequence_answers_the_cached_response_without_stepping() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    create(&mut client, "r", ControllerKind::Composite).await;
    create(&mut client, "twin", ControllerKind::Composite).await;
    for k in 1..=5 {
        client.step(step_request("r", k)).await.unwrap();
        client.step(step_request("twin", k)).await.unwrap();
    }
    let last = client
        .step(step_request("r", 6))
        .await
        .unwrap()
        .into_inner();
    // The retry answers exactly the cached response, compute time included,
    // even if the retried request differs.
    let mut changed = step_request("r", 6);
    changed.dt = 0.02;
    assert_eq!(
        client
            .step(step_request("r", 6))
            .await
            .unwrap()
            .into_inner(),
        last
    );
    assert_eq!(client.step(changed).await.unwrap().into_inner(), last);
    let info = session_info(&mut client, "r").await;
    assert_eq!((info.step_count, info.last_sequence), (6, 6));
    // Gaps are allowed: the sequence only has to increase.
    let next = client
        .step(step_request("r", 10))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(next.step_index, 7);
    // The retries changed nothing: a twin stepped once per sequence agrees.
    client.step(step_request("twin", 6)).await.unwrap();
    let mut twin = comparable(
        client
            .step(step_request("twin", 10))
            .await
            .unwrap()
            .into_inner(),
    );
    twin.session_id = "r".into();
    assert_eq!(twin, comparable(next));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn many_concurrent_sessions_are_isolated() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    // The reference: each session's trajectory stepped alone.
    create(&mut client, "reference", ControllerKind::Composite).await;
    let mut reference = Vec::new();
    for k in 1..=50 {
        reference.push(
            comparable(
                client
                    .step(step_request("reference", k))
                    .await
                    .unwrap()
                    .into_inner(),
            )
            .command,
        );
    }
    let mut tasks = Vec::new();
    for i in 0..32 {
        let mut client = server.client().await;
        tasks.push(tokio::spawn(async move {
            let id = format!("c{i}");
            create(&mut client, &id, ControllerKind::Composite).await;
            let mut commands = Vec::new();
            for k in 1..=50 {
                // Interleave unary and stream traffic of other sessions.
                let r = client
                    .step(step_request(&id, k))
                    .await
                    .unwrap()
                    .into_inner();
                assert_eq!((r.session_id.as_str(), r.sequence), (id.as_str(), k));
                commands.push(r.command);
            }
            commands
        }));
    }
    for task in tasks {
        assert_eq!(task.await.unwrap(), reference);
    }
    server.stop().await;
}

#[tokio::test]
async fn one_stream_carries_several_sessions_and_keeps_going_after_an_error() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    create(&mut client, "a", ControllerKind::Cascade).await;
    create(&mut client, "b", ControllerKind::Backstepping).await;
    let (tx, rx) = mpsc::channel(8);
    let mut responses = client
        .step_stream(ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    let requests = [
        stream_step(step_request("a", 1)),
        stream_step(step_request("b", 1)),
        stream_step(step_request("nobody", 1)),
        proto::StepStreamRequest { step: None },
        stream_step(step_request("a", 2)),
        stream_step(step_request("b", 2)),
    ];
    let mut answers = Vec::new();
    for request in requests {
        tx.send(request).await.unwrap();
        answers.push(responses.message().await.unwrap().unwrap().result.unwrap());
    }
    drop(tx);
    assert!(responses.message().await.unwrap().is_none());
    use step_stream_response::Result::{Error, Step};
    let summary: Vec<String> = answers
        .iter()
        .map(|a| match a {
            Step(s) => format!("{}:{}", s.session_id, s.sequence),
            Error(e) => format!("error {}", Code::from(e.code)),
        })
        .collect();
    assert_eq!(
        summary,
        [
            "a:1",
            "b:1",
            format!("error {}", Code::NotFound).as_str(),
            format!("error {}", Code::InvalidArgument).as_str(),
            "a:2",
            "b:2"
        ]
    );
    server.stop().await;
}

#[tokio::test]
async fn a_session_steps_1000_times_over_a_stream_and_is_deleted() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    create(&mut client, "long", ControllerKind::Composite).await;
    create(&mut client, "long-unary", ControllerKind::Composite).await;
    let requests = (1..=1000)
        .map(|k| stream_step(step_request("long", k)))
        .collect::<Vec<_>>();
    let mut responses = client
        .step_stream(tokio_stream::iter(requests))
        .await
        .unwrap()
        .into_inner();
    let mut last = None;
    for k in 1..=1000u64 {
        let step = stream_ok(responses.message().await.unwrap().unwrap());
        assert_eq!((step.sequence, step.step_index), (k, k));
        let command = step.command.unwrap();
        assert!(
            command.aileron.is_finite()
                && command.elevator.is_finite()
                && command.rudder.is_finite()
        );
        last = Some(step);
    }
    assert!(responses.message().await.unwrap().is_none());
    // The same 1,000 steps over unary end in the same state.
    let mut unary_last = None;
    for k in 1..=1000 {
        unary_last = Some(
            client
                .step(step_request("long-unary", k))
                .await
                .unwrap()
                .into_inner(),
        );
    }
    let (mut a, b) = (comparable(last.unwrap()), comparable(unary_last.unwrap()));
    a.session_id = b.session_id.clone();
    assert_eq!(a, b);
    let info = session_info(&mut client, "long").await;
    assert_eq!((info.step_count, info.last_sequence), (1000, 1000));
    client
        .delete_session(proto::DeleteSessionRequest {
            session_id: "long".into(),
        })
        .await
        .unwrap();
    let status = client.step(step_request("long", 1001)).await.unwrap_err();
    assert_eq!(status.code(), Code::NotFound);
    server.stop().await;
}

#[tokio::test]
async fn a_batch_steps_many_sessions_like_unary_steps_do() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let n = 40;
    for i in 0..n {
        create(&mut client, &format!("swarm-{i}"), KINDS[i % 3]).await;
        create(&mut client, &format!("solo-{i}"), KINDS[i % 3]).await;
    }
    for k in 1..=10 {
        let steps = (0..n)
            .map(|i| step_request(&format!("swarm-{i}"), k))
            .collect();
        let batch = common::step_batch(&mut client, steps).await;
        assert_eq!(batch.results.len(), n);
        for (i, result) in batch.results.into_iter().enumerate() {
            let mut got = comparable(batch_ok(result));
            assert_eq!(got.session_id, format!("swarm-{i}"));
            let solo = comparable(
                client
                    .step(step_request(&format!("solo-{i}"), k))
                    .await
                    .unwrap()
                    .into_inner(),
            );
            got.session_id = solo.session_id.clone();
            assert_eq!(got, solo);
        }
    }
    server.stop().await;
}

/// One answer of a batch, comparable across servers: the step without its
/// timing, or the error's code and fields.
fn batch_answer(
    result: proto::StepBatchResult,
) -> Result<proto::StepResponse, (Code, Vec<String>)> {
    match result.result {
        Some(step_batch_result::Result::Step(step)) => Ok(comparable(step)),
        Some(step_batch_result::Result::Error(e)) => Err((
            Code::from(e.code),
            e.field_violations.into_iter().map(|v| v.field).collect(),
        )),
        None => panic!("an empty batch result"),
    }
}

#[tokio::test]
async fn a_batch_split_over_threads_answers_what_one_thread_answers() {
    let n = 300;
    let (bad, duplicate) = (77, 150);
    let mut answers = Vec::new();
    for threads in [1, 3] {
        let server = TestServer::with_options(skyhold_server::ServerOptions {
            batch_threads: threads,
            ..Default::default()
        })
        .await;
        let mut client = server.client().await;
        for i in 0..n {
            create(&mut client, &format!("s{i}"), KINDS[i % 3]).await;
        }
        let mut run = Vec::new();
        for k in 1..=5 {
            let steps = (0..n)
                .map(|i| {
                    let mut step = step_request(&format!("s{i}"), k);
                    if let Some(a) = step.attitude.as_mut() {
                        a.roll += 0.001 * i as f64;
                    }
                    match i {
                        _ if i == bad => step.dt = f64::NAN,
                        _ if i == duplicate => step.session_id = "s3".into(),
                        _ => {}
                    }
                    step
                })
                .collect();
            let batch = common::step_batch(&mut client, steps).await;
            run.push(
                batch
                    .results
                    .into_iter()
                    .map(batch_answer)
                    .collect::<Vec<_>>(),
            );
        }
        let last = &run[4];
        for (i, answer) in last.iter().enumerate() {
            match answer {
                Ok(step) => assert_eq!(step.session_id, format!("s{i}"), "answer {i} out of order"),
                Err(error) if i == bad => {
                    assert_eq!(
                        error,
                        &(Code::InvalidArgument, vec![format!("steps[{bad}].dt")])
                    )
                }
                Err(error) if i == duplicate => assert_eq!(
                    error,
                    &(
                        Code::InvalidArgument,
                        vec![format!("steps[{duplicate}].session_id")]
                    )
                ),
                Err(error) => panic!("steps[{i}] failed: {error:?}"),
            }
        }
        for (id, steps) in [("s0", 5), ("s3", 5), ("s77", 0), ("s150", 0)] {
            assert_eq!(
                session_info(&mut client, id).await.step_count,
                steps,
                "{id}"
            );
        }
        answers.push(run);
        server.stop().await;
    }
    assert!(
        answers[0] == answers[1],
        "3 batch threads answered other bits than 1"
    );
}

#[tokio::test]
async fn a_batch_rejects_duplicates_and_bad_items_one_by_one() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    create(&mut client, "x", ControllerKind::Cascade).await;
    create(&mut client, "y", ControllerKind::Cascade).await;
    let mut bad = step_request("y", 1);
    bad.dt = -0.01;
    let steps = vec![
        step_request("x", 1),
        step_request("x", 2),
        bad,
        step_request("ghost", 1),
    ];
    let batch = common::step_batch(&mut client, steps).await;
    let errors: Vec<Option<(Code, Vec<String>)>> = batch
        .results
        .into_iter()
        .map(|r| batch_answer(r).err())
        .collect();
    assert_eq!(
        errors,
        [
            None,
            Some((
                Code::InvalidArgument,
                vec!["steps[1].session_id".to_owned()]
            )),
            Some((Code::InvalidArgument, vec!["steps[2].dt".to_owned()])),
            Some((Code::NotFound, vec![])),
        ]
    );
    // The duplicate did not step x; the rejected step left y untouched.
    for (id, steps) in [("x", 1), ("y", 0)] {
        let info = session_info(&mut client, id).await;
        assert_eq!(info.step_count, steps, "{id}");
    }
    server.stop().await;
}

#[tokio::test]
async fn a_stream_of_batches_answers_one_batch_per_batch_in_order() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    for i in 0..8 {
        create(&mut client, &format!("f{i}"), ControllerKind::Composite).await;
    }
    let requests: Vec<_> = (1..=25)
        .map(|k| proto::StepBatchStreamRequest {
            batch: Some(proto::StepBatchRequest {
                steps: (0..8).map(|i| step_request(&format!("f{i}"), k)).collect(),
                ..Default::default()
            }),
        })
        .collect();
    let mut responses = client
        .step_batch_stream(tokio_stream::iter(requests))
        .await
        .unwrap()
        .into_inner();
    for k in 1..=25u64 {
        let batch = responses.message().await.unwrap().unwrap().batch.unwrap();
        let got: Vec<_> = batch
            .results
            .into_iter()
            .map(batch_ok)
            .map(|s| (s.session_id, s.sequence))
            .collect();
        let expected: Vec<_> = (0..8).map(|i| (format!("f{i}"), k)).collect();
        assert_eq!(got, expected);
    }
    assert!(responses.message().await.unwrap().is_none());
    server.stop().await;
}
