//! skyhold: control as a service for fixed-wing drones.
//!
//! `control` and `sim` are the domain and know nothing of gRPC; `session`
//! holds controller sessions; `service` is the thin gRPC adapter over them.

pub mod bench;
pub mod cli;
pub mod control;
pub mod error;
pub mod service;
pub mod session;
pub mod sim;

pub use error::{Error, FieldViolation, Result};

/// Code generated from `proto/`: the module tree mirrors the proto packages
/// (`skyhold.v1` is `proto::v1`, re-exported here for brevity).
pub mod proto {
    #![allow(clippy::all, clippy::pedantic)]

    pub mod v1 {
        tonic::include_proto!("skyhold.v1");
    }

    /// The bench-only echo service (the transport floor of `skyhold bench`).
    pub mod bench {
        pub mod v1 {
            tonic::include_proto!("skyhold.bench.v1");
        }
    }

    pub use v1::*;

    /// Encoded descriptor set of every proto file, for server reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] =
        tonic::include_file_descriptor_set!("skyhold_descriptor");
}
