//! A replica set sharing its sessions through Redis (`--state-url`): real
//! `skyhold serve` replicas and a real `redis-server` on loopback ports.
//! A session is served by the replica holding its lease; another replica
//! answers UNAVAILABLE (naming the holder, with a retry delay) until the
//! lease is given back (a drain) or runs out (a crash, a paused process),
//! then claims the session from Redis, and it steps on bit for bit against
//! a twin that never moved, the client re-sending what was not committed.
//! A replica that lost its lease does not serve the session again.

use crate::common;

use std::time::{Duration, Instant};

use common::redis::Redis;
use common::served::Served;
use common::{comparable, create, create_request, session_info, step_request};
use skyhold_proto::control_service_client::ControlServiceClient;
use skyhold_proto::{self as proto, ControllerKind};
use tonic::Code;
use tonic::transport::Channel;
use tonic_types::StatusExt;

const KINDS: [ControllerKind; 3] = [
    ControllerKind::Composite,
    ControllerKind::Backstepping,
    ControllerKind::Cascade,
];

fn replica(redis: &Redis, name: &str, extra: &[&str]) -> Served {
    let mut args = vec!["--state-url", &redis.url, "--replica-name", name];
    args.extend_from_slice(extra);
    Served::start(&args)
}

fn id(i: usize) -> String {
    format!("shared-{i}")
}

/// Steps every session `ks` on `client` and on `twin`, answers compared;
/// each request names the sequence before it as seen.
async fn step_like_twins(
    client: &mut ControlServiceClient<Channel>,
    twin: &mut ControlServiceClient<Channel>,
    ks: std::ops::RangeInclusive<u64>,
) {
    for k in ks {
        for i in 0..KINDS.len() {
            let mut request = step_request(&id(i), k);
            request.previous_sequence = k - 1;
            let got = client.step(request).await.expect("a step").into_inner();
            let want = twin
                .step(step_request(&id(i), k))
                .await
                .unwrap()
                .into_inner();
            assert_eq!(comparable(got), comparable(want), "{} step {k}", id(i));
        }
    }
}

/// GetSession until the replica stops answering UNAVAILABLE (the lease of
/// another replica runs out), at most 30 s.
async fn claimed(client: &mut ControlServiceClient<Channel>, id: &str) -> proto::SessionInfo {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let request = proto::GetSessionRequest {
            session_id: id.to_owned(),
        };
        match client.get_session(request).await {
            Ok(answer) => return answer.into_inner().session.unwrap(),
            Err(status) if status.code() == Code::Unavailable && Instant::now() < deadline => {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            Err(status) => panic!("{id} not claimed: {status:?}"),
        }
    }
}

/// Redis, replicas a and b on it (with their extra arguments), and a twin
/// server in memory; the sessions created on a and on the twin.
struct Pair {
    ca: ControlServiceClient<Channel>,
    cb: ControlServiceClient<Channel>,
    twin: ControlServiceClient<Channel>,
    a: Served,
    _b: Served,
    _twin_server: Served,
    // Dropped last: the replicas' writers never see it gone.
    redis: Redis,
}

