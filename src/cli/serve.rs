//! `skyhold serve`: run the gRPC server.
//!
//! Each setting comes from, in order of precedence: its flag, its
//! `SKYHOLD_*` environment variable, the `--config` TOML file, the built-in
//! default (shown in `--help`).

use std::io::{IsTerminal, Write};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use serde::Deserialize;

use super::CliResult;
use crate::service::{ServerOptions, serve, shutdown_signal};

pub const DEFAULT_ADDR: &str = "127.0.0.1:50051";

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line, for log collectors.
    Json,
}

#[derive(clap::Args, Debug, Default)]
pub struct ServeArgs {
    /// TOML file with any of the settings below (keys as the flags, with `_`
    /// for `-`; durations as strings like "10m").
    #[arg(long, env = "SKYHOLD_CONFIG", value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Address to listen on, HOST:PORT; port 0 picks a free port [default: 127.0.0.1:50051].
    #[arg(long, env = "SKYHOLD_ADDR", value_name = "HOST:PORT")]
    pub addr: Option<SocketAddr>,
    /// Most sessions held at once; creating more is RESOURCE_EXHAUSTED [default: 100000].
    #[arg(long, env = "SKYHOLD_MAX_SESSIONS", value_name = "N")]
    pub max_sessions: Option<usize>,
    /// Evict sessions without any RPC for this long; 0 never evicts [default: 10m].
    #[arg(long, env = "SKYHOLD_SESSION_TTL", value_name = "DURATION", value_parser = parse_duration)]
    pub session_ttl: Option<Duration>,
    /// Longest a unary RPC may run; streams are not limited by it [default: 10s].
    #[arg(long, env = "SKYHOLD_REQUEST_TIMEOUT", value_name = "DURATION", value_parser = parse_duration)]
    pub request_timeout: Option<Duration>,
    /// RPCs handled at once; more are shed with RESOURCE_EXHAUSTED [default: 1024].
    #[arg(long, env = "SKYHOLD_CONCURRENCY_LIMIT", value_name = "N")]
    pub concurrency_limit: Option<usize>,
    /// Largest message received or sent, bytes [default: 16777216].
    #[arg(long, env = "SKYHOLD_MAX_MESSAGE_SIZE", value_name = "BYTES")]
    pub max_message_size: Option<usize>,
    /// How long open streams may go on after SIGTERM or SIGINT [default: 10s].
    #[arg(long, env = "SKYHOLD_GRACE_PERIOD", value_name = "DURATION", value_parser = parse_duration)]
    pub grace_period: Option<Duration>,
    /// After SIGTERM or SIGINT, keep accepting calls this long with health
    /// NOT_SERVING before refusing connections [default: 0s].
    #[arg(long, env = "SKYHOLD_DRAIN_DELAY", value_name = "DURATION", value_parser = parse_duration)]
    pub drain_delay: Option<Duration>,
    /// Log line format, on stderr [default: text].
    #[arg(long, env = "SKYHOLD_LOG_FORMAT", value_enum)]
    pub log_format: Option<LogFormat>,
    /// Log filter: a level (error, warn, info, debug, trace) or directives
    /// such as "info,skyhold=debug" [default: info].
    #[arg(long, env = "SKYHOLD_LOG_LEVEL", value_name = "FILTER")]
    pub log_level: Option<String>,
}

/// The `--config` file: every key optional.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSettings {
    addr: Option<SocketAddr>,
    max_sessions: Option<usize>,
    session_ttl: Option<String>,
    request_timeout: Option<String>,
    concurrency_limit: Option<usize>,
    max_message_size: Option<usize>,
    grace_period: Option<String>,
    drain_delay: Option<String>,
    log_format: Option<LogFormat>,
    log_level: Option<String>,
}

/// The resolved settings of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub addr: SocketAddr,
    pub server: ServerOptions,
    pub log_format: LogFormat,
    pub log_level: String,
}

/// `90`, `250ms`, `30s`, `10m`, `2h` (a bare number is seconds).
pub fn parse_duration(text: &str) -> Result<Duration, String> {
    let text = text.trim();
    let split = text
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(text.len());
    let (number, unit) = text.split_at(split);
    let value: f64 = number
        .parse()
        .map_err(|_| format!("{text:?} is not a duration like 30s, 10m or 250ms"))?;
    let seconds = match unit.trim() {
        "" | "s" => value,
        "ms" => value / 1e3,
        "m" | "min" => value * 60.0,
        "h" => value * 3600.0,
        other => {
            return Err(format!(
                "unknown duration unit {other:?} (use ms, s, m or h)"
            ));
        }
    };
    Duration::try_from_secs_f64(seconds).map_err(|e| format!("{text:?}: {e}"))
}

fn file_duration(key: &str, value: Option<String>) -> Result<Option<Duration>, String> {
    value
        .map(|v| parse_duration(&v).map_err(|e| format!("{key}: {e}")))
        .transpose()
}

/// Zero means "never" for the TTL.
fn ttl(duration: Duration) -> Option<Duration> {
    (!duration.is_zero()).then_some(duration)
}

