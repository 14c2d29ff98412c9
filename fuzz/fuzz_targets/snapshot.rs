//! Any bytes, read as a stored checkpoint or snapshot state, its CBOR
//! payload, or a step-log record: refused with a reason, or a session that
//! re-encodes to itself and steps without a panic.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| skyhold_fuzz::snapshot(data));
