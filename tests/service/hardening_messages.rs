//! Hostile messages: undecodable or oversized requests inside streams, an
//! oversized unary request, and a batch whose answer would exceed the size
//! limit. Each against a real server on 127.0.0.1:0, through a client that
//! sends raw bytes.

use crate::common;

use common::{TestServer, create, logs, raw, session_info, step_request, stream_step};
use prost::Message;
use skyhold_proto as proto;
use skyhold_proto::ControllerKind;
use skyhold_server::ServerOptions;
use tonic::Code;

const STEP_STREAM: &str = "/skyhold.v1.ControlService/StepStream";
const STEP_BATCH_STREAM: &str = "/skyhold.v1.ControlService/StepBatchStream";
const STEP: &str = "/skyhold.v1.ControlService/Step";

/// A message no proto decoder accepts: field 1 as a length-delimited value
/// that claims more bytes than follow.
const UNDECODABLE: &[u8] = &[0x0a, 0x7f, 0x01, 0x02];

fn small_server() -> ServerOptions {
    ServerOptions {
        max_message_size: 4096,
        ..ServerOptions::default()
    }
}

#[tokio::test]
async fn an_undecodable_message_in_a_step_stream_ends_it_invalid_argument_after_answering_the_earlier_ones()
 {
    let logs = logs::capture();
    let server = TestServer::start().await;
    let mut client = server.client().await;
    create(&mut client, "undecodable", ControllerKind::Composite).await;
    let good = |k| stream_step(step_request("undecodable", k)).encode_to_vec();
    let (answers, end) = raw::stream::<proto::StepStreamResponse>(
        server.channel().await,
        STEP_STREAM,
        vec![good(1), good(2), UNDECODABLE.to_vec(), good(3)],
    )
    .await;
    assert_eq!(answers.len(), 2, "{answers:?}");
    let status = end.expect_err("the stream ends with an error");
    assert_eq!(status.code(), Code::InvalidArgument, "{status:?}");
    assert!(status.message().contains("request 3"), "{status:?}");
    // The third step was never taken, and the first two were.
    assert_eq!(session_info(&mut client, "undecodable").await.step_count, 2);
    let warned = logs.lines_with(&["WARN", "StepStream", "peer=127.0.0.1:", "request 3"]);
    assert!(
        !warned.is_empty(),
        "no warning naming the peer and the stream:\n{}",
        logs.text()
    );
}

#[tokio::test]
async fn an_oversized_message_in_a_stream_ends_it_resource_exhausted_after_answering_the_earlier_ones()
 {
    let logs = logs::capture();
    let server = TestServer::with_options(small_server()).await;
    let mut client = server.client().await;
    create(&mut client, "oversized", ControllerKind::Cascade).await;
    let mut huge = step_request("oversized", 2);
    huge.session_id = "x".repeat(5000);
    let (answers, end) = raw::stream::<proto::StepStreamResponse>(
        server.channel().await,
        STEP_STREAM,
        vec![
            stream_step(step_request("oversized", 1)).encode_to_vec(),
            stream_step(huge).encode_to_vec(),
            stream_step(step_request("oversized", 3)).encode_to_vec(),
        ],
    )
    .await;
    assert_eq!(answers.len(), 1);
    let status = end.expect_err("the stream ends with an error");
    assert_eq!(status.code(), Code::ResourceExhausted, "{status:?}");
    assert!(
        status.message().contains("--max-message-size"),
        "{status:?}"
    );
    assert_eq!(session_info(&mut client, "oversized").await.step_count, 1);
    assert!(
        !logs
            .lines_with(&["WARN", "StepStream", "peer=127.0.0.1:", "request 2"])
            .is_empty(),
        "{}",
        logs.text()
    );

    // The same on a batch stream.
    let batch = |k| proto::StepBatchStreamRequest {
        batch: Some(proto::StepBatchRequest {
            steps: vec![step_request("oversized", k)],
            view: 0,
        }),
    };
    let (answers, end) = raw::stream::<proto::StepBatchStreamResponse>(
        server.channel().await,
        STEP_BATCH_STREAM,
        vec![
            batch(10).encode_to_vec(),
            UNDECODABLE.to_vec(),
            batch(11).encode_to_vec(),
        ],
    )
    .await;
    assert_eq!(answers.len(), 1);
    assert_eq!(end.unwrap_err().code(), Code::InvalidArgument);
    let (answers, end) = raw::stream::<proto::StepBatchStreamResponse>(
        server.channel().await,
        STEP_BATCH_STREAM,
        vec![batch(12).encode_to_vec(), vec![0; 5000]],
    )
    .await;
    assert_eq!(answers.len(), 1);
    assert_eq!(end.unwrap_err().code(), Code::ResourceExhausted);
    assert_eq!(session_info(&mut client, "oversized").await.step_count, 3);
    assert!(
        !logs
            .lines_with(&["WARN", "StepBatchStream", "peer=127.0.0.1:"])
            .is_empty()
    );
}

#[tokio::test]
async fn a_unary_request_over_the_size_limit_is_resource_exhausted() {
    let server = TestServer::with_options(small_server()).await;
    let mut huge = step_request("any", 1);
    huge.session_id = "y".repeat(5000);
    let status =
        raw::unary::<proto::StepResponse>(server.channel().await, STEP, huge.encode_to_vec())
            .await
            .unwrap_err();
    assert_eq!(status.code(), Code::ResourceExhausted, "{status:?}");
    assert!(
        status.message().contains("--max-message-size"),
        "{status:?}"
    );
    // And an undecodable one is the caller's error, not the server's.
    let status =
        raw::unary::<proto::StepResponse>(server.channel().await, STEP, UNDECODABLE.to_vec())
            .await
            .unwrap_err();
    assert_eq!(status.code(), Code::InvalidArgument, "{status:?}");
    assert!(status.message().contains("StepRequest"), "{status:?}");
}

