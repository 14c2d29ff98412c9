//! The gRPC server: ControlService with health, reflection, limits, TLS,
//! tokens, telemetry, gzip and a graceful shutdown.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;

use tokio::net::TcpListener;
use tonic::codec::CompressionEncoding::Gzip;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Server;
use tonic_health::ServingStatus;
use tower::ServiceBuilder;

use skyhold_proto::control_service_server::ControlServiceServer;

use super::auth::Authenticator;
use super::concurrency::ConcurrencyLimitLayer;
use super::connections;
use super::control_service::ControlService;
use super::methods::{Methods, SERVED};
use super::replica::ReplicaLayer;
use super::telemetry::TelemetryLayer;
use super::transport::{self, AdmissionLayer, AdmissionLimits, ListenerConfig, TlsFiles};
use crate::metrics::endpoint::Endpoint;
use crate::options::ServerOptions;
use crate::session::durability::{self, Backend, Journal, JournalConfig, Redb, RedisStore};
use crate::session::{SessionStore, StoreConfig, StoreObserver};

pub type ServeError = Box<dyn std::error::Error + Send + Sync>;

/// Where the server listens: gRPC, and the metrics endpoint if the caller
/// bound it (else `serve` binds `--metrics-addr` itself, when it is set).
pub struct Listeners {
    pub grpc: TcpListener,
    pub metrics: Option<TcpListener>,
}

impl From<TcpListener> for Listeners {
    fn from(grpc: TcpListener) -> Self {
        Self {
            grpc,
            metrics: None,
        }
    }
}

