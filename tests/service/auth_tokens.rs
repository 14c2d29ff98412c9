//! Bearer tokens and session ownership against a real server: no token or
//! a wrong one is UNAUTHENTICATED, another token's session is
//! PERMISSION_DENIED on every RPC, an admin lists and deletes everyone's,
//! health and reflection need no token, the tokens file is read again on
//! SIGHUP, and tokens work over TLS.

use crate::common;

use std::process::{Command, Stdio};
use std::time::Duration;

use common::certs::{Ca, Role, Scratch, Validity};
use common::{BearerToken, TestServer, create_request, step_request, stream_step};
use skyhold_proto as proto;
use skyhold_proto::control_service_client::ControlServiceClient;
use skyhold_proto::{ControllerKind, step_batch_result, step_stream_response};
use skyhold_server::ServerOptions;
use skyhold_server::options::Secret;
use tonic::Code;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;

const ALICE: &str = "alice-token-0123456789";
const BOB: &str = "bob-token-0123456789ab";
const OPS: &str = "ops-token-0123456789abc";

fn with_tokens() -> ServerOptions {
    ServerOptions {
        token_list: Secret(format!("alice:{ALICE},bob:{BOB},ops:{OPS}:admin")),
        ..ServerOptions::default()
    }
}

type Client = ControlServiceClient<InterceptedService<Channel, BearerToken>>;

async fn create_as(client: &mut Client, id: &str) -> proto::SessionInfo {
    client
        .create_session(create_request(id, ControllerKind::Composite))
        .await
        .unwrap()
        .into_inner()
        .session
        .unwrap()
}

#[tokio::test]
async fn without_a_token_or_with_a_wrong_one_control_calls_are_unauthenticated_but_probes_answer() {
    let server = TestServer::with_options(with_tokens()).await;
    let mut anonymous = server.client().await;
    let status = anonymous
        .create_session(create_request("nobody", ControllerKind::Composite))
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::Unauthenticated, "{status:?}");
    assert!(status.message().contains("Bearer"), "{status:?}");
    let mut wrong = server.client_with_token("not-a-token-of-this-server").await;
    for status in [
        wrong
            .create_session(create_request("wrong", ControllerKind::Composite))
            .await
            .unwrap_err(),
        wrong
            .list_sessions(proto::ListSessionsRequest::default())
            .await
            .unwrap_err(),
        wrong.step(step_request("any", 1)).await.unwrap_err(),
        wrong
            .step_stream(tokio_stream::iter([stream_step(step_request("any", 1))]))
            .await
            .unwrap_err(),
    ] {
        assert_eq!(status.code(), Code::Unauthenticated, "{status:?}");
    }
    let mut health = tonic_health::pb::health_client::HealthClient::new(server.channel().await);
    let serving = health
        .check(tonic_health::pb::HealthCheckRequest::default())
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        serving.status(),
        tonic_health::pb::health_check_response::ServingStatus::Serving
    );
    let mut reflection =
        tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient::new(
            server.channel().await,
        );
    let request = tonic_reflection::pb::v1::ServerReflectionRequest {
        host: String::new(),
        message_request: Some(
            tonic_reflection::pb::v1::server_reflection_request::MessageRequest::ListServices(
                String::new(),
            ),
        ),
    };
    let mut answers = reflection
        .server_reflection_info(tokio_stream::iter([request]))
        .await
        .expect("reflection needs no token")
        .into_inner();
    assert!(answers.message().await.unwrap().is_some());
}

