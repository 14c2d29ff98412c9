//! The servers the bench runs in-process, on a runtime of their own whose
//! threads are named `sk-server-N` so their CPU time can be told apart.

use std::net::SocketAddr;
use std::time::Duration;

use tokio::net::TcpListener;
use tokio::runtime::Runtime;
use tokio::sync::oneshot;
use tonic::transport::Server;
use tonic::transport::server::TcpIncoming;

use super::BenchError;
use super::client::MAX_MESSAGE_BYTES;
use super::cpu::SERVER_THREAD;
use super::echo::{Echo, Templates};
use skyhold_proto::bench::v1::echo_service_server::EchoServiceServer;
use skyhold_server::ServerOptions;
use skyhold_server::service::serve;

/// A server runtime and the servers started on it; dropping it shuts them down.
pub struct InProcess {
    runtime: Runtime,
    /// Worker threads of the runtime, and the control server's batch threads.
    threads: usize,
    shutdowns: Vec<oneshot::Sender<()>>,
}

impl InProcess {
    pub fn new(threads: usize) -> std::io::Result<Self> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(threads.max(1))
            .thread_name_fn(|| {
                use std::sync::atomic::{AtomicUsize, Ordering};
                static NEXT: AtomicUsize = AtomicUsize::new(0);
                format!("{SERVER_THREAD}-{}", NEXT.fetch_add(1, Ordering::Relaxed))
            })
            .enable_all()
            .build()?;
        Ok(Self {
            runtime,
            threads: threads.max(1),
            shutdowns: Vec::new(),
        })
    }

    /// Binds with std so it works from within another runtime; the listener
    /// joins the server runtime in the task that serves it.
    fn bind() -> std::io::Result<(std::net::TcpListener, SocketAddr)> {
        let listener = std::net::TcpListener::bind("127.0.0.1:0")?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        Ok((listener, addr))
    }

    /// Starts the real control server (`skyhold::service::serve`, the same
    /// code as `skyhold serve`) with room for `max_sessions` sessions, its
    /// sessions in `state_dir`, or in the Redis at `state_url` (neither: in
    /// memory).
    pub fn start_control(
        &mut self,
        max_sessions: usize,
        state_dir: Option<std::path::PathBuf>,
        state_url: Option<String>,
    ) -> Result<SocketAddr, BenchError> {
        let (listener, addr) = Self::bind()?;
        let options = ServerOptions {
            max_sessions: max_sessions.max(ServerOptions::default().max_sessions),
            // A bench session may sit idle between runs; never evict it.
            session_ttl: None,
            max_message_size: MAX_MESSAGE_BYTES,
            state_dir,
            state_url,
            replica_name: Some("bench".into()),
            batch_threads: self.threads,
            ..ServerOptions::default()
        };
        let (tx, rx) = oneshot::channel::<()>();
        self.runtime.spawn(async move {
            let listener = match TcpListener::from_std(listener) {
                Ok(listener) => listener,
                Err(err) => return eprintln!("skyhold bench: control server failed: {err}"),
            };
            if let Err(err) = serve(options, listener, async {
                rx.await.ok();
            })
            .await
            {
                eprintln!("skyhold bench: control server failed: {err}");
            }
        });
        self.shutdowns.push(tx);
        Ok(addr)
    }

    /// Starts the echo floor answering with `templates`.
    pub fn start_echo(&mut self, templates: Templates) -> Result<SocketAddr, BenchError> {
        let (listener, addr) = Self::bind()?;
        let echo = EchoServiceServer::new(Echo::new(templates))
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES);
        let (tx, rx) = oneshot::channel::<()>();
        self.runtime.spawn(async move {
            let listener = match TcpListener::from_std(listener) {
                Ok(listener) => listener,
                Err(err) => return eprintln!("skyhold bench: echo server failed: {err}"),
            };
            let incoming = TcpIncoming::from(listener).with_nodelay(Some(true));
            let served = Server::builder()
                .add_service(echo)
                .serve_with_incoming_shutdown(incoming, async {
                    rx.await.ok();
                });
            if let Err(err) = served.await {
                eprintln!("skyhold bench: echo server failed: {err}");
            }
        });
        self.shutdowns.push(tx);
        Ok(addr)
    }
}

impl Drop for InProcess {
    fn drop(&mut self) {
        for tx in self.shutdowns.drain(..) {
            let _ = tx.send(());
        }
        // Give the servers a moment to close their connections cleanly.
        std::thread::sleep(Duration::from_millis(20));
    }
}
