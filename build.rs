//! Compiles `proto/` with protox (no system protoc) and tonic-prost-build.

use std::path::PathBuf;

const PROTOS: &[&str] = &[
    "proto/skyhold/v1/types.proto",
    "proto/skyhold/v1/config.proto",
    "proto/skyhold/v1/control_service.proto",
    "proto/skyhold/bench/v1/echo.proto",
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // tonic-prost-build does not emit these itself.
    for proto in PROTOS {
        println!("cargo:rerun-if-changed={proto}");
    }
    let out_dir = PathBuf::from(std::env::var("OUT_DIR")?);
    let descriptor_path = out_dir.join("skyhold_descriptor.bin");

    let fds = protox::compile(PROTOS, ["proto"])?;
    std::fs::write(&descriptor_path, prost::Message::encode_to_vec(&fds))?;
    tonic_prost_build::configure().compile_fds(fds)?;
    Ok(())
}