#[tokio::test]
async fn another_tokens_session_is_permission_denied_on_every_rpc_and_left_unchanged() {
    let server = TestServer::with_options(with_tokens()).await;
    let mut alice = server.client_with_token(ALICE).await;
    let mut bob = server.client_with_token(BOB).await;
    let info = create_as(&mut alice, "alices").await;
    assert_eq!(info.owner, "alice");
    alice.step(step_request("alices", 1)).await.unwrap();
    create_as(&mut bob, "bobs").await;

    let denied = |status: tonic::Status, rpc: &str| {
        assert_eq!(status.code(), Code::PermissionDenied, "{rpc}: {status:?}");
    };
    denied(
        bob.get_session(proto::GetSessionRequest {
            session_id: "alices".into(),
        })
        .await
        .unwrap_err(),
        "GetSession",
    );
    denied(
        bob.step(step_request("alices", 2)).await.unwrap_err(),
        "Step",
    );
    denied(
        bob.reset_session(proto::ResetSessionRequest {
            session_id: "alices".into(),
        })
        .await
        .unwrap_err(),
        "ResetSession",
    );
    denied(
        bob.delete_session(proto::DeleteSessionRequest {
            session_id: "alices".into(),
        })
        .await
        .unwrap_err(),
        "DeleteSession",
    );
    let mut stream = bob
        .step_stream(tokio_stream::iter([stream_step(step_request("alices", 2))]))
        .await
        .unwrap()
        .into_inner();
    match stream.message().await.unwrap().unwrap().result.unwrap() {
        step_stream_response::Result::Error(e) => {
            assert_eq!(Code::from(e.code), Code::PermissionDenied)
        }
        other => panic!("{other:?}"),
    }
    let batch = bob
        .step_batch(proto::StepBatchRequest {
            steps: vec![step_request("bobs", 1), step_request("alices", 2)],
            view: 0,
        })
        .await
        .unwrap()
        .into_inner();
    assert!(matches!(
        batch.results[0].result,
        Some(step_batch_result::Result::Step(_))
    ));
    match &batch.results[1].result {
        Some(step_batch_result::Result::Error(e)) => {
            assert_eq!(Code::from(e.code), Code::PermissionDenied)
        }
        other => panic!("{other:?}"),
    }
    // Bob sees his own session only; alice's is as she left it.
    let listed = bob
        .list_sessions(proto::ListSessionsRequest::default())
        .await
        .unwrap()
        .into_inner();
    let ids: Vec<_> = listed
        .sessions
        .iter()
        .map(|s| s.session_id.as_str())
        .collect();
    assert_eq!((ids, listed.total_sessions), (vec!["bobs"], 1));
    let theirs = alice
        .get_session(proto::GetSessionRequest {
            session_id: "alices".into(),
        })
        .await
        .unwrap()
        .into_inner()
        .session
        .unwrap();
    assert_eq!((theirs.step_count, theirs.last_sequence), (1, 1));
    // An id in use is taken whoever holds it.
    let status = bob
        .create_session(create_request("alices", ControllerKind::Cascade))
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::AlreadyExists);
}

#[tokio::test]
async fn an_admin_lists_and_deletes_everyones_sessions_but_steps_only_its_own() {
    let server = TestServer::with_options(with_tokens()).await;
    let mut alice = server.client_with_token(ALICE).await;
    let mut bob = server.client_with_token(BOB).await;
    let mut ops = server.client_with_token(OPS).await;
    for i in 0..3 {
        create_as(&mut alice, &format!("a{i}")).await;
        create_as(&mut bob, &format!("b{i}")).await;
    }
    let mut seen = Vec::new();
    let mut token = String::new();
    loop {
        let page = ops
            .list_sessions(proto::ListSessionsRequest {
                page_size: 2,
                page_token: token,
            })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(page.total_sessions, 6);
        seen.extend(
            page.sessions
                .iter()
                .map(|s| (s.session_id.clone(), s.owner.clone())),
        );
        if page.next_page_token.is_empty() {
            break;
        }
        token = page.next_page_token;
    }
    assert_eq!(seen.len(), 6);
    assert!(seen.contains(&("b1".into(), "bob".into())));
    ops.get_session(proto::GetSessionRequest {
        session_id: "a1".into(),
    })
    .await
    .unwrap();
    let status = ops.step(step_request("a1", 1)).await.unwrap_err();
    assert_eq!(status.code(), Code::PermissionDenied);
    ops.delete_session(proto::DeleteSessionRequest {
        session_id: "a1".into(),
    })
    .await
    .unwrap();
    let status = alice
        .get_session(proto::GetSessionRequest {
            session_id: "a1".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::NotFound);
    // A page token is the caller's own: bob cannot continue ops's listing.
    let page = ops
        .list_sessions(proto::ListSessionsRequest {
            page_size: 1,
            page_token: String::new(),
        })
        .await
        .unwrap()
        .into_inner();
    let status = bob
        .list_sessions(proto::ListSessionsRequest {
            page_size: 1,
            page_token: page.next_page_token,
        })
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::InvalidArgument);
}

