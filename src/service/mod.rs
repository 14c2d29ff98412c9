//! The gRPC adapter: validate, convert, call the domain, convert back.

mod auth;
mod control_service;
pub mod convert;
pub mod server;
pub mod status;

pub use auth::Authenticator;
pub use control_service::{ControlService, MAX_BATCH_STEPS};
pub use server::{ServerOptions, serve, shutdown_signal};
