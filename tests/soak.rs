//! The soak: hundreds of sessions streaming at a fixed rate against the
//! real server binary on 127.0.0.1, while their clients drop the stream
//! and the connection at random mid-step, reconnect, and resume with the
//! same sequence numbers. At the end no session is lost, every answer was
//! bit-for-bit the one a twin controller stepped in this process computes
//! (so every resumed stream continued its state), the server's memory is
//! on a plateau (no growth per step), and its log holds no panic.
//!
//! Ignored by `cargo test`; run by `make soak` (a few minutes) and
//! `make soak-ci` (a short run in CI):
//!
//!   SKYHOLD_SOAK_SECONDS=180 SKYHOLD_SOAK_SESSIONS=500 \
//!     cargo test --release --test soak -- --ignored --nocapture
//!
//! The figures are printed and written to target/soak/report.json.

mod common;

use std::process::{Child, Command};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use common::{comparable, create_request, step_request, stream_step};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use skyhold_control::{Controller, ControllerKind as Kind};
use skyhold_proto as proto;
use skyhold_proto::control_service_client::ControlServiceClient;
use skyhold_proto::{ControllerKind, step_stream_response};
use skyhold_server::service::convert::{step_input, step_response};
use skyhold_server::session::StepRecord;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::transport::{Channel, Endpoint};

fn env_or<T: std::str::FromStr>(key: &str, default: T) -> T {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

struct Settings {
    seconds: f64,
    sessions: usize,
    rate_hz: f64,
    /// Chance that a step is the one its client disconnects at.
    disconnect_chance: f64,
}

impl Settings {
    fn from_env() -> Self {
        Self {
            seconds: env_or("SKYHOLD_SOAK_SECONDS", 20.0),
            sessions: env_or("SKYHOLD_SOAK_SESSIONS", 200),
            rate_hz: env_or("SKYHOLD_SOAK_RATE_HZ", 50.0),
            disconnect_chance: env_or("SKYHOLD_SOAK_DISCONNECT", 0.01),
        }
    }
}

/// VmRSS of process `pid`, bytes.
fn rss(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap()
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|r| r.trim().strip_suffix("kB"))
        .and_then(|kb| kb.trim().parse::<u64>().ok())
        .unwrap()
        * 1024
}

struct Server {
    child: Child,
    addr: String,
    log: std::path::PathBuf,
}

impl Server {
    fn start() -> Self {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/soak");
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("server.log");
        let (child, addr) = common::spawn_listening(
            Command::new(env!("CARGO_BIN_EXE_skyhold"))
                .args(["serve", "--addr", "127.0.0.1:0", "--session-ttl", "0"])
                .stderr(std::fs::File::create(&log).unwrap()),
        );
        Self { child, addr, log }
    }

    async fn channel(&self) -> Channel {
        Endpoint::from_shared(format!("http://{}", self.addr))
            .unwrap()
            .connect_timeout(Duration::from_secs(5))
            .connect()
            .await
            .unwrap()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.child.kill().ok();
        self.child.wait().ok();
    }
}

const KINDS: [(ControllerKind, Kind); 3] = [
    (ControllerKind::Composite, Kind::Composite),
    (ControllerKind::Backstepping, Kind::Backstepping),
    (ControllerKind::Cascade, Kind::Cascade),
];

#[derive(Default)]
struct Tally {
    steps: AtomicU64,
    disconnects: AtomicU64,
    resumes: AtomicU64,
}

