//! Helpers shared by the service tests: a real server on an ephemeral
//! loopback port, clients for it, and deterministic step requests.
#![allow(dead_code)] // each test crate uses a different subset

pub mod certs;
pub mod h2;
pub mod logs;
pub mod prometheus;
pub mod raw;
pub mod redis;
pub mod served;

use std::net::SocketAddr;
use std::time::Duration;

use skyhold_proto as proto;
use skyhold_proto::control_service_client::ControlServiceClient;
use skyhold_server::ServerOptions;
use skyhold_server::service::{Listeners, serve};
use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use tonic::transport::Channel;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;
use tonic_health::pb::{HealthCheckRequest, HealthCheckResponse};
use tonic_types::StatusExt;

/// A server running in this process on 127.0.0.1:0.
pub struct TestServer {
    pub addr: SocketAddr,
    /// The metrics endpoint, for a server started `with_metrics`.
    pub metrics_addr: Option<SocketAddr>,
    stop: Option<oneshot::Sender<()>>,
    task: JoinHandle<()>,
}

impl TestServer {
    pub async fn start() -> Self {
        Self::with_options(ServerOptions::default()).await
    }

    pub async fn with_options(options: ServerOptions) -> Self {
        Self::serve(options, false).await
    }

    /// A server with its metrics endpoint on another free loopback port.
    pub async fn with_metrics(options: ServerOptions) -> Self {
        Self::serve(options, true).await
    }

    /// Serves `options`; a server left with the default state directory
    /// keeps its sessions in memory instead (tests run at once must not
    /// share one): a test of durability names its own directory.
    async fn serve(mut options: ServerOptions, metrics: bool) -> Self {
        if options.state_dir == ServerOptions::default().state_dir {
            options.state_dir = None;
        }
        let bind = || tokio::net::TcpListener::bind("127.0.0.1:0");
        let grpc = bind().await.expect("bind loopback");
        let metrics = match metrics {
            true => Some(bind().await.expect("bind loopback")),
            false => None,
        };
        let addr = grpc.local_addr().unwrap();
        let metrics_addr = metrics.as_ref().map(|l| l.local_addr().unwrap());
        let (stop, stopped) = oneshot::channel::<()>();
        let task = tokio::spawn(async move {
            serve(options, Listeners { grpc, metrics }, async {
                stopped.await.ok();
            })
            .await
            .expect("server runs");
        });
        Self {
            addr,
            metrics_addr,
            stop: Some(stop),
            task,
        }
    }

    /// One scrape of the metrics endpoint (blocking: call it off the runtime
    /// or with a multi-threaded one).
    pub async fn scrape(&self) -> prometheus::Scrape {
        let addr = self.metrics_addr.expect("a server started with_metrics");
        tokio::task::spawn_blocking(move || prometheus::scrape(addr))
            .await
            .unwrap()
    }

    pub async fn channel(&self) -> Channel {
        tonic::transport::Endpoint::from_shared(format!("http://{}", self.addr))
            .unwrap()
            .connect_timeout(Duration::from_secs(5))
            .connect()
            .await
            .expect("connect to the test server")
    }

    /// A client whose calls carry `authorization: Bearer <token>`.
    pub async fn client_with_token(
        &self,
        token: &str,
    ) -> ControlServiceClient<tonic::service::interceptor::InterceptedService<Channel, BearerToken>>
    {
        ControlServiceClient::with_interceptor(self.channel().await, BearerToken::new(token))
    }

    pub async fn client(&self) -> ControlServiceClient<Channel> {
        ControlServiceClient::new(self.channel().await)
    }

    /// Signals shutdown and waits for the server to finish draining.
    pub async fn stop(mut self) {
        if let Some(stop) = self.stop.take() {
            stop.send(()).ok();
        }
        (&mut self.task).await.expect("server task");
    }
}

impl Drop for TestServer {
    fn drop(&mut self) {
        self.task.abort();
    }
}

/// Adds `authorization: Bearer <token>` to every call.
#[derive(Clone)]
pub struct BearerToken(tonic::metadata::MetadataValue<tonic::metadata::Ascii>);

impl BearerToken {
    pub fn new(token: &str) -> Self {
        Self(format!("Bearer {token}").parse().expect("ASCII token"))
    }
}

impl tonic::service::Interceptor for BearerToken {
    fn call(
        &mut self,
        mut request: tonic::Request<()>,
    ) -> Result<tonic::Request<()>, tonic::Status> {
        request
            .metadata_mut()
            .insert("authorization", self.0.clone());
        Ok(request)
    }
}

pub fn create_request(id: &str, kind: proto::ControllerKind) -> proto::CreateSessionRequest {
    proto::CreateSessionRequest {
        session_id: id.to_owned(),
        kind: kind as i32,
        preset: String::new(),
        config: None,
        airframe: None,
    }
}

