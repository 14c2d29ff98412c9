//! Sessions over real gRPC: create, get, list, reset, delete, limits, TTL
//! and health (reflection: tests/service/discovery.rs).

use crate::common;

use std::time::Duration;

use common::{TestServer, comparable, create, create_request, session_info, step_request};
use skyhold_proto as proto;
use skyhold_proto::ControllerKind;
use skyhold_server::ServerOptions;
use tonic::Code;

#[tokio::test]
async fn whole_lifecycle() {
    let server = TestServer::start().await;
    let mut client = server.client().await;

    let info = create(&mut client, "drone-1", ControllerKind::Composite).await;
    assert_eq!(info.session_id, "drone-1");
    assert_eq!(info.kind, ControllerKind::Composite as i32);
    assert_eq!(info.preset, "default");
    assert_eq!((info.step_count, info.last_sequence), (0, 0));

    let mut first = Vec::new();
    for k in 1..=20 {
        let r = client
            .step(step_request("drone-1", k))
            .await
            .unwrap()
            .into_inner();
        assert_eq!((r.sequence, r.step_index), (k, k));
        first.push(comparable(r));
    }
    let got = session_info(&mut client, "drone-1").await;
    assert_eq!((got.step_count, got.last_sequence), (20, 20));
    assert_eq!(got.config, info.config);

    let reset = client
        .reset_session(proto::ResetSessionRequest {
            session_id: "drone-1".into(),
        })
        .await
        .unwrap()
        .into_inner()
        .session
        .unwrap();
    assert_eq!((reset.step_count, reset.last_sequence), (0, 0));
    assert_eq!(reset.config, info.config);
    // Back in the initial state: the same steps give the same answers.
    for k in 1..=20 {
        let r = client
            .step(step_request("drone-1", k))
            .await
            .unwrap()
            .into_inner();
        assert_eq!(comparable(r), first[k as usize - 1]);
    }

    client
        .delete_session(proto::DeleteSessionRequest {
            session_id: "drone-1".into(),
        })
        .await
        .unwrap();
    let gone = client
        .get_session(proto::GetSessionRequest {
            session_id: "drone-1".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(gone.code(), Code::NotFound);
    server.stop().await;
}

#[tokio::test]
async fn every_kind_and_preset_creates_with_a_full_effective_config() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let created = [
        (ControllerKind::Composite, "default"),
        (ControllerKind::Composite, "paper"),
        (ControllerKind::Backstepping, ""),
        (ControllerKind::Cascade, "default"),
        (ControllerKind::Indi, "default"),
    ];
    for (kind, preset) in created {
        let mut req = create_request("", kind);
        req.preset = preset.into();
        let info = client
            .create_session(req)
            .await
            .unwrap()
            .into_inner()
            .session
            .unwrap();
        assert!(
            info.session_id.starts_with("s-"),
            "server-chosen id {:?}",
            info.session_id
        );
        let config = info
            .config
            .expect("effective config")
            .kind
            .expect("kind set");
        let surfaces = match &config {
            proto::controller_config::Kind::Composite(c) => c.surfaces.unwrap(),
            proto::controller_config::Kind::Backstepping(c) => c.surfaces.unwrap(),
            proto::controller_config::Kind::Cascade(c) => c.surfaces.unwrap(),
            proto::controller_config::Kind::Indi(c) => c.surfaces.unwrap(),
        };
        let aileron = surfaces.aileron.unwrap();
        assert!(aileron.min.unwrap() < aileron.max.unwrap());
        if let proto::controller_config::Kind::Composite(c) = &config {
            let tracking = c.tracking.unwrap();
            let ke1 = tracking.ke1.unwrap();
            assert!(ke1.roll.is_some() && ke1.pitch.is_some() && ke1.yaw.is_some());
            assert!(tracking.filter_time_constant.is_some());
            assert!(c.rbf.unwrap().attitude_centres.is_some());
            assert_ne!(c.kinematics.unwrap().mode, 0);
        }
    }
    let list = client
        .list_sessions(proto::ListSessionsRequest::default())
        .await
        .unwrap()
        .into_inner();
    assert_eq!(list.total_sessions, created.len() as u64);
    server.stop().await;
}

#[tokio::test]
async fn the_echoed_config_sent_over_another_preset_reproduces_itself() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let default = create(&mut client, "default", ControllerKind::Composite).await;
    let mut req = create_request("copy", ControllerKind::Composite);
    req.preset = "paper".into();
    req.config = default.config;
    let copy = client
        .create_session(req)
        .await
        .unwrap()
        .into_inner()
        .session
        .unwrap();
    assert_eq!(copy.preset, "paper");
    assert_eq!(copy.config, default.config);
    server.stop().await;
}

