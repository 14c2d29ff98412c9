//! `StepFormation`: a formation's columns step each session as a unary step
//! would, bit for bit; a bad row answers its own error and changes nothing;
//! a malformed message ends the stream naming the column, no session stepped.

use crate::common;

use common::{TestServer, comparable, create, session_info, step_request, violated_fields};
use skyhold_proto as proto;
use skyhold_proto::ControllerKind;
use skyhold_proto::control_service_client::ControlServiceClient;
use skyhold_proto::step_formation_request::Message as In;
use skyhold_proto::step_formation_response::Message as Out;
use skyhold_server::ServerOptions;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Code;
use tonic::transport::Channel;

const KINDS: [ControllerKind; 4] = [
    ControllerKind::Composite,
    ControllerKind::Backstepping,
    ControllerKind::Cascade,
    ControllerKind::Indi,
];

fn le_f64(values: impl IntoIterator<Item = f64>) -> Vec<u8> {
    values.into_iter().flat_map(f64::to_le_bytes).collect()
}

fn le_u64(values: impl IntoIterator<Item = u64>) -> Vec<u8> {
    values.into_iter().flat_map(u64::to_le_bytes).collect()
}

fn f64s(column: &[u8]) -> Vec<f64> {
    column
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn u64s(column: &[u8]) -> Vec<u64> {
    column
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn attitude(a: &Option<proto::Attitude>) -> [f64; 3] {
    let a = a.as_ref().unwrap();
    [a.roll, a.pitch, a.yaw]
}

fn rates(r: &Option<proto::BodyRates>) -> [f64; 3] {
    let r = r.as_ref().unwrap();
    [r.p, r.q, r.r]
}

/// The columns of `steps`, one row each, as a client fills them.
fn columns(steps: &[proto::StepRequest]) -> proto::FormationStep {
    proto::FormationStep {
        sequence: le_u64(steps.iter().map(|s| s.sequence)),
        previous_sequence: Vec::new(),
        dt: le_f64(steps.iter().map(|s| s.dt)),
        attitude: le_f64(steps.iter().flat_map(|s| attitude(&s.attitude))),
        gyro: le_f64(steps.iter().flat_map(|s| rates(&s.gyro))),
        airspeed: le_f64(steps.iter().map(|s| s.airspeed.unwrap())),
        reference: le_f64(steps.iter().flat_map(|s| attitude(&s.reference))),
        reference_rates: Vec::new(),
    }
}

fn open(ids: &[String], estimates: bool) -> proto::StepFormationRequest {
    proto::StepFormationRequest {
        message: Some(In::Open(proto::FormationOpen {
            session_ids: ids.to_vec(),
            estimates,
        })),
    }
}

fn step(columns: proto::FormationStep) -> proto::StepFormationRequest {
    proto::StepFormationRequest {
        message: Some(In::Step(columns)),
    }
}

/// A lockstep formation stream: send one message, read its answer.
struct Lockstep {
    tx: mpsc::Sender<proto::StepFormationRequest>,
    rx: tonic::Streaming<proto::StepFormationResponse>,
}

impl Lockstep {
    async fn open(client: &mut ControlServiceClient<Channel>) -> Self {
        let (tx, requests) = mpsc::channel(4);
        let rx = client
            .step_formation(ReceiverStream::new(requests))
            .await
            .unwrap()
            .into_inner();
        Self { tx, rx }
    }

    async fn send(&mut self, message: proto::StepFormationRequest) -> Result<Out, tonic::Status> {
        self.tx.send(message).await.unwrap();
        match self.rx.message().await {
            Ok(Some(response)) => Ok(response.message.expect("an answer")),
            Ok(None) => panic!("the stream ended without an answer"),
            Err(status) => Err(status),
        }
    }
}

fn answered(out: Out) -> proto::FormationAnswer {
    match out {
        Out::Step(answer) => answer,
        other => panic!("a step answer expected, got {other:?}"),
    }
}

/// Row `i` of a formation answer against a unary answer to the same step.
fn assert_row_is(answer: &proto::FormationAnswer, i: usize, unary: &proto::StepResponse) {
    let cmd = f64s(&answer.command);
    let expected = [
        unary.command.unwrap().aileron,
        unary.command.unwrap().elevator,
        unary.command.unwrap().rudder,
    ];
    for a in 0..3 {
        assert_eq!(
            cmd[3 * i + a].to_bits(),
            expected[a].to_bits(),
            "row {i} command[{a}]"
        );
    }
    let sat = unary.saturated.unwrap();
    assert_eq!(
        answer.saturated[3 * i..3 * i + 3],
        [sat.aileron as u8, sat.elevator as u8, sat.rudder as u8]
    );
    assert_eq!(u64s(&answer.step_index)[i], unary.step_index);
    assert_eq!(answer.fault_observable[i], unary.fault_observable as u8);
    let est = answer.estimates.as_ref().expect("estimates asked for");
    let unary_est = unary.estimates.as_ref().unwrap();
    let pairs: [(&[u8], [f64; 3]); 5] = [
        (&est.attitude, attitude(&unary_est.attitude)),
        (&est.rates, rates(&unary_est.rates)),
        (&est.sensor_fault, attitude(&unary_est.sensor_fault)),
        (&est.tracking_error, attitude(&unary.tracking_error)),
        (
            &est.zeta2,
            rates(&unary_est.auxiliary.as_ref().unwrap().zeta2),
        ),
    ];
    for (column, expected) in pairs {
        let got = f64s(column);
        for a in 0..3 {
            assert_eq!(
                got[3 * i + a].to_bits(),
                expected[a].to_bits(),
                "row {i} estimate"
            );
        }
    }
    let g = unary_est.effectiveness.unwrap();
    assert_eq!(
        f64s(&est.effectiveness)[9 * i + 4],
        g.q.unwrap().elevator.unwrap()
    );
}

#[tokio::test]
async fn a_formation_steps_every_row_as_a_unary_step_would() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    // More rows than one batch thread takes, so the rows are split.
    let n = 70;
    let ids: Vec<String> = (0..n).map(|i| format!("wing-{i}")).collect();
    for (i, id) in ids.iter().enumerate() {
        create(&mut client, id, KINDS[i % 4]).await;
        create(&mut client, &format!("solo-{i}"), KINDS[i % 4]).await;
    }
    // A row whose session is created only after the open.
    let mut formation = ids.clone();
    formation.push("late".into());

    let mut stream = Lockstep::open(&mut client).await;
    let Out::Opened(opened) = stream.send(open(&formation, true)).await.unwrap() else {
        panic!("the open is answered first");
    };
    assert_eq!(u64s(&opened.last_sequence), vec![0; n + 1]);
    assert_eq!(opened.errors.len(), 1);
    assert_eq!(opened.errors[0].row as usize, n);
    assert_eq!(
        opened.errors[0].error.as_ref().unwrap().code,
        Code::NotFound as i32
    );

    for k in 1..=4 {
        let steps: Vec<_> = formation.iter().map(|id| step_request(id, k)).collect();
        let answer = answered(stream.send(step(columns(&steps))).await.unwrap());
        assert_eq!(answer.command.len(), (n + 1) * 24);
        assert!(
            f64s(&answer.command)[3 * n].is_nan(),
            "a row that failed is NaN"
        );
        assert_eq!(answer.errors.len(), 1);
        assert_eq!(answer.errors[0].row as usize, n);
        for i in 0..n {
            let unary = client
                .step(step_request(&format!("solo-{i}"), k))
                .await
                .unwrap()
                .into_inner();
            assert_row_is(&answer, i, &unary);
        }
    }
    create(&mut client, "late", ControllerKind::Composite).await;
    let steps: Vec<_> = formation.iter().map(|id| step_request(id, 5)).collect();
    let answer = answered(stream.send(step(columns(&steps))).await.unwrap());
    assert!(
        answer.errors.is_empty(),
        "the late session steps once it exists"
    );
    assert_eq!(u64s(&answer.step_index)[n], 1);
    server.stop().await;
}

#[tokio::test]
async fn a_bad_row_answers_its_error_and_a_resend_answers_the_rest_from_cache() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let ids: Vec<String> = (0..5).map(|i| format!("f{i}")).collect();
    for id in &ids {
        create(&mut client, id, ControllerKind::Composite).await;
    }
    let mut stream = Lockstep::open(&mut client).await;
    stream.send(open(&ids, false)).await.unwrap();
    let mut steps: Vec<_> = ids.iter().map(|id| step_request(id, 1)).collect();
    steps[3].dt = -0.01;
    let first = answered(stream.send(step(columns(&steps))).await.unwrap());
    assert!(first.estimates.is_none());
    assert_eq!(first.errors.len(), 1);
    let error = &first.errors[0];
    assert_eq!(error.row, 3);
    let error = error.error.as_ref().unwrap();
    assert_eq!(error.code, Code::InvalidArgument as i32);
    assert_eq!(error.field_violations[0].field, "rows[3].dt");
    assert_eq!(session_info(&mut client, "f3").await.last_sequence, 0);

    steps[3].dt = 0.01;
    let resent = answered(stream.send(step(columns(&steps))).await.unwrap());
    assert!(resent.errors.is_empty());
    // The rows that had stepped answer their cached step; row 3 steps now.
    assert_eq!(resent.command[..3 * 24], first.command[..3 * 24]);
    assert_eq!(resent.command[4 * 24..], first.command[4 * 24..]);
    assert_eq!(u64s(&resent.step_index), vec![1; 5]);
    for id in &ids {
        let info = session_info(&mut client, id).await;
        assert_eq!((info.step_count, info.last_sequence), (1, 1), "{id}");
    }
    let unary = comparable(
        client
            .step(step_request("f0", 2))
            .await
            .unwrap()
            .into_inner(),
    );
    assert_eq!(unary.step_index, 2);
    server.stop().await;
}

