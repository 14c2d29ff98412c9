//! Hostile values in well-formed requests: malformed and huge session ids,
//! made-up page tokens, a step that would make the state non-finite, and a
//! retry of the last sequence with a missing field. Against a real server.

use crate::common;

use common::{
    TestServer, comparable, create, create_request, session_info, step_request, stream_step,
    violated_fields,
};
use skyhold_proto as proto;
use skyhold_proto::{ControllerKind, step_batch_result, step_stream_response};
use tonic::Code;
use tonic_types::StatusExt;

/// Ids no RPC accepts: a path, over 128 characters, spaces, not ASCII.
fn malformed_ids() -> Vec<String> {
    vec![
        "a/b".into(),
        "x".repeat(129),
        "two words".into(),
        " leading".into(),
        "drone\n7".into(),
        "é".into(),
    ]
}

fn assert_invalid_session_id(status: &tonic::Status, context: &str) {
    assert_eq!(
        status.code(),
        Code::InvalidArgument,
        "{context}: {status:?}"
    );
    assert_eq!(
        violated_fields(status),
        ["session_id"],
        "{context}: {status:?}"
    );
}

#[tokio::test]
async fn a_malformed_session_id_is_invalid_argument_on_session_id_on_every_rpc() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    for id in malformed_ids() {
        let get = client
            .get_session(proto::GetSessionRequest {
                session_id: id.clone(),
            })
            .await
            .unwrap_err();
        assert_invalid_session_id(&get, "GetSession");
        let reset = client
            .reset_session(proto::ResetSessionRequest {
                session_id: id.clone(),
            })
            .await
            .unwrap_err();
        assert_invalid_session_id(&reset, "ResetSession");
        let delete = client
            .delete_session(proto::DeleteSessionRequest {
                session_id: id.clone(),
            })
            .await
            .unwrap_err();
        assert_invalid_session_id(&delete, "DeleteSession");
        let step = client.step(step_request(&id, 1)).await.unwrap_err();
        assert_invalid_session_id(&step, "Step");
        let create = client
            .create_session(create_request(&id, ControllerKind::Cascade))
            .await
            .unwrap_err();
        assert_invalid_session_id(&create, "CreateSession");
        let mut stream = client
            .step_stream(tokio_stream::iter([stream_step(step_request(&id, 1))]))
            .await
            .unwrap()
            .into_inner();
        match stream.message().await.unwrap().unwrap().result.unwrap() {
            step_stream_response::Result::Error(e) => {
                assert_eq!(Code::from(e.code), Code::InvalidArgument);
                assert_eq!(e.field_violations[0].field, "session_id");
            }
            other => panic!("{other:?}"),
        }
        let batch = client
            .step_batch(proto::StepBatchRequest {
                steps: vec![step_request(&id, 1)],
                view: 0,
            })
            .await
            .unwrap()
            .into_inner();
        match batch.results[0].result.as_ref().unwrap() {
            step_batch_result::Result::Error(e) => {
                assert_eq!(Code::from(e.code), Code::InvalidArgument);
                assert_eq!(e.field_violations[0].field, "steps[0].session_id");
            }
            other => panic!("{other:?}"),
        }
    }
}

#[tokio::test]
async fn a_megabyte_session_id_or_preset_is_answered_with_a_status_that_fits() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let huge = "z".repeat(1 << 20);
    for status in [
        client
            .get_session(proto::GetSessionRequest {
                session_id: huge.clone(),
            })
            .await
            .unwrap_err(),
        client.step(step_request(&huge, 1)).await.unwrap_err(),
        client
            .create_session(create_request(&huge, ControllerKind::Composite))
            .await
            .unwrap_err(),
    ] {
        assert_invalid_session_id(&status, "1 MB id");
        assert!(status.message().len() < 300, "{}", status.message());
    }
    let status = client
        .create_session(proto::CreateSessionRequest {
            preset: huge.clone(),
            ..create_request("fits", ControllerKind::Composite)
        })
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::InvalidArgument);
    assert_eq!(violated_fields(&status), ["preset"]);
    assert!(status.message().len() < 400, "{}", status.message());
    assert!(
        status.message().contains("bytes)"),
        "the cut says how long the value was"
    );
    // A NotFound for a well-formed id echoes the id (at most 128 characters).
    let id = "n".repeat(128);
    let status = client
        .get_session(proto::GetSessionRequest {
            session_id: id.clone(),
        })
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::NotFound);
    assert!(status.message().len() < 200);
}

