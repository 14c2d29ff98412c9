//! A deliberate panic inside a step, so that tests can prove a panic is
//! contained (tests/service/fault_panics.rs). Off unless a process turns it
//! on through this library's API: no flag, setting or request reaches it.
//! It is a switch rather than a cargo feature so that the test build and
//! `cargo build` compile the same server, and the binary the docs' `cargo
//! run` builds is the one the tests already built.

use std::sync::atomic::{AtomicBool, Ordering};

/// Once on, a valid step numbered `FAULT_INJECTION_SEQUENCE` of a session
/// whose id starts with `FAULT_INJECTION_PANIC` panics inside the store's lock.
pub const FAULT_INJECTION_PANIC: &str = "fault-injection-panic";
pub const FAULT_INJECTION_SEQUENCE: u64 = 13;

static ENABLED: AtomicBool = AtomicBool::new(false);

/// Turns the injected panic on for the rest of this process.
pub fn enable_fault_injection() {
    ENABLED.store(true, Ordering::Relaxed);
}

pub(super) fn inject(id: &str, sequence: u64) {
    if ENABLED.load(Ordering::Relaxed)
        && sequence == FAULT_INJECTION_SEQUENCE
        && id.starts_with(FAULT_INJECTION_PANIC)
    {
        panic!("fault injection: step {sequence} of session {id}");
    }
}