/// Serves on `listeners` until `shutdown` completes, then drains: health goes
/// NOT_SERVING, no new connection or stream is accepted, open streams may
/// finish within the grace period, and the future is `Ok`.
pub fn serve(
    options: ServerOptions,
    listeners: impl Into<Listeners>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Serving {
    serving(options, listeners.into(), Box::pin(shutdown))
}

/// The server as a boxed future. The whole server stack (tonic's, hyper's
/// and tower's generics, and the drop glue of every state the server can be
/// in) is compiled once, here, behind the box: a concrete future returned to
/// the crates that start a server would be compiled again in every one of
/// them, since release builds share no generic instances across crates
/// (measured on the `hardening_open_files` test binary: 66 s of CPU to
/// compile it before, 39 s after).
pub type Serving = Pin<Box<dyn Future<Output = Result<(), ServeError>> + Send>>;

// Never inlined: that would take the concrete future into the caller's crate.
#[inline(never)]
fn serving(
    options: ServerOptions,
    listeners: Listeners,
    shutdown: Pin<Box<dyn Future<Output = ()> + Send>>,
) -> Serving {
    Box::pin(serve_until(options, listeners, shutdown))
}

async fn serve_until(
    options: ServerOptions,
    listeners: Listeners,
    shutdown: Pin<Box<dyn Future<Output = ()> + Send>>,
) -> Result<(), ServeError> {
    let Listeners {
        grpc: listener,
        metrics: metrics_listener,
    } = listeners;
    let files = transport::raise_to_hard_limit();
    let max_connections = transport::connection_budget(options.max_connections, files);
    if max_connections < options.max_connections {
        tracing::warn!(
            max_connections,
            asked = options.max_connections,
            open_file_limit = files,
            "--max-connections lowered to what the open-file limit allows"
        );
    }
    let tls = match (&options.tls_cert, &options.tls_key) {
        (Some(cert), Some(key)) => Some(transport::server_config(TlsFiles {
            cert,
            key,
            client_ca: options.tls_client_ca.as_deref(),
        })?),
        _ => None,
    };
    let authenticator = Authenticator::from_options(&options)?;
    match (authenticator.is_enabled(), authenticator.token_count()) {
        (false, _) => {}
        (true, 0) => tracing::warn!(
            "bearer tokens required, and none is set: every ControlService call will be refused"
        ),
        (true, tokens) => tracing::info!(tokens, "bearer tokens required"),
    }
    let reloader = spawn_token_reloader(&authenticator)?;
    // Serves the metrics until this function returns.
    let endpoint = Endpoint::start(&options, metrics_listener).await?;
    let metrics = endpoint.metrics.clone();
    let store = Arc::new(open_store(&options, endpoint.observer())?);
    let evictor = store.spawn_evictor();

    let (health, health_service) = tonic_health::server::health_reporter();
    health
        .set_serving::<ControlServiceServer<ControlService>>()
        .await;
    let health_service = health_service.accept_compressed(Gzip).send_compressed(Gzip);

    // Both versions of reflection list every service served, themselves included.
    let reflection = || {
        SERVED.into_iter().fold(
            tonic_reflection::server::Builder::configure().include_reflection_service(false),
            |builder, set| builder.register_encoded_file_descriptor_set(set),
        )
    };
    let reflection_v1 = reflection()
        .build_v1()?
        .accept_compressed(Gzip)
        .send_compressed(Gzip);
    let reflection_v1alpha = reflection()
        .build_v1alpha()?
        .accept_compressed(Gzip)
        .send_compressed(Gzip);

    // gzip is taken when a client sends it, and sent back to a client that
    // sends it and accepts it (`transport::compress_answers_as_asked`). Tokens guard ControlService alone: health and reflection stay open.
    let control = InterceptedService::new(
        ControlServiceServer::new(ControlService::new(store.clone(), options.max_message_size))
            .max_decoding_message_size(options.max_message_size)
            .max_encoding_message_size(options.max_message_size)
            .accept_compressed(Gzip)
            .send_compressed(Gzip),
        authenticator,
    );

    let replica = options.replica()?;
    let replica_layer = ReplicaLayer::new(&replica)
        .map_err(|e| format!("replica name {replica:?} is no header value: {e}"))?;
    tracing::info!(replica, "answering as this replica");

    let methods = Arc::new(Methods::served());
    // Outermost the replica's name, on every response the layers make;
    // then the telemetry, so that every call is seen, shed ones too;
    // then the stream limits (an RPC is counted until its response ends),
    // then the limit on RPCs in their handlers; innermost, which answers
    // are compressed.
    let layers = ServiceBuilder::new()
        .layer(replica_layer)
        .layer(TelemetryLayer::new(methods.clone(), metrics.clone()))
        .layer(AdmissionLayer::new(AdmissionLimits {
            max_streams: options.max_streams,
            max_streams_per_connection: options.max_streams_per_connection,
        }))
        .layer(ConcurrencyLimitLayer::new(
            options.concurrency_limit,
            methods,
            metrics.clone(),
        ))
        .map_request(transport::compress_answers_as_asked)
        .into_inner();

    let (drain_tx, drain_rx) = tokio::sync::oneshot::channel::<()>();
    let incoming = connections::counted(
        transport::incoming(
            listener,
            ListenerConfig {
                max_connections,
                handshake_timeout: options.handshake_timeout,
                idle_timeout: options.idle_timeout,
                tls: tls.map(tokio_rustls::TlsAcceptor::from),
            },
        ),
        metrics.clone(),
    );
    // HTTP/2's own stream limit is a backstop above ours, so that a client
    // past --max-streams-per-connection hears RESOURCE_EXHAUSTED naming it
    // rather than waiting for a stream slot.
    let h2_streams =
        u32::try_from(options.max_streams_per_connection.saturating_mul(2)).unwrap_or(u32::MAX);
    let server = Server::builder()
        .timeout(options.request_timeout)
        .max_concurrent_streams(h2_streams)
        .http2_keepalive_interval(Some(options.keepalive_interval))
        .http2_keepalive_timeout(Some(options.keepalive_timeout))
        .layer(layers)
        .add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(control)
        .serve_with_incoming_shutdown(incoming, async {
            drain_rx.await.ok();
        });
    let mut server = std::pin::pin!(server);

    let result = tokio::select! {
        result = &mut server => result.map_err(ServeError::from),
        () = shutdown => {
            tracing::info!(grace_period = ?options.grace_period, "draining: NOT_SERVING, open streams may finish");
            health.set_not_serving::<ControlServiceServer<ControlService>>().await;
            health.set_service_status("", ServingStatus::NotServing).await;
            // Still serving (NOT_SERVING on health) until the drain delay ends,
            // then no new connection or call; open streams get the grace period.
            match tokio::time::timeout(options.drain_delay, &mut server).await {
                Ok(result) => result.map_err(ServeError::from),
                Err(_) => {
                    drain_tx.send(()).ok();
                    match tokio::time::timeout(options.grace_period, &mut server).await {
                        Ok(result) => result.map_err(ServeError::from),
                        Err(_) => {
                            tracing::warn!("grace period over: closing the streams still open");
                            Ok(())
                        }
                    }
                }
            }
        }
    };
    if let Some(evictor) = evictor {
        evictor.abort();
    }
    // Every session checkpointed and committed before the process ends.
    let closing = store.clone();
    tokio::task::spawn_blocking(move || closing.close())
        .await
        .map_err(ServeError::from)?;
    if let Some(reloader) = reloader {
        reloader.abort();
    }
    result
}

/// The session store the options ask for: shared with other replicas in
/// Redis (`--state-url`), in memory only (`--state-dir ''`), or over the
/// state directory, with every session stored there back.
fn open_store(
    options: &ServerOptions,
    observer: Arc<dyn StoreObserver>,
) -> Result<SessionStore, ServeError> {
    let config = StoreConfig {
        max_sessions: options.max_sessions,
        idle_ttl: options.session_ttl,
        checkpoint_every: options.checkpoint_every,
        batch_threads: options.batch_thread_count(),
    };
    let journal_config = JournalConfig {
        commit_interval: options.commit_interval,
        sync_commit: options.sync_commit,
    };
    if let Some(url) = &options.state_url {
        let shared = RedisStore::open(
            url,
            &options.replica()?,
            options.lease_ttl,
            options.session_ttl,
        )?;
        let journal = Journal::start(shared.clone(), journal_config, observer.clone())?;
        let store = SessionStore::shared(config, observer, journal, shared);
        tracing::info!(
            state = store.describe_state().unwrap_or_default(),
            "sessions in the shared state store: each is claimed when first asked for"
        );
        return Ok(store);
    }
    let Some(dir) = &options.state_dir else {
        tracing::info!("sessions in memory only (--state-dir ''): none outlives the process");
        return Ok(SessionStore::observed(config, observer));
    };
    let started = std::time::Instant::now();
    let backend: Arc<dyn Backend> = Arc::new(Redb::open(dir)?);
    let recovered = durability::recover(&*backend, backend.load()?)?;
    let sessions = recovered.len();
    let journal = Journal::start(backend, journal_config, observer.clone())?;
    let store = SessionStore::durable(config, observer, journal, recovered);
    tracing::info!(
        state = store.describe_state().unwrap_or_default(),
        sessions,
        restore_seconds = started.elapsed().as_secs_f64(),
        "sessions restored from the state store"
    );
    Ok(store)
}

/// Re-reads the tokens on every SIGHUP; a file that no longer reads keeps
/// the tokens in force (and says why).
#[cfg(unix)]
fn spawn_token_reloader(
    authenticator: &Authenticator,
) -> std::io::Result<Option<tokio::task::JoinHandle<()>>> {
    use tokio::signal::unix::{SignalKind, signal};
    if !authenticator.is_enabled() {
        return Ok(None);
    }
    let mut hangup = signal(SignalKind::hangup())?;
    let authenticator = authenticator.clone();
    Ok(Some(tokio::spawn(async move {
        while hangup.recv().await.is_some() {
            match authenticator.reload() {
                Ok(tokens) => tracing::info!(tokens, "SIGHUP: tokens read again"),
                Err(err) => {
                    tracing::error!(%err, "SIGHUP: tokens not read again; the previous ones stay")
                }
            }
        }
    })))
}

#[cfg(not(unix))]
fn spawn_token_reloader(_: &Authenticator) -> std::io::Result<Option<tokio::task::JoinHandle<()>>> {
    Ok(None)
}

/// A future that completes on the first SIGTERM or SIGINT. The handlers are
/// installed by this call (inside a runtime), so a signal that arrives any
/// time after it returns starts a graceful shutdown rather than killing the
/// process.
#[cfg(unix)]
pub fn shutdown_signal() -> std::io::Result<impl Future<Output = ()>> {
    use tokio::signal::unix::{SignalKind, signal};
    let mut terminate = signal(SignalKind::terminate())?;
    let mut interrupt = signal(SignalKind::interrupt())?;
    Ok(async move {
        tokio::select! {
            _ = terminate.recv() => tracing::info!("SIGTERM received"),
            _ = interrupt.recv() => tracing::info!("SIGINT received"),
        }
    })
}

#[cfg(not(unix))]
pub fn shutdown_signal() -> std::io::Result<impl Future<Output = ()>> {
    Ok(async {
        tokio::signal::ctrl_c().await.ok();
        tracing::info!("interrupt received");
    })
}