#[tokio::test]
async fn a_malformed_message_ends_the_stream_naming_the_field_and_steps_nothing() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let ids: Vec<String> = (0..3).map(|i| format!("m{i}")).collect();
    for id in &ids {
        create(&mut client, id, ControllerKind::Backstepping).await;
    }
    let good: Vec<_> = ids.iter().map(|id| step_request(id, 1)).collect();

    let refused = |status: tonic::Status| (status.code(), violated_fields(&status));

    let mut stream = Lockstep::open(&mut client).await;
    let status = stream.send(step(columns(&good))).await.unwrap_err();
    assert_eq!(
        refused(status),
        (Code::InvalidArgument, vec!["open".to_owned()])
    );

    let mut stream = Lockstep::open(&mut client).await;
    let twice = vec![
        ids[0].clone(),
        ids[1].clone(),
        ids[0].clone(),
        "bad id".into(),
    ];
    let status = stream.send(open(&twice, false)).await.unwrap_err();
    assert_eq!(
        refused(status),
        (
            Code::InvalidArgument,
            vec![
                "open.session_ids[2]".to_owned(),
                "open.session_ids[3]".to_owned()
            ]
        )
    );

    let mut stream = Lockstep::open(&mut client).await;
    stream.send(open(&ids, false)).await.unwrap();
    let mut short = columns(&good);
    short.attitude.pop();
    short.gyro.truncate(8);
    let status = stream.send(step(short)).await.unwrap_err();
    assert_eq!(
        refused(status),
        (
            Code::InvalidArgument,
            vec!["step.attitude".to_owned(), "step.gyro".to_owned()]
        )
    );

    let mut stream = Lockstep::open(&mut client).await;
    stream.send(open(&ids, false)).await.unwrap();
    let status = stream.send(open(&ids, false)).await.unwrap_err();
    assert_eq!(
        refused(status),
        (Code::InvalidArgument, vec!["open".to_owned()])
    );

    for id in &ids {
        assert_eq!(session_info(&mut client, id).await.step_count, 0, "{id}");
    }
    server.stop().await;
}

