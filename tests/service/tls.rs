//! TLS with certificates made in the test: a client that trusts the CA is
//! served; one that trusts another CA, or meets an expired certificate, or
//! speaks plaintext, is not; with `--tls-client-ca`, only clients with a
//! current certificate from that CA connect. Real TLS over 127.0.0.1.

use crate::common;

use std::time::Duration;

use common::certs::{Ca, Role, Scratch, Validity};
use common::{TestServer, create_request, step_request};
use skyhold_proto::ControllerKind;
use skyhold_proto::control_service_client::ControlServiceClient;
use skyhold_server::ServerOptions;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint, Identity};

struct TlsServer {
    server: TestServer,
    _files: Scratch,
}

async fn tls_server(ca: &Ca, validity: Validity, client_ca: Option<&Ca>) -> TlsServer {
    let files = Scratch::new("tls");
    let issued = ca.issue(Role::Server, validity);
    let options = ServerOptions {
        tls_cert: Some(files.write("server.pem", &issued.cert)),
        tls_key: Some(files.write("server.key", &issued.key)),
        tls_client_ca: client_ca.map(|ca| files.write("clients.pem", &ca.pem())),
        ..ServerOptions::default()
    };
    TlsServer {
        server: TestServer::with_options(options).await,
        _files: files,
    }
}

async fn connect(
    server: &TestServer,
    trusted: &Ca,
    identity: Option<&common::certs::Issued>,
) -> Result<Channel, tonic::transport::Error> {
    let mut tls = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(trusted.pem()));
    if let Some(id) = identity {
        tls = tls.identity(Identity::from_pem(&id.cert, &id.key));
    }
    Endpoint::from_shared(format!("https://{}", server.addr))
        .unwrap()
        .tls_config(tls)?
        .connect_timeout(Duration::from_secs(5))
        .connect()
        .await
}

/// Whether a call over `channel` gets an answer (any status from the server).
async fn served(channel: Channel) -> bool {
    let mut client = ControlServiceClient::new(channel);
    client
        .create_session(create_request("", ControllerKind::Cascade))
        .await
        .is_ok()
}

#[tokio::test]
async fn a_client_trusting_the_ca_is_served_over_tls_and_plaintext_is_refused() {
    let ca = Ca::new("skyhold test CA");
    let tls = tls_server(&ca, Validity::Current, None).await;
    let channel = connect(&tls.server, &ca, None)
        .await
        .expect("TLS connection");
    let mut client = ControlServiceClient::new(channel);
    let session = client
        .create_session(create_request("over-tls", ControllerKind::Composite))
        .await
        .unwrap()
        .into_inner()
        .session
        .unwrap();
    client
        .step(step_request(&session.session_id, 1))
        .await
        .unwrap();
    let plaintext = Endpoint::from_shared(format!("http://{}", tls.server.addr))
        .unwrap()
        .connect_timeout(Duration::from_secs(5))
        .connect()
        .await;
    match plaintext {
        Err(_) => {}
        Ok(channel) => assert!(!served(channel).await, "plaintext served by a TLS server"),
    }
}

#[tokio::test]
async fn a_client_trusting_another_ca_or_meeting_an_expired_certificate_does_not_connect() {
    let ca = Ca::new("skyhold test CA");
    let stranger = Ca::new("another CA");
    let tls = tls_server(&ca, Validity::Current, None).await;
    assert!(
        connect(&tls.server, &stranger, None).await.is_err(),
        "wrong CA trusted"
    );
    let expired = tls_server(&ca, Validity::Expired, None).await;
    assert!(
        connect(&expired.server, &ca, None).await.is_err(),
        "expired certificate accepted"
    );
}

#[tokio::test]
async fn with_a_client_ca_only_a_current_certificate_from_it_connects() {
    let ca = Ca::new("server CA");
    let clients = Ca::new("client CA");
    let stranger = Ca::new("stranger CA");
    let tls = tls_server(&ca, Validity::Current, Some(&clients)).await;
    let good = clients.issue(Role::Client, Validity::Current);
    let expired = clients.issue(Role::Client, Validity::Expired);
    let foreign = stranger.issue(Role::Client, Validity::Current);
    let channel = connect(&tls.server, &ca, Some(&good))
        .await
        .expect("mutual TLS");
    assert!(served(channel).await);
    for (what, identity) in [
        ("no certificate", None),
        ("an expired certificate", Some(&expired)),
        ("a certificate of another CA", Some(&foreign)),
    ] {
        // TLS 1.3 sends the client's certificate after the server's
        // handshake is done: the refusal may come with the first call.
        let refused = match connect(&tls.server, &ca, identity).await {
            Err(_) => true,
            Ok(channel) => !served(channel).await,
        };
        assert!(refused, "a client with {what} was served");
    }
}
