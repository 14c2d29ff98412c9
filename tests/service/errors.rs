//! Every error row of the contract, with its status code and field, and the
//! guarantee that a rejected request leaves the session exactly as it was.

use crate::common;

use common::{
    TestServer, comparable, create, create_request, session_info, step_request, stream_step,
    violated_fields,
};
use skyhold_proto as proto;
use skyhold_proto::controller_config::Kind;
use skyhold_proto::{ControllerKind, step_stream_response};
use skyhold_server::ServerOptions;
use tonic::Code;
use tonic_types::StatusExt;

/// Each invalid step request with the one field it must be rejected on.
fn invalid_steps(id: &str, k: u64) -> Vec<(proto::StepRequest, &'static str)> {
    let base = || step_request(id, k);
    let with = |f: &dyn Fn(&mut proto::StepRequest)| {
        let mut r = base();
        f(&mut r);
        r
    };
    vec![
        (
            with(&|r| r.attitude.as_mut().unwrap().roll = f64::NAN),
            "attitude.roll",
        ),
        (
            with(&|r| r.attitude.as_mut().unwrap().yaw = f64::INFINITY),
            "attitude.yaw",
        ),
        (
            with(&|r| r.gyro.as_mut().unwrap().q = f64::NEG_INFINITY),
            "gyro.q",
        ),
        (
            with(&|r| r.reference.as_mut().unwrap().pitch = f64::NAN),
            "reference.pitch",
        ),
        (
            with(&|r| {
                r.reference_rates = Some(proto::Attitude {
                    roll: 0.0,
                    pitch: f64::INFINITY,
                    yaw: 0.0,
                })
            }),
            "reference_rates.pitch",
        ),
        (with(&|r| r.airspeed = Some(f64::NAN)), "airspeed"),
        (with(&|r| r.airspeed = Some(-3.0)), "airspeed"),
        (with(&|r| r.dt = 0.0), "dt"),
        (with(&|r| r.dt = -0.01), "dt"),
        (with(&|r| r.dt = 10.0), "dt"),
        (with(&|r| r.dt = f64::NAN), "dt"),
        (with(&|r| r.attitude = None), "attitude"),
        (with(&|r| r.reference = None), "reference"),
        (with(&|r| r.sequence = 0), "sequence"),
    ]
}

#[tokio::test]
async fn every_invalid_step_value_is_named_and_leaves_the_session_bit_for_bit() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    for kind in [
        ControllerKind::Composite,
        ControllerKind::Backstepping,
        ControllerKind::Cascade,
        ControllerKind::Indi,
    ] {
        let (id, twin) = (format!("victim-{kind:?}"), format!("twin-{kind:?}"));
        create(&mut client, &id, kind).await;
        create(&mut client, &twin, kind).await;
        for k in 1..=10 {
            client.step(step_request(&id, k)).await.unwrap();
            client.step(step_request(&twin, k)).await.unwrap();
        }
        for (request, field) in invalid_steps(&id, 11) {
            let status = client.step(request.clone()).await.expect_err(field);
            assert_eq!(status.code(), Code::InvalidArgument, "{field}: {status:?}");
            assert_eq!(violated_fields(&status), [field], "{status:?}");
            // The same request in a stream gets the same error and the stream goes on.
            let mut responses = client
                .step_stream(tokio_stream::iter([stream_step(request)]))
                .await
                .unwrap()
                .into_inner();
            match responses.message().await.unwrap().unwrap().result.unwrap() {
                step_stream_response::Result::Error(e) => {
                    assert_eq!(Code::from(e.code), Code::InvalidArgument);
                    assert_eq!(
                        e.field_violations
                            .iter()
                            .map(|v| v.field.as_str())
                            .collect::<Vec<_>>(),
                        [field]
                    );
                }
                other => panic!("error expected for {field}, got {other:?}"),
            }
        }
        // A sequence that goes backwards.
        let status = client.step(step_request(&id, 9)).await.unwrap_err();
        assert_eq!(status.code(), Code::FailedPrecondition);
        let precondition = status
            .get_error_details()
            .precondition_failure()
            .cloned()
            .expect("precondition details");
        assert_eq!(precondition.violations[0].subject, "sequence");

        let info = session_info(&mut client, &id).await;
        assert_eq!((info.step_count, info.last_sequence), (10, 10));
        for k in 11..=30 {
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
            a.session_id = b.session_id.clone();
            assert_eq!(a, b, "{kind:?} step {k}");
        }
    }
    server.stop().await;
}