#[tokio::test]
async fn tokens_and_ownership_hold_over_tls() {
    let ca = Ca::new("tokens CA");
    let issued = ca.issue(Role::Server, Validity::Current);
    let files = Scratch::new("tokens-tls");
    let server = TestServer::with_options(ServerOptions {
        tls_cert: Some(files.write("cert.pem", &issued.cert)),
        tls_key: Some(files.write("key.pem", &issued.key)),
        ..with_tokens()
    })
    .await;
    let channel = tonic::transport::Endpoint::from_shared(format!("https://{}", server.addr))
        .unwrap()
        .tls_config(
            tonic::transport::ClientTlsConfig::new()
                .ca_certificate(tonic::transport::Certificate::from_pem(ca.pem())),
        )
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut alice =
        ControlServiceClient::with_interceptor(channel.clone(), BearerToken::new(ALICE));
    let mut bob = ControlServiceClient::with_interceptor(channel.clone(), BearerToken::new(BOB));
    let mut wrong = ControlServiceClient::with_interceptor(channel, BearerToken::new("wrong"));
    create_as(&mut alice, "tls-alice").await;
    let status = bob.step(step_request("tls-alice", 1)).await.unwrap_err();
    assert_eq!(status.code(), Code::PermissionDenied);
    let status = wrong.step(step_request("tls-alice", 1)).await.unwrap_err();
    assert_eq!(status.code(), Code::Unauthenticated);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sighup_reads_the_tokens_file_again_and_a_broken_file_keeps_the_tokens_in_force() {
    let files = Scratch::new("tokens-file");
    let path = files.write("tokens", &format!("# test tokens\nalice:{ALICE}\n"));
    let (mut child, addr) = common::spawn_listening(
        Command::new(env!("CARGO_BIN_EXE_skyhold"))
            .args(["serve", "--addr", "127.0.0.1:0", "--tokens"])
            .arg(&path)
            .env("SKYHOLD_TOKENS", format!("ops:{OPS}:admin"))
            .stderr(Stdio::null()),
    );
    let channel = tonic::transport::Endpoint::from_shared(format!("http://{addr}"))
        .unwrap()
        .connect()
        .await
        .unwrap();
    let client = |token: &str| {
        ControlServiceClient::with_interceptor(channel.clone(), BearerToken::new(token))
    };
    let hup = || {
        assert!(
            Command::new("kill")
                .args(["-HUP", &child.id().to_string()])
                .status()
                .unwrap()
                .success()
        );
    };
    let works = |token: &'static str| {
        let mut c = client(token);
        async move {
            c.list_sessions(proto::ListSessionsRequest::default())
                .await
                .map(|_| ())
        }
    };
    works(ALICE).await.unwrap();
    works(OPS).await.expect("the environment's token");
    assert_eq!(works(BOB).await.unwrap_err().code(), Code::Unauthenticated);

    std::fs::write(&path, format!("bob:{BOB}\n")).unwrap();
    hup();
    let mut reloaded = false;
    for _ in 0..100 {
        if works(BOB).await.is_ok() {
            reloaded = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(reloaded, "bob's token not read on SIGHUP");
    assert_eq!(
        works(ALICE).await.unwrap_err().code(),
        Code::Unauthenticated,
        "alice's token removed"
    );
    works(OPS).await.expect("the environment's token stays");

    std::fs::write(&path, "bob has no colon\n").unwrap();
    hup();
    tokio::time::sleep(Duration::from_millis(300)).await;
    works(BOB)
        .await
        .expect("a broken file keeps the tokens in force");
    child.kill().ok();
    child.wait().ok();
}