/// A batch that fits the limit as a request but whose full answer could not.
fn batch_of(ids: &[String], k: u64, view: proto::ResponseView) -> proto::StepBatchRequest {
    proto::StepBatchRequest {
        steps: ids.iter().map(|id| step_request(id, k)).collect(),
        view: view as i32,
    }
}

#[tokio::test]
async fn a_batch_whose_answer_could_exceed_the_limit_is_refused_before_any_session_is_stepped() {
    let limit = 64 * 1024;
    let server = TestServer::with_options(ServerOptions {
        max_message_size: limit,
        ..ServerOptions::default()
    })
    .await;
    let mut client = server.client().await;
    let ids: Vec<String> = (0..250).map(|i| format!("swarm-{i:03}")).collect();
    for id in &ids {
        create(&mut client, id, ControllerKind::Composite).await;
    }
    let full = batch_of(&ids, 1, proto::ResponseView::Full);
    assert!(full.encoded_len() < limit, "the request itself fits");
    let status = client.step_batch(full.clone()).await.unwrap_err();
    assert_eq!(status.code(), Code::ResourceExhausted, "{status:?}");
    assert!(
        status.message().contains("--max-message-size"),
        "{status:?}"
    );
    for id in &ids {
        assert_eq!(session_info(&mut client, id).await.step_count, 0, "{id}");
    }
    // The same steps in the commands view fit, and are answered whole.
    let commands = client
        .step_batch(batch_of(&ids, 1, proto::ResponseView::Commands))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(commands.results.len(), ids.len());
    assert!(commands.encoded_len() <= limit);
    // On a batch stream the stream ends with the same status, nothing stepped.
    let mut stream = client
        .step_batch_stream(tokio_stream::iter([proto::StepBatchStreamRequest {
            batch: Some(batch_of(&ids, 2, proto::ResponseView::Full)),
        }]))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        stream.message().await.unwrap_err().code(),
        Code::ResourceExhausted
    );
    for id in &ids {
        assert_eq!(session_info(&mut client, id).await.step_count, 1, "{id}");
    }
}

#[tokio::test]
async fn a_batch_answer_near_the_limit_keeps_every_step_and_shortens_only_errors() {
    // 100 steps whose bound (about 44 KB) fits 48 KiB, half of them errors heavy with
    // field violations: every step taken is answered.
    let limit = 48 * 1024;
    let server = TestServer::with_options(ServerOptions {
        max_message_size: limit,
        ..ServerOptions::default()
    })
    .await;
    let mut client = server.client().await;
    let ids: Vec<String> = (0..100).map(|i| format!("near-{i:03}")).collect();
    for id in &ids {
        create(&mut client, id, ControllerKind::Composite).await;
    }
    let mut batch = batch_of(&ids, 1, proto::ResponseView::Full);
    for step in batch.steps.iter_mut().step_by(2) {
        step.dt = f64::NAN;
        step.airspeed = Some(f64::NAN);
        step.attitude = Some(proto::Attitude {
            roll: f64::NAN,
            pitch: f64::INFINITY,
            yaw: f64::NAN,
        });
        step.reference = Some(proto::Attitude {
            roll: f64::NAN,
            pitch: f64::NAN,
            yaw: f64::NAN,
        });
        step.gyro = Some(proto::BodyRates {
            p: f64::NAN,
            q: f64::NAN,
            r: f64::NAN,
        });
    }
    let answer = client.step_batch(batch).await.unwrap().into_inner();
    assert!(answer.encoded_len() <= limit);
    let shortened = answer.results.iter().any(|r| {
        matches!(&r.result, Some(proto::step_batch_result::Result::Error(e)) if e.message.contains("shortened to fit"))
    });
    assert!(shortened, "the errors in full would not have fitted");
    for (i, result) in answer.results.iter().enumerate() {
        match &result.result {
            Some(proto::step_batch_result::Result::Step(step)) => assert_eq!(i % 2, 1, "{step:?}"),
            Some(proto::step_batch_result::Result::Error(e)) => {
                assert_eq!(i % 2, 0);
                assert_eq!(Code::from(e.code), Code::InvalidArgument);
            }
            None => panic!("item {i} unanswered"),
        }
    }
    for (i, id) in ids.iter().enumerate() {
        assert_eq!(
            session_info(&mut client, id).await.step_count,
            (i % 2) as u64
        );
    }
}

#[tokio::test]
async fn a_session_id_as_long_as_a_message_is_refused_and_logged_cut() {
    let logs = logs::capture();
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let id = format!("very-long-id-{}", "q".repeat(200_000));
    let refused = client
        .get_session(proto::GetSessionRequest {
            session_id: id.clone(),
        })
        .await
        .expect_err("not a valid id");
    assert_eq!(refused.code(), Code::InvalidArgument, "{refused:?}");
    let created = client
        .create_session(proto::CreateSessionRequest {
            session_id: id,
            kind: ControllerKind::Cascade as i32,
            ..Default::default()
        })
        .await
        .expect_err("not a valid id");
    assert_eq!(created.code(), Code::InvalidArgument, "{created:?}");
    let lines = logs.lines_with(&["very-long-id-"]);
    assert!(lines.len() >= 2, "both calls are logged: {lines:?}");
    for line in &lines {
        assert!(line.len() < 1000, "a log line of {} bytes", line.len());
        assert!(line.contains("(200013 bytes)"), "{line}");
    }
}