impl ServeArgs {
    /// Layers flags and environment (already merged by clap) over the file
    /// over the defaults.
    pub fn resolve(self) -> Result<Settings, String> {
        let file = match &self.config {
            None => FileSettings::default(),
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .map_err(|e| format!("{}: {e}", path.display()))?;
                toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?
            }
        };
        let defaults = ServerOptions::default();
        let file_ttl = file_duration("session_ttl", file.session_ttl)?;
        let server = ServerOptions {
            max_sessions: self
                .max_sessions
                .or(file.max_sessions)
                .unwrap_or(defaults.max_sessions),
            session_ttl: match self.session_ttl.or(file_ttl) {
                Some(d) => ttl(d),
                None => defaults.session_ttl,
            },
            request_timeout: self
                .request_timeout
                .or(file_duration("request_timeout", file.request_timeout)?)
                .unwrap_or(defaults.request_timeout),
            concurrency_limit: self
                .concurrency_limit
                .or(file.concurrency_limit)
                .unwrap_or(defaults.concurrency_limit),
            max_message_size: self
                .max_message_size
                .or(file.max_message_size)
                .unwrap_or(defaults.max_message_size),
            grace_period: self
                .grace_period
                .or(file_duration("grace_period", file.grace_period)?)
                .unwrap_or(defaults.grace_period),
            drain_delay: self
                .drain_delay
                .or(file_duration("drain_delay", file.drain_delay)?)
                .unwrap_or(defaults.drain_delay),
            ..defaults
        };
        if server.max_sessions == 0 || server.concurrency_limit == 0 || server.max_message_size == 0
        {
            return Err(
                "max-sessions, concurrency-limit and max-message-size must be at least 1".into(),
            );
        }
        if server.request_timeout.is_zero() {
            return Err("request-timeout must be positive".into());
        }
        Ok(Settings {
            addr: self
                .addr
                .or(file.addr)
                .unwrap_or_else(|| DEFAULT_ADDR.parse().expect("valid default address")),
            server,
            log_format: self
                .log_format
                .or(file.log_format)
                .unwrap_or(LogFormat::Text),
            log_level: self
                .log_level
                .or(file.log_level)
                .unwrap_or_else(|| "info".into()),
        })
    }
}

fn init_logging(format: LogFormat, filter: &str) -> Result<(), String> {
    let filter = tracing_subscriber::EnvFilter::try_new(filter)
        .map_err(|e| format!("--log-level {filter:?}: {e}"))?;
    // Colours only for a person at a terminal, never into log files.
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr);
    let result = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().try_init(),
    };
    result.map_err(|e| e.to_string())
}

pub fn run(args: ServeArgs) -> CliResult {
    let settings = args.resolve()?;
    init_logging(settings.log_format, &settings.log_level)?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(settings.addr)
            .await
            .map_err(|e| format!("cannot listen on {}: {e}", settings.addr))?;
        let local = listener.local_addr()?;
        let shutdown = shutdown_signal()?;
        // The one line on stdout: tests and clients wait for it to know the port.
        let mut stdout = std::io::stdout().lock();
        writeln!(stdout, "skyhold listening on {local}")?;
        stdout.flush()?;
        drop(stdout);
        tracing::info!(addr = %local, options = ?settings.server, "serving");
        serve(settings.server, listener, shutdown)
            .await
            .map_err(|e| e as Box<dyn std::error::Error>)?;
        tracing::info!("stopped");
        Ok::<_, Box<dyn std::error::Error>>(())
    })?;
    Ok(std::process::ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations() {
        assert_eq!(parse_duration("90"), Ok(Duration::from_secs(90)));
        assert_eq!(parse_duration("250ms"), Ok(Duration::from_millis(250)));
        assert_eq!(parse_duration("10m"), Ok(Duration::from_secs(600)));
        assert_eq!(parse_duration("1.5s"), Ok(Duration::from_millis(1500)));
        assert!(parse_duration("10 parsecs").is_err());
        assert!(parse_duration("").is_err());
    }

    #[test]
    fn flags_win_over_the_file_which_wins_over_defaults() {
        let dir = std::env::temp_dir().join(format!("skyhold-serve-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("serve.toml");
        std::fs::write(&path, "addr = \"127.0.0.1:7000\"\nmax_sessions = 5\nsession_ttl = \"0\"\nlog_format = \"json\"\n")
            .unwrap();
        let args = ServeArgs {
            config: Some(path.clone()),
            max_sessions: Some(9),
            ..ServeArgs::default()
        };
        let settings = args.resolve().unwrap();
        assert_eq!(settings.addr, "127.0.0.1:7000".parse().unwrap());
        assert_eq!(settings.server.max_sessions, 9);
        assert_eq!(settings.server.session_ttl, None);
        assert_eq!(settings.log_format, LogFormat::Json);
        assert_eq!(
            settings.server.grace_period,
            ServerOptions::default().grace_period
        );

        std::fs::write(&path, "adress = \"127.0.0.1:7000\"\n").unwrap();
        let args = ServeArgs {
            config: Some(path),
            ..ServeArgs::default()
        };
        assert!(args.resolve().unwrap_err().contains("adress"));
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn defaults_need_no_setup() {
        let settings = ServeArgs::default().resolve().unwrap();
        assert_eq!(settings.addr.to_string(), DEFAULT_ADDR);
        assert_eq!(settings.server, ServerOptions::default());
        assert_eq!(settings.log_level, "info");
    }
}