async fn pair(a_args: &[&str], b_args: &[&str]) -> Pair {
    let redis = Redis::start();
    let a = replica(&redis, "a", a_args);
    let b = replica(&redis, "b", b_args);
    let twin_server = Served::start(&[]);
    let (mut ca, cb) = (a.client().await, b.client().await);
    let mut twin = twin_server.client().await;
    for (i, kind) in KINDS.into_iter().enumerate() {
        create(&mut ca, &id(i), kind).await;
        create(&mut twin, &id(i), kind).await;
    }
    Pair {
        redis,
        a,
        _b: b,
        _twin_server: twin_server,
        ca,
        cb,
        twin,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_drained_replica_gives_its_sessions_to_another_which_steps_them_on_bit_for_bit() {
    let mut set = pair(&[], &[]).await;
    step_like_twins(&mut set.ca, &mut set.twin, 1..=40).await;

    // While a holds them, b names the holder and says when to retry.
    let status = set
        .cb
        .get_session(proto::GetSessionRequest { session_id: id(0) })
        .await
        .expect_err("another replica's session");
    assert_eq!(status.code(), Code::Unavailable, "{status:?}");
    assert!(status.message().contains(r#"replica "a""#), "{status:?}");
    let delay = status.get_details_retry_info().and_then(|r| r.retry_delay);
    assert!(
        delay.is_some_and(|d| d <= Duration::from_secs(2)),
        "{delay:?}"
    );
    let status = set
        .cb
        .create_session(create_request(&id(0), ControllerKind::Cascade))
        .await
        .expect_err("the id is taken");
    assert_eq!(status.code(), Code::AlreadyExists, "{status:?}");

    // A drain checkpoints everything and gives the leases back: b serves
    // the sessions at once, where a left them.
    set.a.terminate();
    assert!(set.a.wait(Duration::from_secs(30)).success());
    for i in 0..KINDS.len() {
        let info = session_info(&mut set.cb, &id(i)).await;
        assert_eq!(info.last_sequence, 40, "{}", id(i));
    }
    step_like_twins(&mut set.cb, &mut set.twin, 41..=80).await;

    // A delete removes the session from the set: a new replica does not find it.
    set.cb
        .delete_session(proto::DeleteSessionRequest { session_id: id(0) })
        .await
        .unwrap();
    let c = replica(&set.redis, "c", &[]);
    let status = c
        .client()
        .await
        .get_session(proto::GetSessionRequest { session_id: id(0) })
        .await
        .expect_err("deleted");
    assert_eq!(status.code(), Code::NotFound, "{status:?}");
    // b still holds the others (its lease runs out unused), then c has them.
    assert_eq!(
        claimed(&mut c.client().await, &id(1)).await.last_sequence,
        80
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_crashed_replicas_sessions_are_claimed_once_its_leases_run_out_and_replay_bit_for_bit() {
    // Commits lag by seconds: the kill loses answered steps that only the
    // client's replay brings back.
    let lagging = ["--commit-interval", "3s", "--lease-ttl", "1s"];
    let mut set = pair(&lagging, &["--lease-ttl", "1s"]).await;
    step_like_twins(&mut set.ca, &mut set.twin, 1..=60).await;
    set.a.child.kill().unwrap();
    set.a.child.wait().unwrap();

    let mut replayed = 0;
    for i in 0..KINDS.len() {
        let info = claimed(&mut set.cb, &id(i)).await;
        assert!(info.last_sequence <= 60, "{info:?}");
        // The client re-sends what it kept after the session's last sequence.
        for k in info.last_sequence + 1..=60 {
            let mut request = step_request(&id(i), k);
            request.previous_sequence = k - 1;
            set.cb.step(request).await.expect("a replayed step");
            replayed += 1;
        }
    }
    assert!(
        replayed > 0,
        "the kill left nothing to replay: the test proves nothing"
    );
    step_like_twins(&mut set.cb, &mut set.twin, 61..=100).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replica_paused_past_its_lease_does_not_serve_the_session_again() {
    let ttl = ["--lease-ttl", "500ms"];
    let mut set = pair(&ttl, &ttl).await;
    step_like_twins(&mut set.ca, &mut set.twin, 1..=10).await;
    // Its steps are committed (5 ms), then it stops renewing: b takes over.
    tokio::time::sleep(Duration::from_millis(100)).await;
    set.a.signal("-STOP");
    for i in 0..KINDS.len() {
        assert_eq!(claimed(&mut set.cb, &id(i)).await.last_sequence, 10);
    }
    step_like_twins(&mut set.cb, &mut set.twin, 11..=20).await;
    set.a.signal("-CONT");
    // a's copy is stale: it claims again, finds b holding the session, and
    // refuses rather than stepping its old state.
    let mut request = step_request(&id(0), 21);
    request.previous_sequence = 20;
    let status = set.ca.step(request).await.expect_err("a lost the session");
    assert_eq!(status.code(), Code::Unavailable, "{status:?}");
    assert!(status.message().contains(r#"replica "b""#), "{status:?}");
    step_like_twins(&mut set.cb, &mut set.twin, 21..=30).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idle_session_expires_from_redis_after_the_session_ttl() {
    let idle = ["--session-ttl", "1s", "--lease-ttl", "500ms"];
    let mut set = pair(&idle, &idle).await;
    step_like_twins(&mut set.ca, &mut set.twin, 1..=5).await;
    // Nobody calls: a lets the leases run out, Redis the keys (a call on
    // the session would keep it alive, as on one server).
    tokio::time::sleep(Duration::from_secs(3)).await;
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let request = proto::GetSessionRequest { session_id: id(0) };
        match set.cb.get_session(request).await {
            Err(status) if status.code() == Code::NotFound => break,
            Err(status) if status.code() == Code::Unavailable => {}
            other => assert!(Instant::now() < deadline, "{other:?}"),
        }
        assert!(Instant::now() < deadline, "the idle session did not expire");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_idle_past_its_lease_is_taken_back_by_its_replica_and_steps_on() {
    // Commits lag past the lease: a lease with changes queued is renewed.
    let short = ["--lease-ttl", "300ms", "--commit-interval", "1s"];
    let mut set = pair(&short, &short).await;
    step_like_twins(&mut set.ca, &mut set.twin, 1..=5).await;
    // Committed, then unused for several leases: a takes it back at its
    // next call (nobody else took it) and goes on from its own copy.
    tokio::time::sleep(Duration::from_millis(1800)).await;
    step_like_twins(&mut set.ca, &mut set.twin, 6..=10).await;
}
