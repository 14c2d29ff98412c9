//! The server's settings, defined once.
//!
//! `server_options!` below is the single list of every setting: its name,
//! type, default, environment variable and help. From it come the
//! `ServerOptions` struct and its `Default`, the `--flag`s of `skyhold
//! serve` and their help text (`SPECS`), the keys of its `--config` TOML
//! file, and the parsing of all three (`ServerOptions::set`), so a default
//! or a name written here is the one every surface shows.

use std::fmt;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

/// One setting, as the command line, the environment and the file name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OptionSpec {
    /// The field and TOML key (`max_sessions`); the flag is the same with
    /// dashes (`--max-sessions`).
    pub key: &'static str,
    pub env: &'static str,
    pub value_name: &'static str,
    pub help: &'static str,
    /// A switch: `--flag` alone means true.
    pub is_flag: bool,
}

impl OptionSpec {
    pub fn flag(&self) -> String {
        self.key.replace('_', "-")
    }
}

/// A setting's value type: parsed from text (flag, environment variable, or
/// a TOML value written as text) and shown as text (help, logs).
pub trait OptionValue: Sized {
    const IS_FLAG: bool = false;
    fn parse(text: &str) -> Result<Self, String>;
    fn show(&self) -> String;
}

macro_rules! plain_option {
    ($($ty:ty),*) => {$(
        impl OptionValue for $ty {
            fn parse(text: &str) -> Result<Self, String> {
                text.trim().parse().map_err(|e| format!("{text:?}: {e}"))
            }
            fn show(&self) -> String {
                self.to_string()
            }
        }
    )*};
}
plain_option!(usize, u64, SocketAddr);

impl OptionValue for String {
    fn parse(text: &str) -> Result<Self, String> {
        Ok(text.to_owned())
    }
    fn show(&self) -> String {
        self.clone()
    }
}

impl OptionValue for bool {
    const IS_FLAG: bool = true;
    fn parse(text: &str) -> Result<Self, String> {
        match text.trim() {
            "true" | "1" | "yes" | "on" => Ok(true),
            "false" | "0" | "no" | "off" => Ok(false),
            other => Err(format!("{other:?} is not true or false")),
        }
    }
    fn show(&self) -> String {
        self.to_string()
    }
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

/// The shortest exact form `parse_duration` reads back: `10m`, `30s`, `250ms`.
pub fn format_duration(d: Duration) -> String {
    let ms = d.as_millis();
    if !d.subsec_nanos().is_multiple_of(1_000_000) {
        format!("{}s", d.as_secs_f64())
    } else if ms.is_multiple_of(3_600_000) && ms > 0 {
        format!("{}h", ms / 3_600_000)
    } else if ms.is_multiple_of(60_000) && ms > 0 {
        format!("{}m", ms / 60_000)
    } else if ms.is_multiple_of(1000) {
        format!("{}s", ms / 1000)
    } else {
        format!("{ms}ms")
    }
}

impl OptionValue for Duration {
    fn parse(text: &str) -> Result<Self, String> {
        parse_duration(text)
    }
    fn show(&self) -> String {
        format_duration(*self)
    }
}

/// A duration where zero means "never".
impl OptionValue for Option<Duration> {
    fn parse(text: &str) -> Result<Self, String> {
        parse_duration(text).map(|d| (!d.is_zero()).then_some(d))
    }
    fn show(&self) -> String {
        self.map_or_else(|| "0".into(), format_duration)
    }
}

/// A setting that may be left unset. Its text form when unset is empty (the
/// docs and `--help` show it as `none`), so an empty flag or environment
/// variable unsets it too.
impl OptionValue for Option<SocketAddr> {
    fn parse(text: &str) -> Result<Self, String> {
        match text.trim() {
            "" | "off" | "none" => Ok(None),
            addr => <SocketAddr as OptionValue>::parse(addr).map(Some),
        }
    }
    fn show(&self) -> String {
        self.map(|addr| addr.to_string()).unwrap_or_default()
    }
}

impl OptionValue for Option<String> {
    fn parse(text: &str) -> Result<Self, String> {
        let text = text.trim();
        Ok((!text.is_empty()).then(|| text.to_owned()))
    }
    fn show(&self) -> String {
        self.clone().unwrap_or_default()
    }
}

/// A file that may be left unset: empty (or `none`) unsets it.
impl OptionValue for Option<PathBuf> {
    fn parse(text: &str) -> Result<Self, String> {
        match text.trim() {
            "" | "none" => Ok(None),
            path => Ok(Some(PathBuf::from(path))),
        }
    }
    fn show(&self) -> String {
        self.as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_default()
    }
}

/// A value that must not reach the logs (bearer tokens): `Debug` says only
/// whether it is set.
#[derive(Clone, Default, PartialEq, Eq)]
pub struct Secret(pub String);

impl fmt::Debug for Secret {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(if self.0.is_empty() {
            "none"
        } else {
            "(secret)"
        })
    }
}

