//! The transport under the gRPC service: the accept loop, connections and
//! their clocks, TLS, the open-file limit, and the admission of RPCs. What
//! a client sees when it hits each limit is in docs/reliability.md.

mod admission;
mod compression;
mod connection;
mod listener;
mod open_files;
mod throttle;
mod tls;

pub use admission::{AdmissionLayer, AdmissionLimits};
pub use compression::compress_answers_as_asked;
pub use connection::{ConnectionInfo, ConnectionState};
pub use listener::{ListenerConfig, incoming};
pub use open_files::{connection_budget, raise_to_hard_limit};
pub use tls::{TlsFiles, server_config};
