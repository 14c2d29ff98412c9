//! A panic inside a step is contained: that request gets INTERNAL, the
//! session is marked FAILED (GetSession and ListSessions say so, and it
//! refuses to step) until ResetSession revives it, and every other session,
//! on the same stream and batch too, is served as if nothing happened.
//! The panic is the server library's fault injection, which these tests
//! turn on (it panics only for sessions named for it).

use crate::common;

use common::{TestServer, comparable, create, session_info, step_request, stream_step};
use skyhold_proto as proto;
use skyhold_proto::{ControllerKind, SessionState, step_batch_result, step_stream_response};
use skyhold_server::session::{
    FAULT_INJECTION_PANIC, FAULT_INJECTION_SEQUENCE, enable_fault_injection,
};
use tonic::Code;
use tonic_types::StatusExt;

const BOOM: u64 = FAULT_INJECTION_SEQUENCE;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_panicking_step_is_internal_marks_its_session_failed_and_spares_everyone_else() {
    enable_fault_injection();
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let doomed = format!("{FAULT_INJECTION_PANIC}-unary");
    create(&mut client, &doomed, ControllerKind::Composite).await;
    create(&mut client, "bystander", ControllerKind::Composite).await;
    create(&mut client, "twin", ControllerKind::Composite).await;
    for k in 1..BOOM {
        client.step(step_request(&doomed, k)).await.unwrap();
    }
    let status = client.step(step_request(&doomed, BOOM)).await.unwrap_err();
    assert_eq!(status.code(), Code::Internal, "{status:?}");
    assert!(status.message().contains("marked failed"), "{status:?}");

    let info = session_info(&mut client, &doomed).await;
    assert_eq!(info.state(), SessionState::Failed);
    assert!(
        info.state_reason.contains("panicked"),
        "{:?}",
        info.state_reason
    );
    let listed = client
        .list_sessions(proto::ListSessionsRequest::default())
        .await
        .unwrap()
        .into_inner();
    let states: Vec<_> = listed
        .sessions
        .iter()
        .map(|s| (s.session_id.as_str(), s.state()))
        .collect();
    assert!(states.contains(&(doomed.as_str(), SessionState::Failed)));
    assert!(states.contains(&("bystander", SessionState::Ready)));

    // A failed session refuses to step, whatever the step.
    let status = client
        .step(step_request(&doomed, BOOM + 1))
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::FailedPrecondition);
    let failure = status
        .get_error_details()
        .precondition_failure()
        .cloned()
        .unwrap();
    assert_eq!(failure.violations[0].r#type, "FAILED");

    // Everyone else is served, and their steps are as if nothing happened.
    for k in 1..=30 {
        let mut a = comparable(
            client
                .step(step_request("bystander", k))
                .await
                .unwrap()
                .into_inner(),
        );
        let b = comparable(
            client
                .step(step_request("twin", k))
                .await
                .unwrap()
                .into_inner(),
        );
        a.session_id.clone_from(&b.session_id);
        assert_eq!(a, b);
    }

    // Reset revives it, and it steps like a new session.
    let reset = client
        .reset_session(proto::ResetSessionRequest {
            session_id: doomed.clone(),
        })
        .await
        .unwrap()
        .into_inner()
        .session
        .unwrap();
    assert_eq!(reset.state(), SessionState::Ready);
    assert!(reset.state_reason.is_empty());
    create(&mut client, "fresh", ControllerKind::Composite).await;
    for k in 1..BOOM {
        let mut a = comparable(
            client
                .step(step_request(&doomed, k))
                .await
                .unwrap()
                .into_inner(),
        );
        let b = comparable(
            client
                .step(step_request("fresh", k))
                .await
                .unwrap()
                .into_inner(),
        );
        a.session_id.clone_from(&b.session_id);
        assert_eq!(a, b);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_panic_on_a_stream_or_in_a_batch_is_that_items_internal_error_and_the_rest_go_on() {
    enable_fault_injection();
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let doomed = format!("{FAULT_INJECTION_PANIC}-stream");
    create(&mut client, &doomed, ControllerKind::Cascade).await;
    create(&mut client, "neighbour", ControllerKind::Cascade).await;
    let mut requests = Vec::new();
    for k in 1..=BOOM + 2 {
        requests.push(stream_step(step_request(&doomed, k)));
        requests.push(stream_step(step_request("neighbour", k)));
    }
    let mut responses = client
        .step_stream(tokio_stream::iter(requests))
        .await
        .unwrap()
        .into_inner();
    let mut answered = 0;
    while let Some(response) = responses.message().await.unwrap() {
        let (k, doomed_item) = (answered / 2 + 1, answered % 2 == 0);
        match response.result.unwrap() {
            step_stream_response::Result::Step(step) => {
                assert!(
                    !doomed_item || k < BOOM,
                    "step {k} of the failed session answered"
                );
                assert_eq!(step.sequence, k);
            }
            step_stream_response::Result::Error(e) => {
                assert!(doomed_item && k >= BOOM, "{e:?}");
                let expected = if k == BOOM {
                    Code::Internal
                } else {
                    Code::FailedPrecondition
                };
                assert_eq!(Code::from(e.code), expected, "{e:?}");
            }
        }
        answered += 1;
    }
    assert_eq!(
        answered,
        2 * (BOOM + 2),
        "one answer per request, the stream not broken"
    );

    let batch_doomed = format!("{FAULT_INJECTION_PANIC}-batch");
    create(&mut client, &batch_doomed, ControllerKind::Backstepping).await;
    let steps = vec![
        step_request("neighbour", BOOM + 3),
        step_request(&batch_doomed, BOOM),
    ];
    let results = client
        .step_batch(proto::StepBatchRequest { steps, view: 0 })
        .await
        .unwrap()
        .into_inner()
        .results;
    assert!(matches!(
        results[0].result,
        Some(step_batch_result::Result::Step(_))
    ));
    match &results[1].result {
        Some(step_batch_result::Result::Error(e)) => assert_eq!(Code::from(e.code), Code::Internal),
        other => panic!("{other:?}"),
    }
    assert_eq!(
        session_info(&mut client, &batch_doomed).await.state(),
        SessionState::Failed
    );
}
