//! Subcommands of the `skyhold` binary. Each returns the process exit code;
//! errors are printed by `main`.

pub mod bench;
pub mod health;
pub mod serve;
pub mod simulate;

/// Error type of the subcommands: anything printable.
pub type CliResult = Result<std::process::ExitCode, Box<dyn std::error::Error>>;