/// One vehicle: steps its session at the rate, disconnecting at random,
/// and checks every answer against its twin. Returns its last sequence.
async fn fly(
    addr: String,
    id: String,
    kind: Kind,
    seed: u64,
    settings: Arc<Settings>,
    deadline: Instant,
    tally: Arc<Tally>,
) -> u64 {
    let mut rng = SmallRng::seed_from_u64(seed);
    let config = skyhold_control::preset(kind, "default").unwrap();
    let mut twin = Controller::new(&config).unwrap();
    let period = Duration::from_secs_f64(1.0 / settings.rate_hz);
    let endpoint = Endpoint::from_shared(format!("http://{addr}"))
        .unwrap()
        .connect_timeout(Duration::from_secs(5));
    let mut k = 0u64;
    // The step in flight when the last connection was dropped: re-sent
    // first, with the same sequence, and answered as if never lost.
    let mut pending: Option<proto::StepResponse> = None;
    'connections: while Instant::now() < deadline || pending.is_some() {
        let channel = endpoint.connect().await.expect("reconnect");
        let mut client = ControlServiceClient::new(channel);
        let (tx, rx) = mpsc::channel(4);
        let mut answers = client
            .step_stream(ReceiverStream::new(rx))
            .await
            .expect("open a stream")
            .into_inner();
        let mut ticker = tokio::time::interval(period);
        ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            ticker.tick().await;
            let expected = match pending.take() {
                Some(expected) => {
                    tally.resumes.fetch_add(1, Ordering::Relaxed);
                    expected
                }
                None => {
                    if Instant::now() >= deadline {
                        break 'connections;
                    }
                    k += 1;
                    let request = step_request(&id, k);
                    let output = twin
                        .step(&step_input(&request).unwrap())
                        .expect("twin steps");
                    let record = StepRecord {
                        sequence: k,
                        step_index: k,
                        output,
                        compute_time_ns: 0,
                        durable_sequence: None,
                    };
                    step_response(id.clone(), &record)
                }
            };
            tx.send(stream_step(step_request(&id, k)))
                .await
                .expect("send");
            if rng.random_bool(settings.disconnect_chance) {
                // Gone mid-step: the answer is never read.
                tally.disconnects.fetch_add(1, Ordering::Relaxed);
                pending = Some(expected);
                drop((tx, answers, client));
                tokio::time::sleep(Duration::from_millis(rng.random_range(5..200))).await;
                continue 'connections;
            }
            let answer = answers
                .message()
                .await
                .expect("an answer")
                .expect("stream open");
            match answer.result {
                Some(step_stream_response::Result::Step(step)) => {
                    assert_eq!(
                        comparable(step),
                        expected,
                        "{id} step {k}: not its twin's answer"
                    );
                }
                other => panic!("{id} step {k}: {other:?}"),
            }
            tally.steps.fetch_add(1, Ordering::Relaxed);
        }
    }
    k
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "a soak: `make soak` or `make soak-ci`"]
async fn sessions_survive_disconnects_with_their_state_and_memory_stays_flat() {
    let settings = Arc::new(Settings::from_env());
    let server = Server::start();
    let pid = server.child.id();
    let mut admin = ControlServiceClient::new(server.channel().await);
    let rss_start = rss(pid);
    let ids: Vec<(String, (ControllerKind, Kind))> = (0..settings.sessions)
        .map(|i| (format!("soak-{i:04}"), KINDS[i % 3]))
        .collect();
    for (id, (kind, _)) in &ids {
        admin
            .create_session(create_request(id, *kind))
            .await
            .unwrap();
    }
    let rss_created = rss(pid);
    eprintln!(
        "soak: {} sessions at {} Hz for {} s, disconnect chance {} per step",
        settings.sessions, settings.rate_hz, settings.seconds, settings.disconnect_chance
    );

    let started = Instant::now();
    let deadline = started + Duration::from_secs_f64(settings.seconds);
    let tally = Arc::new(Tally::default());
    let mut flights = tokio::task::JoinSet::new();
    for (i, (id, (_, kind))) in ids.iter().enumerate() {
        let flight = fly(
            server.addr.clone(),
            id.clone(),
            *kind,
            i as u64,
            settings.clone(),
            deadline,
            tally.clone(),
        );
        let id = id.clone();
        flights.spawn(async move { (id, flight.await) });
    }
    // Memory and progress, every half second.
    let mut samples: Vec<(f64, u64, u64)> = Vec::new();
    let mut last_report = Instant::now();
    while Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(500)).await;
        let steps = tally.steps.load(Ordering::Relaxed);
        samples.push((started.elapsed().as_secs_f64(), rss(pid), steps));
        if last_report.elapsed() >= Duration::from_secs(10) {
            last_report = Instant::now();
            eprintln!(
                "soak: {:>5.0} s, {steps} steps, {} disconnects, RSS {:.1} MiB",
                started.elapsed().as_secs_f64(),
                tally.disconnects.load(Ordering::Relaxed),
                rss(pid) as f64 / 1048576.0
            );
        }
    }
    let mut flown = std::collections::HashMap::new();
    while let Some(flight) = flights.join_next().await {
        let (id, k) = flight.expect("a flight panicked");
        flown.insert(id, k);
    }
    let elapsed = started.elapsed().as_secs_f64();

    // No session lost, each exactly as far as its client took it.
    let listed = admin
        .list_sessions(proto::ListSessionsRequest {
            page_size: 1000,
            page_token: String::new(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        listed.total_sessions as usize, settings.sessions,
        "sessions lost"
    );
    let total_steps: u64 = listed.sessions.iter().map(|s| s.step_count).sum();
    for s in &listed.sessions {
        let k = flown[&s.session_id];
        assert_eq!((s.step_count, s.last_sequence), (k, k), "{}", s.session_id);
    }
    let rss_end = rss(pid);
    for (id, _) in &ids {
        admin
            .delete_session(proto::DeleteSessionRequest {
                session_id: id.clone(),
            })
            .await
            .unwrap();
    }
    tokio::time::sleep(Duration::from_secs(1)).await;
    let rss_deleted = rss(pid);

    // The plateau: the second half of the run against the first (after a
    // warm-up fifth).
    let warm = samples.len() / 5;
    let half = samples.len() / 2;
    let max_of = |s: &[(f64, u64, u64)]| s.iter().map(|x| x.1).max().unwrap_or(0);
    let first_half = max_of(&samples[warm..half.max(warm + 1)]);
    let second_half = max_of(&samples[half..]);
    let steps_second_half =
        samples.last().map_or(0, |l| l.2) - samples.get(half).map_or(0, |h| h.2);
    let growth = second_half.saturating_sub(first_half);
    let growth_per_million_steps = growth as f64 / (steps_second_half.max(1) as f64 / 1e6);

    let log = std::fs::read_to_string(&server.log).unwrap();
    let panics = log.lines().filter(|l| l.contains("panicked")).count();
    let errors = log.lines().filter(|l| l.contains("ERROR")).count();
    let mib = |b: u64| b as f64 / 1048576.0;
    let report = format!(
        concat!(
            "{{\"seconds\": {:.1}, \"sessions\": {}, \"rate_hz\": {}, \"steps\": {}, ",
            "\"steps_per_s\": {:.0}, \"disconnects\": {}, \"resumes\": {}, ",
            "\"rss_start_mib\": {:.1}, \"rss_sessions_created_mib\": {:.1}, ",
            "\"rss_first_half_max_mib\": {:.1}, \"rss_second_half_max_mib\": {:.1}, ",
            "\"rss_end_mib\": {:.1}, \"rss_after_delete_mib\": {:.1}, ",
            "\"rss_growth_per_million_steps_kib\": {:.1}, \"log_panics\": {}, \"log_errors\": {}}}"
        ),
        elapsed,
        settings.sessions,
        settings.rate_hz,
        total_steps,
        total_steps as f64 / elapsed,
        tally.disconnects.load(Ordering::Relaxed),
        tally.resumes.load(Ordering::Relaxed),
        mib(rss_start),
        mib(rss_created),
        mib(first_half),
        mib(second_half),
        mib(rss_end),
        mib(rss_deleted),
        growth_per_million_steps / 1024.0,
        panics,
        errors
    );
    eprintln!("soak report: {report}");
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/soak/report.json");
    std::fs::write(&path, &report).unwrap();

    assert_eq!(panics, 0, "panics in the server log:\n{log}");
    assert_eq!(errors, 0, "errors in the server log:\n{log}");
    assert!(
        tally.disconnects.load(Ordering::Relaxed) > 0,
        "no client disconnected"
    );
    assert_eq!(
        tally.resumes.load(Ordering::Relaxed),
        tally.disconnects.load(Ordering::Relaxed),
        "every disconnect resumed"
    );
    // Memory on a plateau: what the second half adds is noise next to
    // what the sessions hold, not a cost per step.
    let allowance = (4u64 << 20).max((rss_created.saturating_sub(rss_start)) / 2);
    assert!(
        growth <= allowance,
        "RSS grew {:.1} MiB in the second half ({report})",
        mib(growth)
    );
}
