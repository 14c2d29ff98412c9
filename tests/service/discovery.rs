//! What a client discovers is what the server serves: reflection (v1 and
//! v1alpha) lists exactly the services the README's grpcurl listing shows,
//! each of them answers, health and reflection answer even when the
//! concurrency limit is full, and gzip is accepted and sent when asked.

use crate::common;

use std::time::{Duration, Instant};

use bytes::Bytes;
use common::{TestServer, create, create_request, health_status, step_request, watch_health};
use skyhold_proto as proto;
use skyhold_proto::ControllerKind;
use skyhold_proto::control_service_client::ControlServiceClient;
use skyhold_server::ServerOptions;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Code;
use tonic::codec::CompressionEncoding::Gzip;
use tonic::transport::Channel;
use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;

/// One reflection client per version (the two are the same protocol in
/// two packages).
macro_rules! reflection {
    ($version:ident) => {
        mod $version {
            use tonic::transport::Channel;
            use tonic_reflection::pb::$version::ServerReflectionRequest;
            use tonic_reflection::pb::$version::server_reflection_client::ServerReflectionClient;
            use tonic_reflection::pb::$version::server_reflection_request::MessageRequest;
            use tonic_reflection::pb::$version::server_reflection_response::MessageResponse;

            /// The answer to one request (`None`: an error status).
            async fn ask(
                client: ServerReflectionClient<Channel>,
                request: MessageRequest,
            ) -> Option<MessageResponse> {
                let mut client = client;
                let request = ServerReflectionRequest {
                    host: String::new(),
                    message_request: Some(request),
                };
                let mut answers = client
                    .server_reflection_info(tokio_stream::iter([request]))
                    .await
                    .expect("reflection answers")
                    .into_inner();
                answers.message().await.ok()??.message_response
            }

            /// The services reflection lists, sorted.
            pub async fn list(channel: Channel, gzip: bool) -> Vec<String> {
                let mut client = ServerReflectionClient::new(channel);
                if gzip {
                    client = client
                        .send_compressed(tonic::codec::CompressionEncoding::Gzip)
                        .accept_compressed(tonic::codec::CompressionEncoding::Gzip);
                }
                match ask(client, MessageRequest::ListServices(String::new())).await {
                    Some(MessageResponse::ListServicesResponse(list)) => {
                        let mut names: Vec<String> =
                            list.service.into_iter().map(|s| s.name).collect();
                        names.sort();
                        names
                    }
                    other => panic!("a service list expected, got {other:?}"),
                }
            }

            /// Whether reflection has the file that defines `symbol`.
            pub async fn resolves(channel: Channel, symbol: &str) -> bool {
                let client = ServerReflectionClient::new(channel);
                match ask(client, MessageRequest::FileContainingSymbol(symbol.into())).await {
                    Some(MessageResponse::FileDescriptorResponse(files)) => {
                        !files.file_descriptor_proto.is_empty()
                    }
                    _ => false,
                }
            }
        }
    };
}
reflection!(v1);
reflection!(v1alpha);

/// The `# service` lines under `grpcurl ... list` in README.md.
fn readme_listing() -> Vec<String> {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let mut lines = readme
        .lines()
        .skip_while(|l| !(l.starts_with("grpcurl ") && l.ends_with(" list")));
    assert!(
        lines.next().is_some(),
        "README.md has a grpcurl ... list command"
    );
    lines
        .map_while(|l| l.strip_prefix("# "))
        .map(str::to_owned)
        .collect()
}

#[tokio::test]
async fn reflection_lists_what_the_readme_shows_and_every_listed_service_answers() {
    let server = TestServer::start().await;
    let channel = server.channel().await;
    let readme = readme_listing();
    assert!(!readme.is_empty());
    let mut sorted = readme.clone();
    sorted.sort();
    assert_eq!(readme, sorted, "grpcurl prints the list sorted");
    assert_eq!(
        v1::list(channel.clone(), false).await,
        readme,
        "reflection v1"
    );
    assert_eq!(
        v1alpha::list(channel.clone(), false).await,
        readme,
        "reflection v1alpha"
    );
    for service in &readme {
        assert!(
            v1::resolves(channel.clone(), service).await,
            "v1 describes {service}"
        );
        assert!(
            v1alpha::resolves(channel.clone(), service).await,
            "v1alpha describes {service}"
        );
    }
    // A service that is not served is not described either.
    assert!(!v1::resolves(channel.clone(), "skyhold.bench.v1.EchoService").await);

    // Every service listed answers a call (none is UNIMPLEMENTED).
    for service in &readme {
        match service.as_str() {
            "grpc.health.v1.Health" => {
                let status = health_status(channel.clone(), "").await;
                assert_eq!(status, ServingStatus::Serving);
            }
            "grpc.reflection.v1.ServerReflection" => {
                v1::list(channel.clone(), false).await;
            }
            "grpc.reflection.v1alpha.ServerReflection" => {
                v1alpha::list(channel.clone(), false).await;
            }
            "skyhold.v1.ControlService" => {
                ControlServiceClient::new(channel.clone())
                    .list_sessions(proto::ListSessionsRequest::default())
                    .await
                    .unwrap();
            }
            other => panic!("{other} is listed; this test does not know how to call it"),
        }
    }
    server.stop().await;
}

