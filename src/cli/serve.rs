//! `skyhold serve`: run the gRPC server.
//!
//! Each setting comes from, in order of precedence: its flag, its
//! `SKYHOLD_*` environment variable, the `--config` TOML file, the built-in
//! default. The settings, their names and defaults are defined once, in
//! `skyhold_server::options`; this file only turns them into flags.

use std::io::{IsTerminal, Write};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use clap::{Arg, ArgAction, ArgMatches, Command, FromArgMatches};
use skyhold_server::service::{Listeners, serve, shutdown_signal};
use skyhold_server::{LogFormat, ServerOptions};
use tracing_subscriber::filter::{EnvFilter, FilterExt, Targets, filter_fn};
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{Layer, Registry};

use super::CliResult;

/// The key of the `--config` flag (not a server setting: it names where they are).
const CONFIG: &str = "config";

/// The parsed command line: the file and every setting given as a flag or
/// in the environment, as text, in `ServerOptions::SPECS` order.
#[derive(Debug, Default, Clone)]
pub struct ServeArgs {
    pub config: Option<PathBuf>,
    pub given: Vec<(&'static str, String)>,
}

impl FromArgMatches for ServeArgs {
    fn from_arg_matches(matches: &ArgMatches) -> Result<Self, clap::Error> {
        let mut args = Self::default();
        args.update_from_arg_matches(matches)?;
        Ok(args)
    }

    fn update_from_arg_matches(&mut self, matches: &ArgMatches) -> Result<(), clap::Error> {
        if let Some(path) = matches.get_one::<PathBuf>(CONFIG) {
            self.config = Some(path.clone());
        }
        for spec in ServerOptions::SPECS {
            let value = if spec.is_flag {
                matches
                    .get_one::<bool>(spec.key)
                    .filter(|_| given(matches, spec.key))
                    .map(bool::to_string)
            } else {
                matches.get_one::<String>(spec.key).cloned()
            };
            if let Some(value) = value {
                self.given.retain(|(key, _)| *key != spec.key);
                self.given.push((spec.key, value));
            }
        }
        Ok(())
    }
}

fn given(matches: &ArgMatches, key: &str) -> bool {
    matches
        .value_source(key)
        .is_some_and(|s| s != clap::parser::ValueSource::DefaultValue)
}

impl clap::Args for ServeArgs {
    fn augment_args(cmd: Command) -> Command {
        let defaults = ServerOptions::default();
        let cmd = cmd.arg(
            Arg::new(CONFIG)
                .long(CONFIG)
                .env("SKYHOLD_CONFIG")
                .value_name("FILE")
                .value_parser(clap::value_parser!(PathBuf))
                .help(
                    "TOML file with any of the settings below (keys as the flags, with `_` \
                     for `-`; durations as strings like \"10m\")",
                ),
        );
        ServerOptions::SPECS.iter().fold(cmd, |cmd, spec| {
            let default = defaults
                .show(spec.key)
                .filter(|d| !d.is_empty())
                .unwrap_or_else(|| "none".into());
            let help = spec.help.lines().map(str::trim).collect::<Vec<_>>();
            let help = format!("{} [default: {default}]", help.join(" ").trim());
            let arg = Arg::new(spec.key)
                .long(spec.flag())
                .env(spec.env)
                .help(help);
            cmd.arg(if spec.is_flag {
                arg.action(ArgAction::SetTrue)
            } else {
                arg.value_name(spec.value_name)
            })
        })
    }