#[tokio::test]
async fn a_made_up_page_token_is_invalid_argument_on_page_token() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    for i in 0..5 {
        create(&mut client, &format!("page-{i}"), ControllerKind::Cascade).await;
    }
    let first = client
        .list_sessions(proto::ListSessionsRequest {
            page_size: 2,
            page_token: String::new(),
        })
        .await
        .unwrap()
        .into_inner();
    assert!(!first.next_page_token.is_empty());
    assert!(
        !first.next_page_token.contains("page-1"),
        "the token is opaque"
    );
    let second = client
        .list_sessions(proto::ListSessionsRequest {
            page_size: 2,
            page_token: first.next_page_token.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(second.sessions[0].session_id, "page-2");
    let mut tampered = first.next_page_token.clone().into_bytes();
    tampered[0] = if tampered[0] == b'7' { b'6' } else { b'7' };
    for token in [
        "page-1".to_owned(),
        "made-up".to_owned(),
        String::from_utf8(tampered).unwrap(),
        format!("{}00", first.next_page_token),
        "x".repeat(1 << 16),
    ] {
        let status = client
            .list_sessions(proto::ListSessionsRequest {
                page_size: 2,
                page_token: token.clone(),
            })
            .await
            .unwrap_err();
        assert_eq!(status.code(), Code::InvalidArgument, "{token:.40}");
        assert_eq!(violated_fields(&status), ["page_token"]);
    }
    // A token of another server is made up as far as this one knows.
    let other = TestServer::start().await;
    let mut other_client = other.client().await;
    let status = other_client
        .list_sessions(proto::ListSessionsRequest {
            page_size: 2,
            page_token: first.next_page_token,
        })
        .await
        .unwrap_err();
    assert_eq!(violated_fields(&status), ["page_token"]);
}

/// Steps that are valid but drive the state to non-finite values.
fn explosive(id: &str, k: u64) -> proto::StepRequest {
    let mut step = step_request(id, k);
    step.attitude = Some(proto::Attitude {
        roll: f64::MAX,
        pitch: -f64::MAX,
        yaw: f64::MAX,
    });
    step.gyro = Some(proto::BodyRates {
        p: f64::MAX,
        q: -f64::MAX,
        r: f64::MAX,
    });
    step.reference = Some(proto::Attitude {
        roll: -f64::MAX,
        pitch: f64::MAX,
        yaw: -f64::MAX,
    });
    step
}

#[tokio::test]
async fn a_step_whose_state_would_turn_non_finite_is_a_state_precondition_and_changes_nothing() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    for kind in [
        ControllerKind::Composite,
        ControllerKind::Backstepping,
        ControllerKind::Cascade,
    ] {
        let (id, twin) = (format!("blowup-{kind:?}"), format!("calm-{kind:?}"));
        create(&mut client, &id, kind).await;
        create(&mut client, &twin, kind).await;
        for k in 1..=5 {
            client.step(step_request(&id, k)).await.unwrap();
            client.step(step_request(&twin, k)).await.unwrap();
        }
        let status = client.step(explosive(&id, 6)).await.unwrap_err();
        assert_eq!(
            status.code(),
            Code::FailedPrecondition,
            "{kind:?}: {status:?}"
        );
        let failure = status
            .get_error_details()
            .precondition_failure()
            .cloned()
            .unwrap();
        assert_eq!(failure.violations[0].r#type, "STATE", "{kind:?}");
        assert_eq!(failure.violations[0].subject, "state");
        let info = session_info(&mut client, &id).await;
        assert_eq!((info.step_count, info.last_sequence), (5, 5));
        for k in 6..=10 {
            let mut a = comparable(
                client
                    .step(step_request(&id, k))
                    .await
                    .unwrap()
                    .into_inner(),
            );
            let b = comparable(
                client
                    .step(step_request(&twin, k))
                    .await
                    .unwrap()
                    .into_inner(),
            );
            a.session_id.clone_from(&b.session_id);
            assert_eq!(a, b, "{kind:?} step {k} after the refused one");
        }
    }
}

#[tokio::test]
async fn the_last_sequence_resent_with_a_missing_attitude_gets_the_cached_response() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    create(&mut client, "retry", ControllerKind::Composite).await;
    let first = client
        .step(step_request("retry", 1))
        .await
        .unwrap()
        .into_inner();
    let mut unreadable = step_request("retry", 1);
    unreadable.attitude = None;
    unreadable.reference = None;
    unreadable.dt = f64::NAN;
    let again = client.step(unreadable.clone()).await.unwrap().into_inner();
    assert_eq!(again, first, "byte for byte, compute time included");
    let mut stream = client
        .step_stream(tokio_stream::iter([stream_step(unreadable.clone())]))
        .await
        .unwrap()
        .into_inner();
    match stream.message().await.unwrap().unwrap().result.unwrap() {
        step_stream_response::Result::Step(step) => assert_eq!(step, first),
        other => panic!("{other:?}"),
    }
    let batch = client
        .step_batch(proto::StepBatchRequest {
            steps: vec![unreadable],
            view: 0,
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        batch.results[0].result,
        Some(step_batch_result::Result::Step(first))
    );
    assert_eq!(session_info(&mut client, "retry").await.step_count, 1);
    // The next sequence is looked at as usual.
    let mut next = step_request("retry", 2);
    next.attitude = None;
    let status = client.step(next).await.unwrap_err();
    assert_eq!(violated_fields(&status), ["attitude"]);
}