/// A Step whose request body never ends: its handler waits for the
/// message, so it holds a slot of the concurrency limit until `release`.
struct HeldSlot {
    release: mpsc::Sender<Result<http_body::Frame<Bytes>, tonic::Status>>,
    call: tokio::task::JoinHandle<()>,
}

impl HeldSlot {
    async fn take(channel: Channel, addr: std::net::SocketAddr) -> Self {
        use tower::{Service, ServiceExt};
        let (release, frames) = mpsc::channel(1);
        let body =
            tonic::body::Body::new(http_body_util::StreamBody::new(ReceiverStream::new(frames)));
        let request = http::Request::builder()
            .method("POST")
            .uri(format!("http://{addr}/skyhold.v1.ControlService/Step"))
            .header("content-type", "application/grpc")
            .header("te", "trailers")
            .body(body)
            .unwrap();
        let call = tokio::spawn(async move {
            let mut channel = channel;
            let ready = channel.ready().await.unwrap();
            // The answer, whatever it is, comes once the body is released.
            let _ = ready.call(request).await;
        });
        Self { release, call }
    }

    async fn release(self) {
        drop(self.release);
        tokio::time::timeout(Duration::from_secs(10), self.call)
            .await
            .expect("the held call ends")
            .unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_and_reflection_answer_when_the_concurrency_limit_is_full() {
    let server = TestServer::with_metrics(ServerOptions {
        concurrency_limit: 1,
        ..ServerOptions::default()
    })
    .await;
    let channel = server.channel().await;
    let mut client = ControlServiceClient::new(channel.clone());
    create(&mut client, "busy", ControllerKind::Cascade).await;

    let held = HeldSlot::take(server.channel().await, server.addr).await;
    let deadline = Instant::now() + Duration::from_secs(10);
    while server.scrape().await.sum("skyhold_concurrency_in_use", &[]) < 1.0 {
        assert!(
            Instant::now() < deadline,
            "the held call never took its slot"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }

    // The limit is full: a step is shed at once, with the limit named.
    let shed = client.step(step_request("busy", 1)).await.unwrap_err();
    assert_eq!(shed.code(), Code::ResourceExhausted);
    assert!(
        shed.message().contains("--concurrency-limit"),
        "{}",
        shed.message()
    );
    let also_shed = client
        .create_session(create_request("another", ControllerKind::Cascade))
        .await
        .unwrap_err();
    assert_eq!(also_shed.code(), Code::ResourceExhausted);

    // Probes and discovery are outside the limit.
    for service in ["", "skyhold.v1.ControlService"] {
        let status = health_status(channel.clone(), service).await;
        assert_eq!(status, ServingStatus::Serving, "{service:?}");
    }
    let watch = watch_health(channel.clone()).await;
    assert!(!v1::list(channel.clone(), false).await.is_empty());
    assert!(!v1alpha::list(channel.clone(), false).await.is_empty());

    let scrape = server.scrape().await;
    assert_eq!(
        scrape.sum("skyhold_requests_shed_total", &[("limit", "concurrency")]),
        2.0
    );
    held.release().await;
    client
        .step(step_request("busy", 1))
        .await
        .expect("a free slot again");
    drop(watch);
    server.stop().await;
}

#[tokio::test]
async fn gzip_is_accepted_and_sent_back_to_a_client_that_sends_it() {
    let server = TestServer::start().await;
    let channel = server.channel().await;
    let mut gzip = ControlServiceClient::new(channel.clone())
        .send_compressed(Gzip)
        .accept_compressed(Gzip);
    let created = gzip
        .create_session(create_request("zipped", ControllerKind::Composite))
        .await
        .expect("a gzip request is accepted");
    assert_eq!(
        created
            .metadata()
            .get("grpc-encoding")
            .map(|v| v.to_str().unwrap()),
        Some("gzip"),
        "the answer is gzip when the client accepts it"
    );
    let mut plain = ControlServiceClient::new(channel.clone());
    for k in 1..=20 {
        let zipped = gzip
            .step(step_request("zipped", k))
            .await
            .unwrap()
            .into_inner();
        // The same step asked again (a retry) without compression: same bits.
        let again = plain.step(step_request("zipped", k)).await.unwrap();
        assert!(
            again.metadata().get("grpc-encoding").is_none(),
            "not asked, not sent"
        );
        assert_eq!(again.into_inner(), zipped);
    }
    // A client that accepts gzip but sends plain requests (as grpcio does on
    // every call) gets plain answers.
    let mut accept_only = ControlServiceClient::new(channel.clone()).accept_compressed(Gzip);
    let stepped = accept_only.step(step_request("zipped", 21)).await.unwrap();
    assert!(stepped.metadata().get("grpc-encoding").is_none());
    // A client that sends gzip but does not accept it gets plain answers.
    let mut send_only = ControlServiceClient::new(channel.clone()).send_compressed(Gzip);
    let listed = send_only
        .list_sessions(proto::ListSessionsRequest::default())
        .await
        .unwrap();
    assert!(listed.metadata().get("grpc-encoding").is_none());

    let health = HealthClient::new(channel.clone())
        .send_compressed(Gzip)
        .accept_compressed(Gzip)
        .check(HealthCheckRequest::default())
        .await
        .unwrap();
    assert_eq!(health.into_inner().status(), ServingStatus::Serving);
    assert!(!v1::list(channel.clone(), true).await.is_empty());
    assert!(!v1alpha::list(channel, true).await.is_empty());
    server.stop().await;
}