fn composite(config: proto::CompositeConfig) -> Option<proto::ControllerConfig> {
    Some(proto::ControllerConfig {
        kind: Some(Kind::Composite(config)),
    })
}

fn axes(roll: Option<f64>) -> Option<proto::Axes> {
    Some(proto::Axes {
        roll,
        ..Default::default()
    })
}

#[tokio::test]
async fn every_invalid_configuration_is_named() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let tracking = |t: proto::TrackingConfig| {
        composite(proto::CompositeConfig {
            tracking: Some(t),
            ..Default::default()
        })
    };
    let cases: Vec<(proto::CreateSessionRequest, Vec<&str>)> = vec![
        (
            proto::CreateSessionRequest {
                config: tracking(proto::TrackingConfig {
                    ke1: axes(Some(0.0)),
                    ..Default::default()
                }),
                ..create_request("c1", ControllerKind::Composite)
            },
            vec!["config.composite.tracking.ke1.roll"],
        ),
        (
            proto::CreateSessionRequest {
                config: tracking(proto::TrackingConfig {
                    ke1: axes(Some(-2.0)),
                    ke2: Some(proto::Axes {
                        yaw: Some(f64::NAN),
                        ..Default::default()
                    }),
                    ..Default::default()
                }),
                ..create_request("c2", ControllerKind::Composite)
            },
            vec![
                "config.composite.tracking.ke1.roll",
                "config.composite.tracking.ke2.yaw",
            ],
        ),
        (
            proto::CreateSessionRequest {
                config: composite(proto::CompositeConfig {
                    surfaces: Some(proto::SurfaceLimits {
                        aileron: Some(proto::Range {
                            min: Some(0.4),
                            max: Some(-0.4),
                        }),
                        ..Default::default()
                    }),
                    ..Default::default()
                }),
                ..create_request("c3", ControllerKind::Composite)
            },
            vec!["config.composite.surfaces.aileron.max"],
        ),
        (
            proto::CreateSessionRequest {
                config: composite(proto::CompositeConfig {
                    max_dt: Some(f64::INFINITY),
                    ..Default::default()
                }),
                ..create_request("c4", ControllerKind::Composite)
            },
            vec!["config.composite.max_dt"],
        ),
        (
            proto::CreateSessionRequest {
                config: Some(proto::ControllerConfig {
                    kind: Some(Kind::Cascade(proto::CascadeConfig {
                        roll: Some(proto::RateLoopAxis {
                            p: Some(-0.1),
                            ..Default::default()
                        }),
                        ..Default::default()
                    })),
                }),
                ..create_request("c5", ControllerKind::Cascade)
            },
            vec!["config.cascade.roll.p"],
        ),
        (
            proto::CreateSessionRequest {
                config: Some(proto::ControllerConfig {
                    kind: Some(Kind::Backstepping(proto::BacksteppingConfig::default())),
                }),
                ..create_request("c6", ControllerKind::Composite)
            },
            vec!["config.backstepping"],
        ),
        (
            proto::CreateSessionRequest {
                preset: "fastest".into(),
                ..create_request("c7", ControllerKind::Composite)
            },
            vec!["preset"],
        ),
        (
            proto::CreateSessionRequest {
                preset: "paper".into(),
                ..create_request("c8", ControllerKind::Cascade)
            },
            vec!["preset"],
        ),
        (
            create_request("c9", ControllerKind::Unspecified),
            vec!["kind"],
        ),
        (
            create_request("has space", ControllerKind::Composite),
            vec!["session_id"],
        ),
        (
            create_request(&"x".repeat(129), ControllerKind::Composite),
            vec!["session_id"],
        ),
    ];
    for (request, fields) in cases {
        let status = client
            .create_session(request)
            .await
            .expect_err("invalid request");
        assert_eq!(status.code(), Code::InvalidArgument, "{status:?}");
        assert_eq!(violated_fields(&status), fields, "{status:?}");
    }
    let list = client
        .list_sessions(proto::ListSessionsRequest::default())
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        list.total_sessions, 0,
        "no rejected request created a session"
    );
    let status = client
        .list_sessions(proto::ListSessionsRequest {
            page_size: 1,
            page_token: "not a token!".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(violated_fields(&status), ["page_token"]);
    server.stop().await;
}

#[tokio::test]
async fn unknown_session_is_not_found_on_every_rpc() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let id = || "nobody".to_owned();
    let codes = [
        client
            .get_session(proto::GetSessionRequest { session_id: id() })
            .await
            .unwrap_err()
            .code(),
        client
            .reset_session(proto::ResetSessionRequest { session_id: id() })
            .await
            .unwrap_err()
            .code(),
        client
            .delete_session(proto::DeleteSessionRequest { session_id: id() })
            .await
            .unwrap_err()
            .code(),
        client
            .step(step_request("nobody", 1))
            .await
            .unwrap_err()
            .code(),
    ];
    assert_eq!(codes, [Code::NotFound; 4]);
    let status = client
        .get_session(proto::GetSessionRequest { session_id: id() })
        .await
        .unwrap_err();
    assert_eq!(
        status
            .get_error_details()
            .resource_info()
            .unwrap()
            .resource_name,
        "nobody"
    );
    server.stop().await;
}

