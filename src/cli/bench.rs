//! `skyhold bench`: load-test the control service over real gRPC on loopback
//! against the echo floor measured in the same run (see docs/benchmarks.md).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use skyhold_bench::mode::parse_modes;
use skyhold_bench::report::table;
use skyhold_bench::{BenchConfig, parse_view};
use skyhold_control::ControllerKind;

use super::CliResult;

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Runs to do, comma-separated, one after another: unary, stream, batch,
    /// formation, echo (the echo twin of each of those, run just before it),
    /// echo-unary, echo-stream, echo-batch, echo-formation, memory.
    #[arg(long, default_value = "echo,stream")]
    pub mode: String,
    /// Sessions per run [default: 1; batch, formation: --batch-size; memory: 100000].
    #[arg(long)]
    pub sessions: Option<usize>,
    /// Streams the stream mode spreads its sessions over [default: one per session].
    #[arg(long)]
    pub streams: Option<usize>,
    /// HTTP/2 connections the streams, calls and batches are spread over.
    #[arg(long, default_value_t = 1)]
    pub connections: usize,
    /// Steps per second per session (open loop); 0 runs closed loop, as fast as it goes.
    #[arg(long, default_value_t = 0.0)]
    pub rate: f64,
    /// Measured seconds per run.
    #[arg(long, default_value_t = 5.0)]
    pub duration: f64,
    /// Seconds of load before measuring starts.
    #[arg(long, default_value_t = 1.0)]
    pub warmup: f64,
    /// Controller of the sessions: composite, backstepping or cascade.
    #[arg(long, default_value = "composite")]
    pub controller: String,
    /// Preset the sessions start from.
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// Sessions per batch message in the batch mode.
    #[arg(long, default_value_t = 1000)]
    pub batch_size: usize,
    /// Response view the batch and echo-batch runs ask for: full, or
    /// commands (the surface commands and flags only, no estimates). The
    /// unary and stream runs always answer in full.
    #[arg(long, default_value = "full")]
    pub view: String,
    /// Target an external control server instead of starting one in-process
    /// (the echo floor still runs in-process, with a template response taken
    /// from that server; the memory mode needs the in-process server).
    #[arg(long)]
    pub address: Option<SocketAddr>,
    /// Keep the in-process control server's sessions in this directory (as
    /// `skyhold serve --state-dir`), to measure what durability costs;
    /// unset keeps them in memory. With it, `--mode memory` leaves its
    /// sessions there, for `skyhold serve --state-dir` to restore.
    #[arg(long)]
    pub state_dir: Option<PathBuf>,
    /// Keep them in this Redis instead (as `skyhold serve --state-url`).
    #[arg(long, conflicts_with = "state_dir")]
    pub state_url: Option<String>,
    /// Worker threads of the in-process servers, and the control server's
    /// batch threads (`--batch-threads` of `skyhold serve`).
    #[arg(long, default_value_t = 1)]
    pub server_threads: usize,
    /// Worker threads of the load generator.
    #[arg(long, default_value_t = 1)]
    pub client_threads: usize,
    /// Also write the records as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

fn seconds(flag: &str, value: f64) -> Result<Duration, String> {
    Duration::try_from_secs_f64(value)
        .map_err(|_| format!("{flag}: must be a non-negative number of seconds"))
}

impl BenchArgs {
    fn config(&self) -> Result<BenchConfig, String> {
        if !(self.rate >= 0.0 && self.rate.is_finite()) {
            return Err("--rate: must be 0 (closed loop) or a positive rate in Hz".into());
        }
        for (flag, value) in [
            ("--sessions", self.sessions),
            ("--streams", self.streams),
            ("--connections", Some(self.connections)),
            ("--batch-size", Some(self.batch_size)),
            ("--server-threads", Some(self.server_threads)),
            ("--client-threads", Some(self.client_threads)),
        ] {
            if value == Some(0) {
                return Err(format!("{flag}: must be at least 1"));
            }
        }
        let duration = seconds("--duration", self.duration)?;
        if duration.is_zero() {
            return Err("--duration: must be positive".into());
        }
        Ok(BenchConfig {
            modes: parse_modes(&self.mode)?,
            sessions: self.sessions,
            streams: self.streams,
            connections: self.connections,
            rate_hz: self.rate,
            duration,
            warmup: seconds("--warmup", self.warmup)?,
            controller: self
                .controller
                .parse::<ControllerKind>()
                .map_err(|e| format!("--controller: {e}"))?,
            preset: self.preset.clone(),
            batch_size: self.batch_size,
            view: parse_view(&self.view).map_err(|e| format!("--view: {e}"))?,
            address: self.address,
            state_dir: self.state_dir.clone(),
            state_url: self.state_url.clone(),
            server_threads: self.server_threads,
            client_threads: self.client_threads,
        })
    }
}

pub fn run(args: BenchArgs) -> CliResult {
    let config = args.config()?;
    let records = skyhold_bench::run(&config).map_err(|e| -> Box<dyn std::error::Error> { e })?;
    print!("{}", table(&records));
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&records)? + "\n")
            .map_err(|e| format!("--json {}: {e}", path.display()))?;
    }
    let failed = records.iter().any(|r| r.errors > 0);
    Ok(if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

#[cfg(test)]
mod tests {
    use skyhold_proto::ResponseView;

    use super::*;

    #[test]
    fn the_view_flag_takes_full_or_commands_and_names_itself_otherwise() {
        assert_eq!(parse_view("full"), Ok(ResponseView::Full));
        assert_eq!(parse_view("commands"), Ok(ResponseView::Commands));
        let err = parse_view("estimates").unwrap_err();
        assert!(err.contains("estimates"), "{err}");
    }
}
