//! The docs run as written: every fenced `sh` block of README.md and
//! docs/*.md is run, in order, from the repository root, as one bash script
//! (`bash -e -o pipefail`), and must exit 0.
//!
//! A block may be preceded by a directive in an HTML comment (invisible in
//! the rendered page):
//! - `<!-- docs-test: serves -->`: the block starts a server that runs until
//!   stopped. It is started, must print its listening line, answer health
//!   (and serve /metrics if it says so), and exit 0 on SIGINT, as on Ctrl-C.
//! - `<!-- docs-test: skip: REASON -->`: not run, for the reason given (it
//!   needs a container engine or a tool no registry here offers, it is the
//!   suite this test belongs to, or another test covers it).
//!
//! Two things differ from a person's shell, so that the test never collides
//! with a server already running on this machine: `SKYHOLD_ADDR` is a free
//! loopback port, and the documented ports 50051 and 9090 in a block are
//! replaced by free ones. `SKYHOLD_BIN`, make's variables and those cargo
//! sets for a test are unset, as in a fresh shell. Blocks that write into
//! the tree write where they say (`out/`, `.venv/`, and the regenerated
//! figures in `docs/img/`, which are the same bytes on an unchanged tree).

mod common;

use std::io::{BufRead, BufReader, Read};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use common::served::{BIN, Listening, listening_in};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
/// Longest a block may run (a first `pip install` downloads wheels).
const BLOCK_TIMEOUT: Duration = Duration::from_secs(900);

/// Whether a variable of this test's environment is one a person's shell
/// has too: not skyhold's settings, not make's, and not those cargo sets for
/// the test it runs (`cargo run` in a block would see them and could
/// decide that crates of the test build need building again).
fn in_fresh_shell(key: &str) -> bool {
    let set_by_cargo_test = key == "CARGO"
        || key == "OUT_DIR"
        || [
            "CARGO_MANIFEST_",
            "CARGO_PKG_",
            "CARGO_CRATE_",
            "CARGO_BIN_",
            "CARGO_PRIMARY_",
            "CARGO_TARGET_TMPDIR",
            "CARGO_RUSTC_",
            "CARGO_MAKEFLAGS",
        ]
        .iter()
        .any(|prefix| key.starts_with(prefix));
    let make = ["MAKEFLAGS", "MFLAGS", "MAKELEVEL"].contains(&key);
    let skyhold = key.starts_with("SKYHOLD_") && key != "SKYHOLD_ADDR";
    !(set_by_cargo_test || make || skyhold)
}

