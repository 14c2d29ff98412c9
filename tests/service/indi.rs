//! INDI over gRPC: a session is created, steps and echoes its configuration
//! like any other kind; a vehicle without a gyro is refused at creation
//! (`config.indi.gyro`) and a step without gyro rates at the step (`gyro`),
//! leaving the session as it was.

use crate::common;

use common::{TestServer, comparable, create, create_request, step_request, violated_fields};
use skyhold_proto as proto;
use skyhold_proto::ControllerKind;
use skyhold_proto::controller_config::Kind;
use tonic::Code;

#[tokio::test]
async fn an_indi_session_steps_within_its_surface_limits() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let info = create(&mut client, "indi", ControllerKind::Indi).await;
    assert_eq!(info.kind, ControllerKind::Indi as i32);
    let Some(Kind::Indi(config)) = info.config.and_then(|c| c.kind) else {
        panic!("an INDI session echoes no INDI configuration");
    };
    assert_eq!(config.gyro, Some(true));
    let aileron = config.surfaces.unwrap().aileron.unwrap();
    let mut last = None;
    for k in 1..=50 {
        last = Some(
            client
                .step(step_request("indi", k))
                .await
                .unwrap()
                .into_inner(),
        );
    }
    let command = last.unwrap().command.unwrap();
    assert!(
        command.aileron.abs() > 0.0,
        "a 0.2 rad roll demand moves the aileron"
    );
    assert!(
        (aileron.min.unwrap()..=aileron.max.unwrap()).contains(&command.aileron),
        "{command:?}"
    );
}

#[tokio::test]
async fn a_vehicle_without_a_gyro_is_refused_at_creation_on_gyro() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let request = proto::CreateSessionRequest {
        config: Some(proto::ControllerConfig {
            kind: Some(Kind::Indi(proto::IndiConfig {
                gyro: Some(false),
                ..Default::default()
            })),
        }),
        ..create_request("blind", ControllerKind::Indi)
    };
    let status = client.create_session(request).await.unwrap_err();
    assert_eq!(status.code(), Code::InvalidArgument, "{status:?}");
    assert_eq!(violated_fields(&status), ["config.indi.gyro"], "{status:?}");
    let status = client
        .get_session(proto::GetSessionRequest {
            session_id: "blind".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::NotFound, "a refused session was kept");
}

#[tokio::test]
async fn a_step_without_gyro_rates_is_refused_on_gyro_and_leaves_the_session_as_it_was() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    create(&mut client, "indi", ControllerKind::Indi).await;
    create(&mut client, "twin", ControllerKind::Indi).await;
    for k in 1..=5 {
        client.step(step_request("indi", k)).await.unwrap();
        client.step(step_request("twin", k)).await.unwrap();
    }
    let mut blind = step_request("indi", 6);
    blind.gyro = None;
    let status = client.step(blind).await.unwrap_err();
    assert_eq!(status.code(), Code::InvalidArgument, "{status:?}");
    assert_eq!(violated_fields(&status), ["gyro"], "{status:?}");
    let mut a = comparable(
        client
            .step(step_request("indi", 6))
            .await
            .unwrap()
            .into_inner(),
    );
    let b = comparable(
        client
            .step(step_request("twin", 6))
            .await
            .unwrap()
            .into_inner(),
    );
    a.session_id = b.session_id.clone();
    assert_eq!(a, b);
}