    fn augment_args_for_update(cmd: Command) -> Command {
        Self::augment_args(cmd)
    }
}

/// A TOML value as the text a flag would carry.
fn as_text(value: &toml::Value) -> String {
    match value {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn read_file(options: &mut ServerOptions, path: &Path) -> Result<(), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let table: toml::Table =
        toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    for (key, value) in &table {
        options
            .set(key, &as_text(value))
            .map_err(|e| format!("{}: {key}: {e}", path.display()))?;
    }
    Ok(())
}

impl ServeArgs {
    /// Layers flags and environment (already merged by clap) over the file
    /// over the defaults.
    pub fn resolve(&self) -> Result<ServerOptions, String> {
        let mut options = ServerOptions::default();
        if let Some(path) = &self.config {
            read_file(&mut options, path)?;
        }
        for (key, value) in &self.given {
            options
                .set(key, value)
                .map_err(|e| format!("--{}: {e}", key.replace('_', "-")))?;
        }
        options.validate()?;
        Ok(options)
    }
}

/// The target of the one event that goes to stdout: the listening line.
const LISTENING: &str = "skyhold::listening";

/// The log filter: `--log-level` (or its variable or file key) if set, else
/// `RUST_LOG`, else `info`.
fn log_filter(level: Option<&str>) -> Result<EnvFilter, String> {
    match level {
        Some(level) => EnvFilter::try_new(level).map_err(|e| format!("--log-level {level:?}: {e}")),
        None => match std::env::var(EnvFilter::DEFAULT_ENV) {
            Ok(directives) => EnvFilter::try_new(&directives)
                .map_err(|e| format!("{}={directives:?}: {e}", EnvFilter::DEFAULT_ENV)),
            Err(_) => Ok(EnvFilter::new("info")),
        },
    }
}

/// Log lines go to stderr, text or JSON. In JSON, the listening line on
/// stdout is a JSON object too (every line the server writes is then
/// JSON); in text it is written by `announce`.
fn init_logging(format: LogFormat, level: Option<&str>) -> Result<(), String> {
    let filter = log_filter(level)?.and(filter_fn(|m| m.target() != LISTENING));
    // Colours only for a person at a terminal, never into log files.
    let stderr = tracing_subscriber::fmt::layer()
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr);
    let (stderr, stdout): (Box<dyn Layer<Registry> + Send + Sync>, _) = match format {
        LogFormat::Text => (stderr.with_filter(filter).boxed(), None),
        LogFormat::Json => (
            stderr.json().with_filter(filter).boxed(),
            Some(
                tracing_subscriber::fmt::layer()
                    .json()
                    .with_writer(std::io::stdout)
                    .with_filter(Targets::new().with_target(LISTENING, tracing::Level::INFO)),
            ),
        ),
    };
    tracing_subscriber::registry()
        .with(stderr)
        .with(stdout)
        .try_init()
        .map_err(|e| e.to_string())
}

/// The one line on stdout, flushed: tests and clients wait for it to learn
/// the port. `skyhold listening on ADDR`, or under JSON logs the same
/// message as a JSON object whose fields carry `addr` and `metrics_addr`.
fn announce(
    format: LogFormat,
    addr: SocketAddr,
    metrics: Option<SocketAddr>,
) -> std::io::Result<()> {
    match format {
        LogFormat::Text => {
            let mut stdout = std::io::stdout().lock();
            writeln!(stdout, "skyhold listening on {addr}")?;
            stdout.flush()
        }
        LogFormat::Json => {
            let metrics_addr = metrics.map(|a| a.to_string()).unwrap_or_default();
            tracing::info!(target: LISTENING, %addr, %metrics_addr, "skyhold listening on {addr}");
            std::io::stdout().flush()
        }
    }
}

/// How long the process waits, after every session is committed, for
/// blocking work that no request awaits any more.
const SHUTDOWN_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(1);

pub fn run(args: ServeArgs) -> CliResult {
    let options = args.resolve()?;
    init_logging(options.log_format, options.log_level.as_deref())?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let served = runtime.block_on(async {
        let bind = |addr: SocketAddr, what: &'static str| async move {
            tokio::net::TcpListener::bind(addr)
                .await
                .map_err(|e| format!("cannot listen on {addr} ({what}): {e}"))
        };
        let grpc = bind(options.addr, "--addr").await?;
        let metrics = match options.metrics_addr {
            Some(addr) => Some(bind(addr, "--metrics-addr").await?),
            None => None,
        };
        let local = grpc.local_addr()?;
        let metrics_local = metrics.as_ref().map(|l| l.local_addr()).transpose()?;
        let shutdown = shutdown_signal()?;
        announce(options.log_format, local, metrics_local)?;
        // The settings as served: with the ports a port 0 picked.
        let options = ServerOptions {
            addr: local,
            metrics_addr: metrics_local,
            ..options
        };
        options.log("serving");
        serve(options, Listeners { grpc, metrics }, shutdown)
            .await
            .map_err(|e| e as Box<dyn std::error::Error>)?;
        tracing::info!("stopped");
        Ok::<_, Box<dyn std::error::Error>>(())
    });
    // Every session is committed once `serve` returns; blocking work still
    // running then has no one waiting for it, and dropping the runtime
    // would wait for it without bound, past the engines' stop timeout.
    runtime.shutdown_timeout(SHUTDOWN_TIMEOUT);
    served?;
    Ok(std::process::ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use clap::Parser;

    use super::*;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        serve: ServeArgs,
    }

    fn parse(argv: &[&str]) -> ServeArgs {
        Cli::try_parse_from(std::iter::once("serve").chain(argv.iter().copied()))
            .unwrap()
            .serve
    }

    #[test]
    fn flags_win_over_the_file_which_wins_over_defaults() {
        let dir = std::env::temp_dir().join(format!("skyhold-serve-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("serve.toml");
        std::fs::write(
            &path,
            "addr = \"127.0.0.1:7000\"\nmax_sessions = 5\nsession_ttl = \"0\"\nlog_format = \"json\"\n",
        )
        .unwrap();
        let config = path.to_str().unwrap();
        let options = parse(&["--config", config, "--max-sessions", "9"])
            .resolve()
            .unwrap();
        assert_eq!(options.addr, "127.0.0.1:7000".parse().unwrap());
        assert_eq!(options.max_sessions, 9);
        assert_eq!(options.session_ttl, None);
        assert_eq!(options.log_format, LogFormat::Json);
        assert_eq!(options.grace_period, ServerOptions::default().grace_period);

        std::fs::write(&path, "adress = \"127.0.0.1:7000\"\n").unwrap();
        let err = parse(&["--config", config]).resolve().unwrap_err();
        assert!(err.contains("adress"), "{err}");
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn defaults_need_no_setup() {
        assert_eq!(parse(&[]).resolve().unwrap(), ServerOptions::default());
        let options = parse(&["--grace-period", "250ms"]).resolve().unwrap();
        assert_eq!(options.grace_period, Duration::from_millis(250));
        assert!(parse(&["--max-sessions", "0"]).resolve().is_err());
    }

    #[test]
    fn every_setting_is_a_flag_whose_help_shows_its_default() {
        use clap::CommandFactory;
        let help = Cli::command().render_long_help().to_string();
        for spec in ServerOptions::SPECS {
            assert!(help.contains(&format!("--{}", spec.flag())), "{}", spec.key);
        }
        assert!(help.contains("[default: 10m]"), "{help}");
    }
}