/// Unsets what `in_fresh_shell` says a person's shell lacks.
fn as_in_a_fresh_shell(command: &mut Command) {
    for (key, _) in std::env::vars() {
        if !in_fresh_shell(&key) {
            command.env_remove(key);
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Directive {
    Run,
    Serves,
    Skip(String),
}

#[derive(Debug, Clone)]
struct Block {
    file: String,
    line: usize,
    directive: Directive,
    script: String,
}

impl Block {
    fn name(&self) -> String {
        format!("{}:{}", self.file, self.line)
    }
}

fn directive(comment: &str, at: &str) -> Option<Directive> {
    let inner = comment
        .trim()
        .strip_prefix("<!--")?
        .strip_suffix("-->")?
        .trim()
        .strip_prefix("docs-test:")?
        .trim();
    Some(match inner.split_once(':') {
        _ if inner == "serves" => Directive::Serves,
        Some(("skip", reason)) if !reason.trim().is_empty() => {
            Directive::Skip(reason.trim().to_owned())
        }
        _ => panic!("{at}: unknown docs-test directive {inner:?} (serves, or skip: REASON)"),
    })
}

/// The `sh` blocks of one Markdown file.
fn blocks_of(path: &Path) -> Vec<Block> {
    let file = path.strip_prefix(ROOT).unwrap().display().to_string();
    let text = std::fs::read_to_string(path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let mut blocks = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let fence = lines[i].trim_end();
        if fence == "```sh" || fence == "```bash" {
            let at = format!("{file}:{}", i + 1);
            let before = lines[..i].iter().rev().find(|l| !l.trim().is_empty());
            let directive = before
                .and_then(|l| directive(l, &at))
                .unwrap_or(Directive::Run);
            let end = (i + 1..lines.len())
                .find(|&j| lines[j].trim_end() == "```")
                .unwrap_or_else(|| panic!("{at}: unclosed block"));
            blocks.push(Block {
                file: file.clone(),
                line: i + 1,
                directive,
                script: lines[i + 1..end].join("\n"),
            });
            i = end;
        }
        i += 1;
    }
    blocks
}

/// README.md, then docs/*.md in name order.
fn all_blocks() -> Vec<Block> {
    let mut docs: Vec<PathBuf> = std::fs::read_dir(Path::new(ROOT).join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    docs.sort();
    std::iter::once(Path::new(ROOT).join("README.md"))
        .chain(docs)
        .flat_map(|p| blocks_of(&p))
        .collect()
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Where and how a block runs.
struct Shell {
    grpc_port: u16,
    metrics_port: u16,
    log: PathBuf,
    /// Where a documented `skyhold serve` keeps its sessions (its default,
    /// `skyhold-state/` in the working directory, would be the checkout's).
    state_dir: PathBuf,
}

impl Shell {
    fn command(&self, block: &Block) -> Command {
        let script = block
            .script
            .replace(":50051", &format!(":{}", self.grpc_port))
            .replace(":9090", &format!(":{}", self.metrics_port));
        let log = std::fs::File::create(&self.log).unwrap();
        let mut command = Command::new("bash");
        command
            .args(["-e", "-o", "pipefail", "-c", &script])
            .current_dir(ROOT)
            .env("SKYHOLD_ADDR", format!("127.0.0.1:{}", self.grpc_port))
            .stdin(Stdio::null())
            .stderr(log)
            .process_group(0);
        as_in_a_fresh_shell(&mut command);
        command.env("SKYHOLD_STATE_DIR", &self.state_dir);
        command
    }

    fn log_tail(&self) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(30)..].join("\n")
    }

    fn run(&self, block: &Block) -> Result<(), String> {
        let mut child = self
            .command(block)
            .stdout(
                std::fs::File::options()
                    .append(true)
                    .open(&self.log)
                    .unwrap(),
            )
            .spawn()
            .map_err(|e| format!("bash: {e}"))?;
        match wait(&mut child, BLOCK_TIMEOUT) {
            Some(status) if status.success() => Ok(()),
            Some(status) => Err(format!(
                "exited {status}; its output ends:\n{}",
                self.log_tail()
            )),
            None => {
                signal_group(&child, "KILL");
                child.wait().ok();
                Err(format!(
                    "still running after {BLOCK_TIMEOUT:?}:\n{}",
                    self.log_tail()
                ))
            }
        }
    }

    fn serve(&self, block: &Block) -> Result<(), String> {
        let mut child = self
            .command(block)
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|e| format!("bash: {e}"))?;
        let result = self.check_serving(&mut child);
        signal_group(&child, "INT");
        let exit = match wait(&mut child, Duration::from_secs(60)) {
            Some(status) if status.success() => Ok(()),
            Some(status) => Err(format!("exited {status} on SIGINT:\n{}", self.log_tail())),
            None => {
                signal_group(&child, "KILL");
                child.wait().ok();
                Err("still running 60 s after SIGINT".to_owned())
            }
        };
        result.and(exit)
    }

    fn check_serving(&self, child: &mut Child) -> Result<(), String> {
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if let Some(listening) = listening_in(&line) {
                    tx.send(listening).ok();
                }
            }
        });
        let listening: Listening = rx
            .recv_timeout(BLOCK_TIMEOUT)
            .map_err(|_| format!("no listening line on stdout:\n{}", self.log_tail()))?;
        let health = Command::new(BIN)
            .args([
                "health",
                "--addr",
                &listening.addr.to_string(),
                "--timeout",
                "10s",
            ])
            .output()
            .unwrap();
        if !health.status.success() {
            return Err(format!("skyhold health: {health:?}"));
        }
        if let Some(metrics) = listening.metrics_addr {
            let scrape = common::prometheus::scrape(metrics);
            if scrape.sum("skyhold_build_info", &[]) != 1.0 {
                return Err(format!(
                    "no build info at {metrics}/metrics:\n{}",
                    scrape.text
                ));
            }
        }
        Ok(())
    }
}

