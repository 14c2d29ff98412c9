//! The `skyhold` binary: the listening line, `skyhold health`, and graceful
//! shutdown on SIGTERM with a stream still open.

use crate::common;

use std::process::{Command, ExitStatus, Stdio};
use std::time::Duration;

use common::served::{BIN, Served};
use common::{create, step_request, stream_step};
use skyhold_proto::ControllerKind;
use skyhold_proto::control_service_client::ControlServiceClient;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic_health::pb::health_check_response::ServingStatus;

fn health_command(addr: &str) -> ExitStatus {
    Command::new(BIN)
        .args(["health", "--addr", addr, "--timeout", "5s"])
        .stdout(Stdio::null())
        .status()
        .unwrap()
}

async fn channel(addr: &str) -> tonic::transport::Channel {
    tonic::transport::Endpoint::from_shared(format!("http://{addr}"))
        .unwrap()
        .connect()
        .await
        .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_drains_an_open_stream_then_exits_zero() {
    let mut served = Served::start(&["--grace-period", "60s"]);
    assert!(
        health_command(&served.addr).success(),
        "skyhold health says SERVING"
    );

    let channel = channel(&served.addr).await;
    let mut client = ControlServiceClient::new(channel.clone());
    create(&mut client, "flying", ControllerKind::Composite).await;
    let mut watch = common::watch_health(channel.clone()).await;

    let (tx, rx) = mpsc::channel(4);
    let mut responses = client
        .step_stream(ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    tx.send(stream_step(step_request("flying", 1)))
        .await
        .unwrap();
    assert!(responses.message().await.unwrap().is_some());

    served.terminate();
    // Draining: health turns NOT_SERVING while the open stream keeps working.
    assert_eq!(
        watch.message().await.unwrap().unwrap().status(),
        ServingStatus::NotServing
    );
    drop(watch);
    for k in 2..=50 {
        tx.send(stream_step(step_request("flying", k)))
            .await
            .unwrap();
        let response = responses
            .message()
            .await
            .unwrap()
            .expect("the stream still answers");
        match response.result.unwrap() {
            skyhold_proto::step_stream_response::Result::Step(step) => {
                assert_eq!(step.sequence, k)
            }
            other => panic!("step expected, got {other:?}"),
        }
    }
    drop(tx);
    assert!(responses.message().await.unwrap().is_none());
    drop(responses);
    drop(client);
    drop(channel);

    let status = tokio::task::spawn_blocking(move || served.wait(Duration::from_secs(30)))
        .await
        .unwrap();
    assert_eq!(status.code(), Some(0), "exit status {status:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stream_left_open_past_the_grace_period_is_closed_and_the_exit_is_zero() {
    let mut served = Served::start(&["--grace-period", "300ms"]);
    let mut client = ControlServiceClient::new(channel(&served.addr).await);
    create(&mut client, "stuck", ControllerKind::Cascade).await;
    let (tx, rx) = mpsc::channel(4);
    let mut responses = client
        .step_stream(ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    tx.send(stream_step(step_request("stuck", 1)))
        .await
        .unwrap();
    assert!(responses.message().await.unwrap().is_some());

    served.terminate();
    let status = tokio::task::spawn_blocking(move || served.wait(Duration::from_secs(30)))
        .await
        .unwrap();
    assert_eq!(status.code(), Some(0), "exit status {status:?}");
    // The client sees its stream end (with an error or a close), not a hang.
    let ended = tokio::time::timeout(Duration::from_secs(10), responses.message()).await;
    assert!(
        matches!(ended, Ok(Err(_)) | Ok(Ok(None))),
        "stream ended: {ended:?}"
    );
    drop(tx);
}

#[test]
fn health_fails_without_a_server() {
    // Bind and release a port so that nothing listens on it.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let status = Command::new(BIN)
        .args([
            "health",
            "--addr",
            &format!("127.0.0.1:{port}"),
            "--timeout",
            "2s",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(!status.success());
}

#[test]
fn flags_env_and_file_configure_the_server() {
    let dir = std::env::temp_dir().join(format!("skyhold-shutdown-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("serve.toml");
    std::fs::write(&file, "addr = \"127.0.0.1:1\"\nmax_sessions = 2\n").unwrap();
    // The flag overrides the file's unusable address; the env sets JSON logs.
    let mut command = Command::new(BIN);
    command
        .args([
            "serve",
            "--config",
            file.to_str().unwrap(),
            "--addr",
            "127.0.0.1:0",
        ])
        .env("SKYHOLD_LOG_FORMAT", "json")
        .stderr(Stdio::piped());
    let mut served = Served::spawn(command);
    assert!(served.addr.starts_with("127.0.0.1:"), "{}", served.addr);
    served.terminate();
    assert!(served.wait(Duration::from_secs(30)).success());
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut served.child.stderr.take().unwrap(), &mut stderr).unwrap();
    let serving = stderr
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).expect("JSON log lines"))
        .find(|r| r["fields"]["message"] == "serving")
        .expect("the serving line");
    assert_eq!(serving["fields"]["max_sessions"], "2", "{serving}");
    assert_eq!(serving["fields"]["addr"], served.addr.as_str(), "{serving}");
    std::fs::remove_dir_all(dir).ok();
}
