//! Compiles `proto/` (at the workspace root) with protox (no system protoc)
//! and tonic-prost-build, and writes two descriptor sets: every file (for
//! the bench's echo service) and the served contract alone (for reflection,
//! which must list only what the server answers).

use std::path::PathBuf;

/// The contract the server serves.
const SERVED: &[&str] = &[
    "skyhold/v1/types.proto",
    "skyhold/v1/config.proto",
    "skyhold/v1/formation.proto",
    "skyhold/v1/control_service.proto",
];
/// Bench-only: the echo service, the transport floor of `skyhold bench`.
const BENCH: &[&str] = &["skyhold/bench/v1/echo.proto"];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR")?).join("../../proto");
    // tonic-prost-build does not emit these itself.
    for proto in SERVED.iter().chain(BENCH) {
        println!("cargo:rerun-if-changed={}", root.join(proto).display());
    }
    let out_dir = PathBuf::from(std::env::var("OUT_DIR")?);

    let served = protox::compile(SERVED, [&root])?;
    std::fs::write(
        out_dir.join("skyhold_v1_descriptor.bin"),
        prost::Message::encode_to_vec(&served),
    )?;
    let all = protox::compile(SERVED.iter().chain(BENCH), [&root])?;
    // Every service decodes with `codec::ProtoCodec` (a request that does
    // not decode is INVALID_ARGUMENT rather than INTERNAL).
    tonic_prost_build::configure()
        .codec_path("crate::codec::ProtoCodec")
        .compile_fds(all)?;
    Ok(())
}