#[tokio::test]
async fn an_empty_session_id_is_invalid_on_every_rpc() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let statuses = [
        client
            .get_session(proto::GetSessionRequest::default())
            .await
            .unwrap_err(),
        client
            .reset_session(proto::ResetSessionRequest::default())
            .await
            .unwrap_err(),
        client
            .delete_session(proto::DeleteSessionRequest::default())
            .await
            .unwrap_err(),
        client.step(step_request("", 1)).await.unwrap_err(),
    ];
    for status in &statuses {
        assert_eq!(status.code(), Code::InvalidArgument, "{status:?}");
        assert_eq!(violated_fields(status), ["session_id"], "{status:?}");
    }
    server.stop().await;
}

#[tokio::test]
async fn a_batch_past_the_limit_is_invalid_on_steps() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    create(&mut client, "b", ControllerKind::Composite).await;
    let steps = (1..=skyhold_server::session::MAX_BATCH_STEPS as u64 + 1)
        .map(|k| step_request("b", k))
        .collect();
    let status = client
        .step_batch(proto::StepBatchRequest {
            steps,
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::InvalidArgument);
    assert_eq!(violated_fields(&status), ["steps"]);
    // Nothing was stepped.
    let info = session_info(&mut client, "b").await;
    assert_eq!(info.step_count, 0);
    server.stop().await;
}

#[tokio::test]
async fn duplicate_id_is_already_exists_and_keeps_the_first_session() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    create(&mut client, "dup", ControllerKind::Composite).await;
    client.step(step_request("dup", 1)).await.unwrap();
    let status = client
        .create_session(create_request("dup", ControllerKind::Cascade))
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::AlreadyExists);
    let info = session_info(&mut client, "dup").await;
    assert_eq!(
        (info.kind, info.step_count),
        (ControllerKind::Composite as i32, 1)
    );
    server.stop().await;
}

#[tokio::test]
async fn the_session_limit_is_resource_exhausted_until_one_is_deleted() {
    let server = TestServer::with_options(ServerOptions {
        max_sessions: 3,
        ..ServerOptions::default()
    })
    .await;
    let mut client = server.client().await;
    for i in 0..3 {
        create(&mut client, &format!("l{i}"), ControllerKind::Backstepping).await;
    }
    let status = client
        .create_session(create_request("l3", ControllerKind::Backstepping))
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::ResourceExhausted);
    let status = client
        .create_session(create_request("", ControllerKind::Backstepping))
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::ResourceExhausted);
    client
        .delete_session(proto::DeleteSessionRequest {
            session_id: "l0".into(),
        })
        .await
        .unwrap();
    create(&mut client, "l3", ControllerKind::Backstepping).await;
    server.stop().await;
}

#[tokio::test]
async fn a_step_with_several_mistakes_names_them_all() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    create(&mut client, "several", ControllerKind::Composite).await;
    let mut zero = step_request("several", 0);
    zero.dt = -1.0;
    zero.gyro.as_mut().unwrap().q = f64::NAN;
    let mut missing = step_request("several", 1);
    missing.attitude = None;
    missing.dt = -1e300;
    for (request, fields) in [
        (zero, vec!["sequence", "dt", "gyro.q"]),
        (missing, vec!["attitude", "dt"]),
    ] {
        let status = client.step(request).await.unwrap_err();
        assert_eq!(status.code(), Code::InvalidArgument, "{status:?}");
        assert_eq!(violated_fields(&status), fields, "{status:?}");
        assert!(status.message().len() < 300, "{}", status.message());
    }
    assert_eq!(session_info(&mut client, "several").await.last_sequence, 0);
}
