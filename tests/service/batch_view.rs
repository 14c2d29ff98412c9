//! The response views of `StepBatch` and `StepBatchStream` against a real
//! server on a loopback port: what the commands view carries, that it is the
//! same step as the full view, how a retried step is answered, and how an
//! unknown view is refused.

use crate::common;

use common::{TestServer, comparable, create, session_info, step_request, violated_fields};
use prost::Message;
use skyhold_proto::control_service_client::ControlServiceClient;
use skyhold_proto::{self as proto, ControllerKind, ResponseView, step_batch_result};
use tonic::Code;
use tonic::transport::Channel;

const KINDS: [ControllerKind; 3] = [
    ControllerKind::Composite,
    ControllerKind::Backstepping,
    ControllerKind::Cascade,
];

/// The fields `RESPONSE_VIEW_COMMANDS` documents, taken from a full response.
fn commands_of(full: &proto::StepResponse) -> proto::StepResponse {
    proto::StepResponse {
        session_id: full.session_id.clone(),
        sequence: full.sequence,
        step_index: full.step_index,
        command: full.command,
        saturated: full.saturated,
        fault_observable: full.fault_observable,
        compute_time_ns: full.compute_time_ns,
        durable_sequence: full.durable_sequence,
        unsaturated_command: None,
        estimates: None,
        tracking_error: None,
        reference: None,
    }
}

fn batch(steps: Vec<proto::StepRequest>, view: ResponseView) -> proto::StepBatchRequest {
    proto::StepBatchRequest {
        steps,
        view: view as i32,
    }
}

fn step_of(result: proto::StepBatchResult) -> proto::StepResponse {
    match result.result {
        Some(step_batch_result::Result::Step(step)) => step,
        other => panic!("expected a step, got {other:?}"),
    }
}

/// Steps `steps` in one batch and returns the step responses, in order.
async fn step_batch(
    client: &mut ControlServiceClient<Channel>,
    steps: Vec<proto::StepRequest>,
    view: ResponseView,
) -> Vec<proto::StepResponse> {
    let n = steps.len();
    let results = client
        .step_batch(batch(steps, view))
        .await
        .expect("batch accepted")
        .into_inner()
        .results;
    assert_eq!(results.len(), n);
    results.into_iter().map(step_of).collect()
}

async fn step_count(client: &mut ControlServiceClient<Channel>, id: &str) -> (u64, u64) {
    let info = session_info(client, id).await;
    (info.step_count, info.last_sequence)
}

/// `id` renamed, so that twin sessions' responses can be compared.
fn renamed(mut response: proto::StepResponse, id: &str) -> proto::StepResponse {
    response.session_id = id.to_owned();
    response
}

#[tokio::test]
async fn the_commands_view_is_the_full_step_with_only_the_documented_fields() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    // Triplets of twin sessions flying the same inputs, one per view.
    let views = [
        ResponseView::Full,
        ResponseView::Commands,
        ResponseView::Unspecified,
    ];
    for kind in KINDS {
        for view in views {
            create(&mut client, &format!("{kind:?}-{view:?}"), kind).await;
        }
    }
    for k in 1..=30 {
        let mut answers = Vec::new();
        for view in views {
            let steps = KINDS
                .iter()
                .map(|kind| step_request(&format!("{kind:?}-{view:?}"), k))
                .collect();
            answers.push(step_batch(&mut client, steps, view).await);
        }
        for (i, kind) in KINDS.iter().enumerate() {
            let id = format!("{kind:?}");
            let full = &answers[0][i];
            let commands = &answers[1][i];
            let unspecified = &answers[2][i];
            assert!(full.estimates.is_some() && full.tracking_error.is_some());
            assert!(commands.command.is_some() && commands.saturated.is_some());
            assert_eq!(
                comparable(renamed(commands.clone(), &id)),
                comparable(renamed(commands_of(full), &id)),
                "{kind:?} step {k}"
            );
            assert_eq!(
                comparable(renamed(unspecified.clone(), &id)),
                comparable(renamed(full.clone(), &id)),
                "{kind:?} step {k}: an unspecified view is the full view"
            );
            assert!(
                commands.encoded_len() < full.encoded_len(),
                "{kind:?}: {} bytes in the commands view, {} in full",
                commands.encoded_len(),
                full.encoded_len()
            );
        }
    }
    server.stop().await;
}