fn wait(child: &mut Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let deadline = Instant::now() + limit;
    while Instant::now() < deadline {
        if let Some(status) = child.try_wait().unwrap() {
            return Some(status);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

/// Sends `signal` to the block's whole process group (bash and what it started).
fn signal_group(child: &Child, signal: &str) {
    Command::new("kill")
        .args([
            format!("-{signal}"),
            "--".into(),
            format!("-{}", child.id()),
        ])
        .stderr(Stdio::null())
        .status()
        .ok();
}

#[test]
fn every_sh_block_of_the_readme_and_the_docs_runs_as_written() {
    let blocks = all_blocks();
    assert!(
        blocks
            .iter()
            .any(|b| b.file == "README.md" && b.directive == Directive::Run)
    );
    let shell = Shell {
        grpc_port: free_port(),
        metrics_port: free_port(),
        log: std::env::temp_dir().join(format!("skyhold-docs-commands-{}.log", std::process::id())),
        state_dir: std::env::temp_dir().join(format!("skyhold-docs-state-{}", std::process::id())),
    };
    let mut failures = Vec::new();
    for block in &blocks {
        let started = Instant::now();
        let result = match &block.directive {
            Directive::Skip(reason) => {
                eprintln!("{}: skipped: {reason}", block.name());
                continue;
            }
            Directive::Run => shell.run(block),
            Directive::Serves => shell.serve(block),
        };
        eprintln!(
            "{}: {:?} in {:.1?}",
            block.name(),
            block.directive,
            started.elapsed()
        );
        if let Err(err) = result {
            failures.push(format!(
                "{} ({:?}):\n{}\n--- {err}",
                block.name(),
                block.directive,
                block.script
            ));
        }
    }
    std::fs::remove_file(&shell.log).ok();
    std::fs::remove_dir_all(&shell.state_dir).ok();
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

/// README.md's simulate section and docs/scenario.md's table name every
/// flag `skyhold simulate --help` has.
#[test]
fn the_simulate_flags_are_all_documented() {
    let help = Command::new(BIN)
        .args(["simulate", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8(help.stdout).unwrap();
    let flags: Vec<&str> = help
        .split(|c: char| !(c.is_ascii_alphanumeric() || c == '-'))
        .filter(|w| w.starts_with("--") && w.len() > 2 && *w != "--help")
        .collect();
    assert!(flags.contains(&"--no-gyro"), "{help}");
    let readme = std::fs::read_to_string(Path::new(ROOT).join("README.md")).unwrap();
    let section = readme
        .split("\n## ")
        .find(|s| s.starts_with("Fly the paper's scenario"))
        .expect("README.md's simulate section");
    let scenario = std::fs::read_to_string(Path::new(ROOT).join("docs/scenario.md")).unwrap();
    for flag in flags {
        let named = |text: &str| {
            text.match_indices(flag).any(|(i, _)| {
                !text[i + flag.len()..].starts_with(|c: char| c.is_ascii_alphanumeric() || c == '-')
            })
        };
        assert!(
            named(section),
            "README.md's simulate section does not name {flag}"
        );
        assert!(named(&scenario), "docs/scenario.md does not name {flag}");
    }
}

/// The stdout of a block that prints, for the bench script test below.
fn output_of(mut child: Child) -> (std::process::ExitStatus, String) {
    let mut text = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut text)
        .unwrap();
    (child.wait().unwrap(), text)
}

/// scripts/bench.sh shows why a run failed (it used to throw the stderr away).
#[test]
fn the_bench_script_reports_a_failing_run() {
    let out = std::env::temp_dir().join(format!("skyhold-bench-script-{}", std::process::id()));
    let mut command = Command::new("bash");
    as_in_a_fresh_shell(&mut command);
    let child = command
        .arg("scripts/bench.sh")
        .current_dir(ROOT)
        .env("BENCH_ONLY", "unary")
        .env("BENCH_DURATION", "not-a-duration")
        .env("BENCH_OUT", &out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (status, stderr) = output_of(child);
    std::fs::remove_dir_all(&out).ok();
    assert!(!status.success());
    assert!(
        stderr.contains("not-a-duration"),
        "the failing run's stderr is shown: {stderr}"
    );
    assert!(
        stderr.contains("unary_1"),
        "the failing run is named: {stderr}"
    );
}
