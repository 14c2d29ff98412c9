//! The gRPC adapter: convert, call the session layer, convert back.

mod auth;
mod concurrency;
mod connections;
mod control_service;
pub mod convert;
pub mod methods;
pub mod replica;
mod server;
pub mod status;
pub mod telemetry;
pub mod transport;

pub use auth::{Authenticator, TokenTable, caller_of};
pub use control_service::ControlService;
pub use server::{Listeners, ServeError, Serving, serve, shutdown_signal};