#[tokio::test]
async fn overrides_apply_over_the_preset_and_leave_the_rest() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let preset = create(&mut client, "plain", ControllerKind::Composite).await;
    let mut req = create_request("tuned", ControllerKind::Composite);
    req.config = Some(proto::ControllerConfig {
        kind: Some(proto::controller_config::Kind::Composite(
            proto::CompositeConfig {
                tracking: Some(proto::TrackingConfig {
                    ke1: Some(proto::Axes {
                        roll: Some(4.25),
                        ..Default::default()
                    }),
                    ..Default::default()
                }),
                ..Default::default()
            },
        )),
    });
    let tuned = client
        .create_session(req)
        .await
        .unwrap()
        .into_inner()
        .session
        .unwrap();
    let (
        Some(proto::controller_config::Kind::Composite(p)),
        Some(proto::controller_config::Kind::Composite(t)),
    ) = (preset.config.unwrap().kind, tuned.config.unwrap().kind)
    else {
        panic!("composite configs expected");
    };
    let (pk, tk) = (
        p.tracking.unwrap().ke1.unwrap(),
        t.tracking.unwrap().ke1.unwrap(),
    );
    assert_eq!(tk.roll, Some(4.25));
    assert_eq!((tk.pitch, tk.yaw), (pk.pitch, pk.yaw));
    assert_eq!(p.observer, t.observer);
    assert_eq!(p.effectiveness, t.effectiveness);
    server.stop().await;
}

#[tokio::test]
async fn list_pages_in_id_order() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    for i in (0..23).rev() {
        create(&mut client, &format!("v{i:03}"), ControllerKind::Cascade).await;
    }
    let (mut ids, mut token, mut pages) = (Vec::new(), String::new(), 0);
    loop {
        let page = client
            .list_sessions(proto::ListSessionsRequest {
                page_size: 5,
                page_token: token.clone(),
            })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(page.total_sessions, 23);
        assert!(page.sessions.len() <= 5);
        ids.extend(page.sessions.into_iter().map(|s| s.session_id));
        pages += 1;
        if page.next_page_token.is_empty() {
            break;
        }
        token = page.next_page_token;
    }
    assert_eq!(pages, 5);
    assert_eq!(ids, (0..23).map(|i| format!("v{i:03}")).collect::<Vec<_>>());
    server.stop().await;
}

#[tokio::test]
async fn idle_sessions_are_evicted_after_the_ttl() {
    let options = ServerOptions {
        session_ttl: Some(Duration::from_millis(300)),
        ..ServerOptions::default()
    };
    let server = TestServer::with_options(options).await;
    let mut client = server.client().await;
    create(&mut client, "abandoned", ControllerKind::Backstepping).await;
    // Poll until the evictor has run; bounded so a broken evictor fails the test.
    let mut evicted = false;
    for _ in 0..100 {
        tokio::time::sleep(Duration::from_millis(100)).await;
        let list = client
            .list_sessions(proto::ListSessionsRequest::default())
            .await
            .unwrap()
            .into_inner();
        if list.total_sessions == 0 {
            evicted = true;
            break;
        }
    }
    assert!(evicted, "session still held after 10 s with a 300 ms TTL");
    let status = client
        .step(step_request("abandoned", 1))
        .await
        .expect_err("an evicted session cannot be stepped");
    assert_eq!(status.code(), Code::NotFound);
    server.stop().await;
}

#[tokio::test]
async fn health_reports_serving_for_the_server_and_the_service() {
    use tonic_health::pb::health_check_response::ServingStatus;

    let server = TestServer::start().await;
    for service in ["", "skyhold.v1.ControlService"] {
        let status = common::health_status(server.channel().await, service).await;
        assert_eq!(status, ServingStatus::Serving, "service {service:?}");
    }
    server.stop().await;
}
