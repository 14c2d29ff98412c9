//! The service's tests against a real server on an ephemeral loopback port
//! (in-process, or the built binary), one module per concern. They share
//! one test binary so that the tonic clients and helpers are compiled once;
//! tests that change the process (its open-file limit, its allocator) or
//! depend on timing under a quiet machine keep binaries of their own.

#[path = "../common/mod.rs"]
mod common;

mod airframe;
mod auth_tokens;
mod batch_view;
mod discovery;
mod durable_state;
mod errors;
mod fault_panics;
mod formation;
mod fuzz_corpus;
mod hardening_messages;
mod hardening_requests;
mod indi;
mod lifecycle;
mod metrics;
mod replica;
mod serve_logs;
mod shared_state;
mod shutdown;
mod snapshots;
mod steps;
mod tls;