#[tokio::test]
async fn a_formation_whose_answer_cannot_fit_is_refused_at_the_open() {
    let server = TestServer::with_options(ServerOptions {
        max_message_size: 1 << 20,
        ..ServerOptions::default()
    })
    .await;
    let mut client = server.client().await;
    let ids: Vec<String> = (0..4_000).map(|i| format!("s{i}")).collect();
    let mut stream = Lockstep::open(&mut client).await;
    // The answer to 4,000 rows with every estimate could take 2 MB.
    let status = stream.send(open(&ids, true)).await.unwrap_err();
    assert_eq!(status.code(), Code::ResourceExhausted, "{status:?}");
    assert!(
        status.message().contains("--max-message-size"),
        "{status:?}"
    );
    let too_many: Vec<String> = (0..10_001).map(|i| format!("s{i}")).collect();
    let mut stream = Lockstep::open(&mut client).await;
    let status = stream.send(open(&too_many, false)).await.unwrap_err();
    assert_eq!(
        (status.code(), violated_fields(&status)),
        (Code::InvalidArgument, vec!["open.session_ids".to_owned()])
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_sync_commit_every_stepped_row_is_answered_durable() {
    use common::certs::Scratch;
    use common::served::Served;
    let dir = Scratch::new("formation-durable");
    let server = Served::start(&[
        "--state-dir",
        dir.0.to_str().unwrap(),
        "--commit-interval",
        "10s",
        "--sync-commit",
    ]);
    let mut client = server.client().await;
    let mut ids: Vec<String> = (0..3).map(|i| format!("d{i}")).collect();
    for id in &ids {
        create(&mut client, id, ControllerKind::Cascade).await;
    }
    ids.push("ghost".into());
    let mut stream = Lockstep::open(&mut client).await;
    stream.send(open(&ids, false)).await.unwrap();
    for k in 1..=3 {
        let steps: Vec<_> = ids.iter().map(|id| step_request(id, k)).collect();
        let answer = answered(stream.send(step(columns(&steps))).await.unwrap());
        assert_eq!(u64s(&answer.durable_sequence), vec![k, k, k, 0]);
    }
}
