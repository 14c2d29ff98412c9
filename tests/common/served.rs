//! The `skyhold` binary as a child process: `skyhold serve` on a free
//! loopback port, read from its listening line.

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::process::{Child, ChildStdout, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

pub const BIN: &str = env!("CARGO_BIN_EXE_skyhold");

/// What the listening line says: `skyhold listening on ADDR`, or under JSON
/// logs a JSON object whose fields carry `addr` (and `metrics_addr`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Listening {
    pub addr: SocketAddr,
    pub metrics_addr: Option<SocketAddr>,
}

pub fn parse_listening(line: &str) -> Listening {
    listening_in(line).unwrap_or_else(|| panic!("unexpected first line {line:?}"))
}

/// The listening line's addresses, if `line` is one.
pub fn listening_in(line: &str) -> Option<Listening> {
    let line = line.trim();
    if let Some(addr) = line.strip_prefix("skyhold listening on ") {
        return Some(Listening {
            addr: addr.parse().ok()?,
            metrics_addr: None,
        });
    }
    let record: serde_json::Value = serde_json::from_str(line).ok()?;
    let field = |name: &str| {
        record["fields"][name]
            .as_str()
            .unwrap_or_default()
            .to_owned()
    };
    if !field("message").starts_with("skyhold listening on ") {
        return None;
    }
    Some(Listening {
        addr: field("addr").parse().ok()?,
        metrics_addr: field("metrics_addr").parse().ok(),
    })
}

/// Keeps a test server's sessions in memory (`--state-dir ''`) unless the
/// test gave it a state directory: servers of tests running at once must
/// not share the default one.
pub fn in_memory_unless_told(command: &mut Command) {
    let told = command.get_args().any(|a| a == "--state-dir")
        || command.get_envs().any(|(k, _)| k == "SKYHOLD_STATE_DIR");
    if !told {
        command.env("SKYHOLD_STATE_DIR", "");
    }
}

/// A `skyhold serve` child process, killed if the test fails before it exits.
pub struct Served {
    pub child: Child,
    pub addr: String,
    pub listening: Listening,
    /// The rest of stdout, after the listening line.
    pub stdout: Option<BufReader<ChildStdout>>,
}

impl Served {
    /// `skyhold serve --addr 127.0.0.1:0 --log-level warn EXTRA...`, stderr inherited.
    pub fn start(extra: &[&str]) -> Self {
        let mut command = Command::new(BIN);
        command
            .args(["serve", "--addr", "127.0.0.1:0", "--log-level", "warn"])
            .args(extra)
            .stderr(Stdio::inherit());
        Self::spawn(command)
    }

    /// Runs `command` (a `skyhold serve ...`) with stdout piped and waits
    /// for its listening line.
    pub fn spawn(mut command: Command) -> Self {
        in_memory_unless_told(&mut command);
        let mut child = command
            .env_remove("SKYHOLD_CONFIG")
            .stdout(Stdio::piped())
            .spawn()
            .expect("start skyhold serve");
        let mut stdout = BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        stdout
            .read_line(&mut line)
            .expect("read the listening line");
        let listening = parse_listening(&line);
        Self {
            child,
            addr: listening.addr.to_string(),
            listening,
            stdout: Some(stdout),
        }
    }

    pub fn terminate(&self) {
        self.signal("-TERM");
    }

    /// Sends `which` (`-TERM`, `-STOP`, `-CONT`, ...) to the process.
    pub fn signal(&self, which: &str) {
        let status = Command::new("kill")
            .args([which, &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success());
    }

    /// A client of this server.
    pub async fn client(
        &self,
    ) -> skyhold_proto::control_service_client::ControlServiceClient<tonic::transport::Channel>
    {
        skyhold_proto::control_service_client::ControlServiceClient::connect(format!(
            "http://{}",
            self.addr
        ))
        .await
        .expect("connect")
    }

    /// Waits for the process to exit, at most `limit` (then the test fails).
    pub fn wait(&mut self, limit: Duration) -> ExitStatus {
        let deadline = Instant::now() + limit;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            assert!(
                Instant::now() < deadline,
                "server still running after {limit:?}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            self.child.kill().ok();
            self.child.wait().ok();
        }
    }
}
