//! `x-skyhold-replica` names the replica on every kind of response: a unary
//! answer, a stream, an error, and the health service that a router's
//! probes ask.

use crate::common;

use common::{TestServer, create, create_request, step_request};
use skyhold_proto as proto;
use skyhold_proto::ControllerKind;
use skyhold_server::ServerOptions;
use skyhold_server::service::replica::REPLICA_HEADER;
use tonic::Code;
use tonic::metadata::MetadataMap;
use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_client::HealthClient;

fn replica(metadata: &MetadataMap) -> &str {
    metadata
        .get(REPLICA_HEADER)
        .unwrap_or_else(|| panic!("no {REPLICA_HEADER} in {metadata:?}"))
        .to_str()
        .unwrap()
}

#[tokio::test]
async fn every_response_names_the_replica_that_answered() {
    let mut options = ServerOptions::default();
    options.set("replica_name", "replica-b").unwrap();
    let server = TestServer::with_options(options).await;
    let mut client = server.client().await;
    create(&mut client, "drone-1", ControllerKind::Composite).await;

    let created = client
        .create_session(create_request("drone-2", ControllerKind::Cascade))
        .await
        .unwrap();
    assert_eq!(replica(created.metadata()), "replica-b");
    let stepped = client.step(step_request("drone-1", 1)).await.unwrap();
    assert_eq!(replica(stepped.metadata()), "replica-b");

    let requests = tokio_stream::iter((2..=3).map(|k| proto::StepStreamRequest {
        step: Some(step_request("drone-1", k)),
    }));
    let stream = client.step_stream(requests).await.unwrap();
    assert_eq!(replica(stream.metadata()), "replica-b");

    let unknown = client
        .step(step_request("nobody", 1))
        .await
        .expect_err("an unknown session is refused");
    assert_eq!(unknown.code(), Code::NotFound);
    assert_eq!(replica(unknown.metadata()), "replica-b");

    let health = HealthClient::new(server.channel().await)
        .check(HealthCheckRequest::default())
        .await
        .unwrap();
    assert_eq!(replica(health.metadata()), "replica-b");
    server.stop().await;
}

#[tokio::test]
async fn an_unnamed_replica_answers_with_its_host_name() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    let created = client
        .create_session(create_request("drone-1", ControllerKind::Composite))
        .await
        .unwrap();
    let host = ServerOptions::default().replica().unwrap();
    assert_eq!(replica(created.metadata()), host);
    server.stop().await;
}