#[tokio::test]
async fn a_retried_step_answers_the_cached_step_in_the_view_asked_now() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    for id in ["full-first", "commands-first", "twin"] {
        create(&mut client, id, ControllerKind::Composite).await;
    }
    let mut last_full = None;
    let mut last_commands = None;
    let mut last_twin = None;
    for k in 1..=5 {
        last_full = step_batch(
            &mut client,
            vec![step_request("full-first", k)],
            ResponseView::Full,
        )
        .await
        .pop();
        last_commands = step_batch(
            &mut client,
            vec![step_request("commands-first", k)],
            ResponseView::Commands,
        )
        .await
        .pop();
        last_twin = step_batch(
            &mut client,
            vec![step_request("twin", k)],
            ResponseView::Full,
        )
        .await
        .pop();
    }
    let (full, commands, twin) = (
        last_full.unwrap(),
        last_commands.unwrap(),
        last_twin.unwrap(),
    );

    // Retries carry other inputs on purpose: the cached step is answered,
    // compute time included, and nothing is stepped again.
    let mut retry = step_request("full-first", 5);
    retry.dt = 0.02;
    let again = step_batch(&mut client, vec![retry.clone()], ResponseView::Commands).await;
    assert_eq!(again, [commands_of(&full)]);
    let again = step_batch(&mut client, vec![retry], ResponseView::Full).await;
    assert_eq!(again, std::slice::from_ref(&full));
    assert_eq!(step_count(&mut client, "full-first").await, (5, 5));

    // Stepped in the commands view, the full view of the same cached step
    // holds the estimates its twin answered.
    let again = step_batch(
        &mut client,
        vec![step_request("commands-first", 5)],
        ResponseView::Full,
    )
    .await
    .pop()
    .unwrap();
    assert_eq!(commands_of(&again), commands);
    assert_eq!(
        comparable(renamed(again, "twin")),
        comparable(twin),
        "the full view of a step first answered in the commands view"
    );
    assert_eq!(step_count(&mut client, "commands-first").await, (5, 5));
    server.stop().await;
}

#[tokio::test]
async fn an_unknown_view_refuses_the_whole_batch_before_any_step() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    create(&mut client, "v", ControllerKind::Cascade).await;
    let request = proto::StepBatchRequest {
        steps: vec![step_request("v", 1)],
        view: 7,
    };
    let status = client.step_batch(request).await.unwrap_err();
    assert_eq!(status.code(), Code::InvalidArgument);
    assert_eq!(violated_fields(&status), ["view"]);
    assert!(status.message().contains('7'), "{}", status.message());
    assert_eq!(step_count(&mut client, "v").await, (0, 0));

    // Too many steps and an unknown view: both are named.
    let request = proto::StepBatchRequest {
        steps: (1..=10_001).map(|k| step_request("v", k)).collect(),
        view: -1,
    };
    let status = client.step_batch(request).await.unwrap_err();
    assert_eq!(status.code(), Code::InvalidArgument);
    assert_eq!(violated_fields(&status), ["steps", "view"]);
    assert_eq!(step_count(&mut client, "v").await, (0, 0));
    server.stop().await;
}

#[tokio::test]
async fn a_stream_of_batches_takes_each_batch_in_its_own_view() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    for i in 0..4 {
        create(&mut client, &format!("f{i}"), ControllerKind::Composite).await;
    }
    let views = [
        ResponseView::Commands,
        ResponseView::Full,
        ResponseView::Unspecified,
    ];
    let mut requests: Vec<_> = (1..=9u64)
        .map(|k| proto::StepBatchStreamRequest {
            batch: Some(batch(
                (0..4).map(|i| step_request(&format!("f{i}"), k)).collect(),
                views[(k as usize - 1) % views.len()],
            )),
        })
        .collect();
    // The tenth batch names an unknown view: the stream ends with it, unstepped.
    requests.push(proto::StepBatchStreamRequest {
        batch: Some(proto::StepBatchRequest {
            steps: (0..4).map(|i| step_request(&format!("f{i}"), 10)).collect(),
            view: 3,
        }),
    });
    let mut responses = client
        .step_batch_stream(tokio_stream::iter(requests))
        .await
        .unwrap()
        .into_inner();
    for k in 1..=9u64 {
        let answer = responses.message().await.unwrap().unwrap().batch.unwrap();
        let full = views[(k as usize - 1) % views.len()] != ResponseView::Commands;
        for (i, result) in answer.results.into_iter().enumerate() {
            let step = step_of(result);
            assert_eq!(
                (step.session_id.as_str(), step.sequence),
                (&*format!("f{i}"), k)
            );
            assert!(step.command.is_some());
            assert_eq!(step.estimates.is_some(), full, "batch {k}");
            assert_eq!(step.unsaturated_command.is_some(), full, "batch {k}");
        }
    }
    let status = responses.message().await.unwrap_err();
    assert_eq!(status.code(), Code::InvalidArgument);
    assert_eq!(violated_fields(&status), ["batch.view"]);
    for i in 0..4 {
        assert_eq!(step_count(&mut client, &format!("f{i}")).await, (9, 9));
    }
    server.stop().await;
}