pub async fn create(
    client: &mut ControlServiceClient<Channel>,
    id: &str,
    kind: proto::ControllerKind,
) -> proto::SessionInfo {
    client
        .create_session(create_request(id, kind))
        .await
        .expect("create session")
        .into_inner()
        .session
        .unwrap()
}

/// Step `k` (1-based) of a deterministic flight: a slow roll-pitch-yaw
/// manoeuvre measured with a small offset, with gyro and airspeed.
pub fn step_request(session_id: &str, k: u64) -> proto::StepRequest {
    let t = k as f64 * 0.01;
    proto::StepRequest {
        session_id: session_id.to_owned(),
        sequence: k,
        dt: 0.01,
        attitude: Some(proto::Attitude {
            roll: 0.15 * (0.7 * t).sin(),
            pitch: 0.05 + 0.04 * (0.5 * t).cos(),
            yaw: 0.1 * (0.3 * t).sin(),
        }),
        gyro: Some(proto::BodyRates {
            p: 0.105 * (0.7 * t).cos(),
            q: -0.02 * (0.5 * t).sin(),
            r: 0.03 * (0.3 * t).cos(),
        }),
        airspeed: Some(25.0),
        reference: Some(proto::Attitude {
            roll: 0.2,
            pitch: 0.08,
            yaw: 0.1,
        }),
        reference_rates: None,
        previous_sequence: 0,
    }
}

/// A response with the fields that are not part of the step (and so may
/// differ between runs) cleared: the compute time, and how far the state
/// store had committed.
pub fn comparable(mut response: proto::StepResponse) -> proto::StepResponse {
    response.compute_time_ns = 0;
    response.durable_sequence = None;
    response
}

/// The fields named by an INVALID_ARGUMENT status's `BadRequest` details.
pub fn violated_fields(status: &tonic::Status) -> Vec<String> {
    status
        .get_error_details()
        .bad_request()
        .map(|b| b.field_violations.iter().map(|v| v.field.clone()).collect())
        .unwrap_or_default()
}

pub fn stream_step(step: proto::StepRequest) -> proto::StepStreamRequest {
    proto::StepStreamRequest { step: Some(step) }
}

/// The `SessionInfo` of an existing session.
pub async fn session_info(
    client: &mut ControlServiceClient<Channel>,
    id: &str,
) -> proto::SessionInfo {
    client
        .get_session(proto::GetSessionRequest {
            session_id: id.to_owned(),
        })
        .await
        .expect("session exists")
        .into_inner()
        .session
        .expect("session info")
}

/// Starts `command` (a `skyhold serve --addr 127.0.0.1:0 ...`, possibly
/// wrapped) with its stdout piped, and reads the address from its
/// listening line.
pub fn spawn_listening(command: &mut std::process::Command) -> (std::process::Child, String) {
    use std::io::BufRead;
    served::in_memory_unless_told(command);
    let mut child = command
        .env_remove("SKYHOLD_CONFIG")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("start skyhold serve");
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .expect("read the listening line");
    (child, served::parse_listening(&line).addr.to_string())
}

/// Steps `id` and `twin` with the same requests `ks` and asserts the answers
/// are the same bits (the session ids aside).
pub async fn assert_steps_like_twin(
    client: &mut ControlServiceClient<Channel>,
    id: &str,
    twin: &str,
    ks: impl IntoIterator<Item = u64>,
) {
    for k in ks {
        let mut a = comparable(client.step(step_request(id, k)).await.unwrap().into_inner());
        let b = comparable(
            client
                .step(step_request(twin, k))
                .await
                .unwrap()
                .into_inner(),
        );
        a.session_id.clone_from(&b.session_id);
        assert_eq!(a, b, "{id} against {twin}, step {k}");
    }
}

/// A batch of `steps` in the full view, answered.
pub async fn step_batch(
    client: &mut ControlServiceClient<Channel>,
    steps: Vec<proto::StepRequest>,
) -> proto::StepBatchResponse {
    client
        .step_batch(proto::StepBatchRequest {
            steps,
            ..Default::default()
        })
        .await
        .expect("the batch is answered")
        .into_inner()
}

/// What health answers for `service` (`""`: the server as a whole).
pub async fn health_status(channel: Channel, service: &str) -> ServingStatus {
    HealthClient::new(channel)
        .check(HealthCheckRequest {
            service: service.to_owned(),
        })
        .await
        .expect("health answers")
        .into_inner()
        .status()
}

/// A health watch of the server as a whole, past its first answer (SERVING).
pub async fn watch_health(channel: Channel) -> tonic::Streaming<HealthCheckResponse> {
    let mut watch = HealthClient::new(channel)
        .watch(HealthCheckRequest::default())
        .await
        .expect("health watch")
        .into_inner();
    let first = watch.message().await.unwrap().expect("a first answer");
    assert_eq!(first.status(), ServingStatus::Serving);
    watch
}