impl OptionValue for Secret {
    fn parse(text: &str) -> Result<Self, String> {
        Ok(Secret(if text.trim() == "none" {
            String::new()
        } else {
            text.to_owned()
        }))
    }
    fn show(&self) -> String {
        self.0.clone()
    }
}

/// Log line format, on stderr.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line, for log collectors.
    Json,
}

impl OptionValue for LogFormat {
    fn parse(text: &str) -> Result<Self, String> {
        match text.trim() {
            "text" => Ok(LogFormat::Text),
            "json" => Ok(LogFormat::Json),
            other => Err(format!("{other:?} is not a log format (text or json)")),
        }
    }
    fn show(&self) -> String {
        match self {
            LogFormat::Text => "text".into(),
            LogFormat::Json => "json".into(),
        }
    }
}

macro_rules! server_options {
    ($(
        $(#[doc = $doc:literal])+
        $field:ident: $ty:ty = $default:expr, env $env:literal, value $value_name:literal;
    )*) => {
        /// Everything `skyhold serve` can set; the defaults need no setup.
        #[derive(Debug, Clone, PartialEq)]
        pub struct ServerOptions {
            $( $(#[doc = $doc])+ pub $field: $ty, )*
        }

        impl Default for ServerOptions {
            fn default() -> Self {
                Self { $( $field: $default, )* }
            }
        }

        impl ServerOptions {
            /// Every setting, in the order `--help` lists them.
            pub const SPECS: &'static [OptionSpec] = &[$(
                OptionSpec {
                    key: stringify!($field),
                    env: $env,
                    value_name: $value_name,
                    help: concat!($($doc, "\n"),+),
                    is_flag: <$ty as OptionValue>::IS_FLAG,
                },
            )*];

            /// Sets setting `key` from its text form.
            pub fn set(&mut self, key: &str, text: &str) -> Result<(), String> {
                match key {
                    $( stringify!($field) => self.$field = <$ty as OptionValue>::parse(text)?, )*
                    _ => return Err(format!("unknown setting {key:?}")),
                }
                Ok(())
            }

            /// The text form of setting `key` (`None` for an unknown key).
            pub fn show(&self, key: &str) -> Option<String> {
                match key {
                    $( stringify!($field) => Some(OptionValue::show(&self.$field)), )*
                    _ => None,
                }
            }

            /// Logs every setting as a field of its own (an unset one as
            /// an empty text), so a log collector can query them.
            pub fn log(&self, message: &str) {
                tracing::info!(
                    $( $field = %OptionValue::show(&self.$field), )*
                    "{message}"
                );
            }
        }
    };
}

/// The smallest `max_message_size`: every single step answer and error fits.
pub const MIN_MESSAGE_SIZE: usize = 4096;

/// Most batch threads a server starts: more than any machine's cores, few
/// enough that a mistyped count cannot exhaust the process's threads.
pub const MAX_BATCH_THREADS: usize = 1024;

/// The address `skyhold serve` listens on, and `skyhold health` asks, by default.
pub const DEFAULT_ADDR: &str = "127.0.0.1:50051";

/// Where `skyhold serve` keeps its sessions by default, relative to its
/// working directory.
pub const DEFAULT_STATE_DIR: &str = "skyhold-state";

server_options! {
    /// Address to listen on, HOST:PORT; port 0 picks a free port.
    addr: SocketAddr = DEFAULT_ADDR.parse().expect("valid default address"),
        env "SKYHOLD_ADDR", value "HOST:PORT";
    /// Most sessions held at once; creating more is RESOURCE_EXHAUSTED.
    max_sessions: usize = 100_000, env "SKYHOLD_MAX_SESSIONS", value "N";
    /// Evict sessions without any RPC for this long; 0 never evicts.
    session_ttl: Option<Duration> = Some(Duration::from_secs(600)),
        env "SKYHOLD_SESSION_TTL", value "DURATION";
    /// Longest a unary RPC may run (a client's shorter deadline wins);
    /// streams are not limited by it.
    request_timeout: Duration = Duration::from_secs(10),
        env "SKYHOLD_REQUEST_TIMEOUT", value "DURATION";
    /// RPCs handled at once across all connections; more are shed with
    /// RESOURCE_EXHAUSTED rather than queued (health and reflection are
    /// never counted nor shed).
    concurrency_limit: usize = 1024, env "SKYHOLD_CONCURRENCY_LIMIT", value "N";
    /// Largest message received or sent, bytes (at least 4096). A larger
    /// request is RESOURCE_EXHAUSTED; a batch whose answer could be larger
    /// is refused with RESOURCE_EXHAUSTED before any session is stepped.
    max_message_size: usize = 16 * 1024 * 1024, env "SKYHOLD_MAX_MESSAGE_SIZE", value "BYTES";
    /// RPCs open at once across all connections, streams counted until they
    /// end; more are RESOURCE_EXHAUSTED.
    max_streams: usize = 10_000, env "SKYHOLD_MAX_STREAMS", value "N";
    /// RPCs open at once on one connection, streams counted until they end;
    /// more are RESOURCE_EXHAUSTED.
    max_streams_per_connection: usize = 1000,
        env "SKYHOLD_MAX_STREAMS_PER_CONNECTION", value "N";
    /// Connections held at once; more are closed as soon as they are
    /// accepted. Lowered at start to what the open-file limit allows.
    max_connections: usize = 10_000, env "SKYHOLD_MAX_CONNECTIONS", value "N";
    /// A new connection must finish its TLS handshake and send the HTTP/2
    /// preface within this, or it is closed.
    handshake_timeout: Duration = Duration::from_secs(5),
        env "SKYHOLD_HANDSHAKE_TIMEOUT", value "DURATION";
    /// Close a connection that has had no RPC open for this long (clients
    /// reconnect on their next call); 0 never closes one.
    idle_timeout: Option<Duration> = Some(Duration::from_secs(600)),
        env "SKYHOLD_IDLE_TIMEOUT", value "DURATION";
    /// How long open streams may go on after SIGTERM or SIGINT.
    grace_period: Duration = Duration::from_secs(10), env "SKYHOLD_GRACE_PERIOD", value "DURATION";
    /// After SIGTERM or SIGINT, keep accepting calls this long with health
    /// NOT_SERVING before refusing connections, so that probes and load
    /// balancers see the server drain.
    drain_delay: Duration = Duration::ZERO, env "SKYHOLD_DRAIN_DELAY", value "DURATION";
    /// Interval of the HTTP/2 keepalive pings the server sends.
    keepalive_interval: Duration = Duration::from_secs(30),
        env "SKYHOLD_KEEPALIVE_INTERVAL", value "DURATION";
    /// How long the server waits for a keepalive ping's ack before closing
    /// the connection.
    keepalive_timeout: Duration = Duration::from_secs(10),
        env "SKYHOLD_KEEPALIVE_TIMEOUT", value "DURATION";
    /// PEM certificate chain of the server; with --tls-key, the server
    /// speaks TLS only.
    tls_cert: Option<PathBuf> = None, env "SKYHOLD_TLS_CERT", value "FILE";
    /// PEM private key of --tls-cert.
    tls_key: Option<PathBuf> = None, env "SKYHOLD_TLS_KEY", value "FILE";
    /// PEM bundle of the CAs whose client certificates are accepted; with
    /// it, a client without such a certificate cannot connect.
    tls_client_ca: Option<PathBuf> = None, env "SKYHOLD_TLS_CLIENT_CA", value "FILE";
    /// File of bearer tokens, one `name:token` (or `name:token:admin`) a
    /// line; re-read on SIGHUP. With any token set, ControlService calls
    /// need one and sessions belong to the name that created them.
    tokens: Option<PathBuf> = None, env "SKYHOLD_TOKENS_FILE", value "FILE";
    /// Bearer tokens as in --tokens, separated by commas or newlines; meant
    /// for the environment variable (a flag's value shows in `ps`).
    token_list: Secret = Secret::default(), env "SKYHOLD_TOKENS", value "LIST";
    /// Log line format on stderr: text, or json for log collectors.
    log_format: LogFormat = LogFormat::Text, env "SKYHOLD_LOG_FORMAT", value "FORMAT";
    /// Log filter: a level (error, warn, info, debug, trace) or directives
    /// such as "info,skyhold=debug"; when unset, RUST_LOG, else info.
    log_level: Option<String> = None, env "SKYHOLD_LOG_LEVEL", value "FILTER";
    /// Address of the Prometheus endpoint (GET /metrics over HTTP),
    /// HOST:PORT; port 0 picks a free port; unset serves no metrics.
    metrics_addr: Option<SocketAddr> = None, env "SKYHOLD_METRICS_ADDR", value "HOST:PORT";
    /// Directory of the embedded state store (created if missing): every
    /// session outlives the process and is back, at the sequence it had,
    /// when the server starts again on the same directory. Empty keeps
    /// sessions in memory only. One server at a time: a second one on a
    /// directory in use refuses to start.
    state_dir: Option<PathBuf> = Some(PathBuf::from(DEFAULT_STATE_DIR)),
        env "SKYHOLD_STATE_DIR", value "DIR";
    /// Longest time an accepted step waits before the state store commits
    /// it (with the other steps of that interval, in one write).
    commit_interval: Duration = Duration::from_millis(5),
        env "SKYHOLD_COMMIT_INTERVAL", value "DURATION";
    /// A session's whole state is rewritten (a checkpoint) every this many
    /// steps, and the steps logged before it are dropped; also on create,
    /// reset and graceful shutdown.
    checkpoint_every: u64 = 1000, env "SKYHOLD_CHECKPOINT_EVERY", value "N";
    /// Answer a step only once the state store has committed it: nothing
    /// answered is lost in a crash, even for a client that does not replay,
    /// at the cost of a disk write in every answer's latency.
    sync_commit: bool = false, env "SKYHOLD_SYNC_COMMIT", value "BOOL";
    /// Redis shared by a replica set, redis://HOST:PORT/DB: sessions are
    /// kept there instead of --state-dir, and a replica serves a session
    /// only while it holds the session's lease, claiming it from Redis when
    /// first asked for it. Empty (the default) uses --state-dir.
    state_url: Option<String> = None, env "SKYHOLD_STATE_URL", value "URL";
    /// How long a replica's hold on a session lasts in Redis unless renewed
    /// (it is renewed while the session is in use): after a replica's
    /// crash, its sessions wait this long at most for another one.
    lease_ttl: Duration = Duration::from_secs(2), env "SKYHOLD_LEASE_TTL", value "DURATION";
    /// Threads a large StepBatch is split over (its answers are the same
    /// bits whatever the count); 0 is one per core, 1 steps each batch on
    /// the thread that received it; at most 1024.
    batch_threads: usize = 0, env "SKYHOLD_BATCH_THREADS", value "N";
    /// This server's name in a replica set, sent in every response's
    /// `x-skyhold-replica` header (visible ASCII, no spaces); unset, the
    /// host name.
    replica_name: Option<String> = None, env "SKYHOLD_REPLICA_NAME", value "NAME";
}

impl ServerOptions {
    /// `batch_threads` with 0 resolved to the cores this process may use.
    pub fn batch_thread_count(&self) -> usize {
        match self.batch_threads {
            0 => std::thread::available_parallelism().map_or(1, usize::from),
            n => n,
        }
    }

    /// What no single value can say: limits that must be at least 1.
    pub fn validate(&self) -> Result<(), String> {
        for (key, value, least) in [
            ("max_sessions", self.max_sessions, 1),
            ("concurrency_limit", self.concurrency_limit, 1),
            ("max_streams", self.max_streams, 1),
            (
                "max_streams_per_connection",
                self.max_streams_per_connection,
                1,
            ),
            ("max_connections", self.max_connections, 1),
            ("max_message_size", self.max_message_size, MIN_MESSAGE_SIZE),
            (
                "checkpoint_every",
                usize::try_from(self.checkpoint_every).unwrap_or(usize::MAX),
                1,
            ),
        ] {
            if value < least {
                return Err(format!("{key} must be at least {least}"));
            }
        }
        if self.batch_threads > MAX_BATCH_THREADS {
            return Err(format!(
                "batch_threads must be at most {MAX_BATCH_THREADS} (0 is one per core)"
            ));
        }
        for (key, value) in [
            ("request_timeout", self.request_timeout),
            ("handshake_timeout", self.handshake_timeout),
            ("commit_interval", self.commit_interval),
            ("lease_ttl", self.lease_ttl),
        ] {
            if value.is_zero() {
                return Err(format!("{key} must be positive"));
            }
        }
        match (&self.tls_cert, &self.tls_key) {
            (Some(_), None) => return Err("tls_cert needs tls_key".into()),
            (None, Some(_)) => return Err("tls_key needs tls_cert".into()),
            _ => {}
        }
        if self.tls_client_ca.is_some() && self.tls_cert.is_none() {
            return Err("tls_client_ca needs tls_cert and tls_key".into());
        }
        if let Some(name) = &self.replica_name {
            replica_name_violation(name).map_or(Ok(()), |problem| {
                Err(format!("replica_name {name:?} {problem}"))
            })?;
        }
        Ok(())
    }

    /// The name this server gives itself in responses: `--replica-name`,
    /// else the host name (a container's or pod's, so that each replica
    /// of a StatefulSet names itself without any setting).
    pub fn replica(&self) -> Result<String, String> {
        if let Some(name) = &self.replica_name {
            return Ok(name.clone());
        }
        let uname = rustix::system::uname();
        let host = uname.nodename().to_string_lossy().into_owned();
        match replica_name_violation(&host) {
            None => Ok(host),
            Some(problem) => Err(format!(
                "the host name {host:?} {problem}: set --replica-name"
            )),
        }
    }
}

/// Why `name` cannot name a replica: it goes into a response header as is.
fn replica_name_violation(name: &str) -> Option<&'static str> {
    if name.is_empty() {
        Some("is empty")
    } else if name.len() > 253 {
        Some("is longer than 253 characters")
    } else if !name.bytes().all(|b| b.is_ascii_graphic()) {
        Some("may hold only visible ASCII characters, no spaces")
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_parse_and_show_back() {
        assert_eq!(parse_duration("90"), Ok(Duration::from_secs(90)));
        assert_eq!(parse_duration("250ms"), Ok(Duration::from_millis(250)));
        assert_eq!(parse_duration("10m"), Ok(Duration::from_secs(600)));
        assert_eq!(parse_duration("1.5s"), Ok(Duration::from_millis(1500)));
        assert!(parse_duration("10 parsecs").is_err());
        assert!(parse_duration("").is_err());
        for d in [0, 250, 1500, 30_000, 600_000, 7_200_000] {
            let d = Duration::from_millis(d);
            assert_eq!(parse_duration(&format_duration(d)), Ok(d));
        }
    }

    #[test]
    fn every_setting_shows_a_default_that_parses_back_to_it() {
        let defaults = ServerOptions::default();
        for spec in ServerOptions::SPECS {
            let shown = defaults.show(spec.key).unwrap();
            let mut parsed = ServerOptions::default();
            parsed.set(spec.key, &shown).unwrap();
            assert_eq!(parsed, defaults, "{}", spec.key);
            assert!(spec.env.starts_with("SKYHOLD_"), "{}", spec.key);
        }
        assert!(defaults.validate().is_ok());
        let mut bad = ServerOptions::default();
        assert!(bad.set("max_sessions", "many").is_err());
        assert!(bad.set("adress", "x").is_err());
        bad.set("session_ttl", "0").unwrap();
        assert_eq!(bad.session_ttl, None);
        bad.set("metrics_addr", "127.0.0.1:9090").unwrap();
        assert_eq!(bad.metrics_addr, Some("127.0.0.1:9090".parse().unwrap()));
        bad.set("metrics_addr", "off").unwrap();
        assert_eq!(bad.metrics_addr, None);
        assert!(bad.set("metrics_addr", "9090").is_err());
        bad.set("log_level", "debug").unwrap();
        assert_eq!(bad.log_level.as_deref(), Some("debug"));
    }

    #[test]
    fn batch_threads_above_the_bound_are_refused() {
        let mut options = ServerOptions::default();
        options
            .set("batch_threads", &MAX_BATCH_THREADS.to_string())
            .unwrap();
        assert!(options.validate().is_ok());
        options
            .set("batch_threads", &(MAX_BATCH_THREADS + 1).to_string())
            .unwrap();
        let err = options.validate().unwrap_err();
        assert!(err.starts_with("batch_threads must be at most"), "{err}");
    }

    #[test]
    fn the_replica_is_named_by_its_setting_or_the_host_and_a_bad_name_is_refused() {
        let mut options = ServerOptions::default();
        let host = options
            .replica()
            .expect("this host's name is a valid replica name");
        assert!(!host.is_empty());
        options.set("replica_name", "replica-1").unwrap();
        assert!(options.validate().is_ok());
        assert_eq!(options.replica().unwrap(), "replica-1");
        options.set("replica_name", "").unwrap();
        assert_eq!(options.replica().unwrap(), host);
        for bad in ["two words", "tab\there", "r\u{e9}plica"] {
            options.set("replica_name", bad).unwrap();
            let err = options.validate().unwrap_err();
            assert!(err.starts_with("replica_name "), "{bad:?}: {err}");
        }
    }
}
