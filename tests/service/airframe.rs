//! CreateSession with the vehicle's model, through a real server: the
//! preset takes the airframe's surface limits, trim airspeed and nominal G
//! and derives its gains for them; overrides still win; a bad airframe or
//! bandwidth is INVALID_ARGUMENT naming its field; the coordinated yaw mode
//! answers the reference it tracked.

use crate::common;

use common::{TestServer, violated_fields};
use skyhold_control::AirframeModel;
use skyhold_proto as proto;
use skyhold_server::service::convert::ToProto;
use skyhold_sim::{Airframe, AirframeFile};

fn airframe(name: &str) -> AirframeModel {
    Airframe::from_file(format!(
        "{}/airframes/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn message(a: &AirframeModel) -> proto::AirframeModel {
    a.to_proto()
}

fn request(
    id: &str,
    airframe: Option<proto::AirframeModel>,
    config: Option<proto::CompositeConfig>,
) -> proto::CreateSessionRequest {
    proto::CreateSessionRequest {
        session_id: id.into(),
        kind: proto::ControllerKind::Composite as i32,
        preset: String::new(),
        config: config.map(|c| proto::ControllerConfig {
            kind: Some(proto::controller_config::Kind::Composite(c)),
        }),
        airframe,
    }
}

fn composite(info: &proto::SessionInfo) -> proto::CompositeConfig {
    match info.config.as_ref().and_then(|c| c.kind) {
        Some(proto::controller_config::Kind::Composite(c)) => c,
        other => panic!("not a composite config: {other:?}"),
    }
}

#[tokio::test]
async fn the_airframe_is_the_controllers_model() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let zagi = airframe("zagi_winglets");
    let info = client
        .create_session(request("zagi", Some(message(&zagi)), None))
        .await
        .unwrap()
        .into_inner()
        .session
        .unwrap();
    let c = composite(&info);
    let g = zagi.nominal_effectiveness();
    let nominal = c.effectiveness.unwrap().nominal.unwrap();
    assert_eq!(nominal.q.unwrap().elevator, Some(g.q.elevator));
    assert_eq!(nominal.p.unwrap().rudder, Some(g.p.rudder));
    let rudder = c.surfaces.unwrap().rudder.unwrap();
    assert_eq!(rudder.max, Some(zagi.surfaces.rudder.max));
    // The gains were derived for it: its strong pitch carries a faster loop
    // than the Aerosonde preset's.
    let preset = client
        .create_session(request("aerosonde", None, None))
        .await
        .unwrap()
        .into_inner()
        .session
        .unwrap();
    let pitch = |c: &proto::CompositeConfig| c.tracking.unwrap().ke1.unwrap().pitch.unwrap();
    assert!(pitch(&c) > 1.5 * pitch(&composite(&preset)));
    // An override still wins over the derived gain.
    let overrides = proto::CompositeConfig {
        tracking: Some(proto::TrackingConfig {
            ke1: Some(proto::Axes {
                roll: Some(2.5),
                ..Default::default()
            }),
            ..Default::default()
        }),
        ..Default::default()
    };
    let info = client
        .create_session(request("zagi-2", Some(message(&zagi)), Some(overrides)))
        .await
        .unwrap()
        .into_inner()
        .session
        .unwrap();
    assert_eq!(
        composite(&info).tracking.unwrap().ke1.unwrap().roll,
        Some(2.5)
    );
    server.stop().await;
}

#[tokio::test]
async fn a_bad_airframe_or_bandwidth_names_its_field() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let mut missing = message(&AirframeModel::aerosonde());
    missing.inertia.as_mut().unwrap().jx = None;
    missing.moments.as_mut().unwrap().c_m_delta_e = Some(f64::NAN);
    let status = client
        .create_session(request("bad", Some(missing), None))
        .await
        .unwrap_err();
    assert_eq!(status.code(), tonic::Code::InvalidArgument);
    assert_eq!(violated_fields(&status), ["airframe.inertia.jx"]);

    let slow_rate = proto::CompositeConfig {
        bandwidths: Some(proto::CompositeBandwidths {
            rate: Some(proto::Axes {
                yaw: Some(10.0),
                ..Default::default()
            }),
            ..Default::default()
        }),
        ..Default::default()
    };
    let status = client
        .create_session(request("slow", None, Some(slow_rate)))
        .await
        .unwrap_err();
    assert_eq!(status.code(), tonic::Code::InvalidArgument);
    assert_eq!(
        violated_fields(&status),
        ["config.composite.bandwidths.rate.yaw"]
    );
    assert!(
        status.message().contains("rate loop"),
        "{}",
        status.message()
    );
    // Nothing was created by either.
    let page = client
        .list_sessions(proto::ListSessionsRequest::default())
        .await
        .unwrap()
        .into_inner();
    assert_eq!(page.total_sessions, 0);
    server.stop().await;
}

#[tokio::test]
async fn the_coordinated_yaw_mode_answers_the_turn_it_tracks() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let coordinated = proto::CompositeConfig {
        yaw_mode: proto::YawMode::Coordinated as i32,
        ..Default::default()
    };
    let info = client
        .create_session(request("turn", None, Some(coordinated)))
        .await
        .unwrap()
        .into_inner()
        .session
        .unwrap();
    assert_eq!(
        composite(&info).yaw_mode,
        proto::YawMode::Coordinated as i32
    );
    let bank = 20f64.to_radians();
    let mut yaw = Vec::new();
    for k in 1..=101u64 {
        let response = client
            .step(proto::StepRequest {
                session_id: "turn".into(),
                sequence: k,
                dt: 0.01,
                attitude: Some(proto::Attitude {
                    roll: bank,
                    pitch: 0.05,
                    yaw: 0.0,
                }),
                gyro: Some(proto::BodyRates::default()),
                airspeed: Some(25.0),
                reference: Some(proto::Attitude {
                    roll: bank,
                    pitch: 0.05,
                    yaw: 0.0,
                }),
                reference_rates: None,
                previous_sequence: 0,
            })
            .await
            .unwrap()
            .into_inner();
        yaw.push(response.reference.unwrap().yaw);
    }
    // One second of g tan(20 deg) / 25 m/s.
    let rate = skyhold_control::coordinated_turn_rate(bank, 25.0);
    assert!((yaw[100] - rate).abs() < 1e-9, "{} vs {rate}", yaw[100]);
    let bad = proto::CompositeConfig {
        yaw_mode: 7,
        ..Default::default()
    };
    let status = client
        .create_session(request("bad-mode", None, Some(bad)))
        .await
        .unwrap_err();
    assert_eq!(violated_fields(&status), ["config.composite.yaw_mode"]);
    server.stop().await;
}
