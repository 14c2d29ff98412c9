//! Sessions that outlive the process: a real `skyhold serve` on a state
//! directory, killed with SIGKILL mid-stream and started again on the same
//! directory, resumes every session bit for bit once the client has
//! re-sent the steps after `durable_sequence`; an unreadable checkpoint is
//! moved aside and reported FAILED; a second server on a directory in use
//! refuses to start, naming it.

use crate::common;

use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::certs::Scratch;
use common::served::{BIN, Served};
use common::{comparable, create, session_info, step_request, stream_step};
use skyhold_proto::{self as proto, ControllerKind, step_stream_response};
use tonic::Code;

const KINDS: [ControllerKind; 3] = [
    ControllerKind::Composite,
    ControllerKind::Backstepping,
    ControllerKind::Cascade,
];

fn durable(dir: &Scratch, extra: &[&str]) -> Served {
    let dir = dir.0.to_str().unwrap();
    let mut args = vec!["--state-dir", dir];
    args.extend_from_slice(extra);
    Served::start(&args)
}

fn stepped(response: proto::StepStreamResponse) -> proto::StepResponse {
    match response.result {
        Some(step_stream_response::Result::Step(step)) => step,
        other => panic!("a step answer, not {other:?}"),
    }
}

/// What a client that wants nothing lost keeps per session: the last
/// sequence accepted, and the requests after the last durable one.
#[derive(Default)]
struct Replayer {
    last: u64,
    pending: BTreeMap<u64, proto::StepRequest>,
}

impl Replayer {
    fn request(&mut self, id: &str, k: u64) -> proto::StepRequest {
        let mut request = step_request(id, k);
        request.previous_sequence = self.last;
        self.pending.insert(k, request.clone());
        request
    }

    fn answered(&mut self, response: &proto::StepResponse) {
        self.last = response.sequence;
        let durable = response
            .durable_sequence
            .expect("a durable server says how far");
        assert!(durable <= response.sequence);
        self.pending.retain(|&k, _| k > durable);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_survive_sigkill_mid_stream_and_resume_bit_identical_after_replay() {
    let dir = Scratch::new("durable-crash");
    // A long commit interval leaves steps uncommitted at the kill, so the
    // replay has work to do; checkpoints every 40 steps mix both halves.
    let options = ["--commit-interval", "300ms", "--checkpoint-every", "40"];
    let twin_server = Served::start(&[]);
    let mut twin = twin_server.client().await;
    let mut server = durable(&dir, &options);
    let mut client = server.client().await;
    let mut replayers: Vec<Replayer> = Vec::new();
    for (i, kind) in KINDS.into_iter().enumerate() {
        let id = format!("crash-{i}");
        create(&mut client, &id, kind).await;
        create(&mut twin, &id, kind).await;
        replayers.push(Replayer::default());
    }
    // One stream per session, all open when the server is killed.
    let mut streams = Vec::new();
    for i in 0..KINDS.len() {
        let (tx, rx) = tokio::sync::mpsc::channel(8);
        let answers = client
            .step_stream(tokio_stream::wrappers::ReceiverStream::new(rx))
            .await
            .unwrap()
            .into_inner();
        streams.push((tx, answers, i));
    }
    for k in 1..=150u64 {
        for (tx, answers, i) in &mut streams {
            let id = format!("crash-{i}");
            let request = replayers[*i].request(&id, k);
            tx.send(stream_step(request)).await.unwrap();
            let answer = stepped(answers.message().await.unwrap().unwrap());
            replayers[*i].answered(&answer);
            let expected = twin.step(step_request(&id, k)).await.unwrap().into_inner();
            assert_eq!(comparable(answer), comparable(expected), "{id} step {k}");
        }
    }
    // Mid-stream: the streams are open, a step is on its way.
    for (tx, _, i) in &mut streams {
        let request = replayers[*i].request(&format!("crash-{i}"), 151);
        tx.send(stream_step(request)).await.unwrap();
    }
    server.child.kill().unwrap();
    server.child.wait().unwrap();
    drop(streams);

    let server = durable(&dir, &options);
    let mut client = server.client().await;
    let mut replayed = 0;
    for (i, replayer) in replayers.iter_mut().enumerate() {
        let id = format!("crash-{i}");
        let info = session_info(&mut client, &id).await;
        let durable_seen = 150 - replayer.pending.range(..=150).count() as u64;
        assert!(
            info.last_sequence >= durable_seen && info.last_sequence <= 151,
            "{id}: restored at {}, durable answers said {durable_seen}",
            info.last_sequence
        );
        // A step after the last accepted one, sent as if nothing happened,
        // is refused: the session is behind.
        if info.last_sequence < 150 {
            let status = client
                .step(replayer.request(&id, 152))
                .await
                .expect_err("a session behind its client refuses");
            assert_eq!(status.code(), Code::FailedPrecondition, "{status:?}");
            replayer.pending.remove(&152);
        }
        // The replay: every kept request after the restored sequence, in order.
        let resend: Vec<proto::StepRequest> = replayer
            .pending
            .range(info.last_sequence + 1..)
            .map(|(_, r)| r.clone())
            .collect();
        replayed += resend.len();
        for mut request in resend {
            request.previous_sequence = request.sequence - 1;
            let answer = client.step(request).await.unwrap().into_inner();
            replayer.answered(&answer);
        }
    }
    assert!(
        replayed > 0,
        "the kill left nothing to replay: the test proves nothing"
    );
    // Every session now steps on exactly as its twin that never stopped.
    for k in 151..=220u64 {
        for (i, replayer) in replayers.iter_mut().enumerate() {
            let id = format!("crash-{i}");
            let answer = if k <= replayer.last {
                None
            } else {
                Some(
                    client
                        .step(replayer.request(&id, k))
                        .await
                        .unwrap()
                        .into_inner(),
                )
            };
            let expected = twin.step(step_request(&id, k)).await.unwrap().into_inner();
            match answer {
                Some(answer) => {
                    replayer.answered(&answer);
                    assert_eq!(comparable(answer), comparable(expected), "{id} step {k}");
                }
                // Step 151 was replayed above; its answer again is the cached one.
                None => {
                    let again = client
                        .step(step_request(&id, k))
                        .await
                        .unwrap()
                        .into_inner();
                    assert_eq!(comparable(again), comparable(expected), "{id} step {k}");
                }
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_graceful_stop_commits_everything_and_sync_commit_answers_only_committed_steps() {
    let dir = Scratch::new("durable-stop");
    let mut server = durable(&dir, &["--commit-interval", "10s", "--sync-commit"]);
    let mut client = server.client().await;
    create(&mut client, "synced", ControllerKind::Composite).await;
    for k in 1..=30 {
        let answer = client
            .step(step_request("synced", k))
            .await
            .unwrap()
            .into_inner();
        assert_eq!(
            answer.durable_sequence,
            Some(k),
            "--sync-commit answers committed steps"
        );
    }
    server.terminate();
    assert!(server.wait(Duration::from_secs(20)).success());

    let mut server = durable(&dir, &["--commit-interval", "10s"]);
    let mut client = server.client().await;
    let info = session_info(&mut client, "synced").await;
    assert_eq!((info.last_sequence, info.step_count), (30, 30));
    // Without --sync-commit, a step is answered before it is committed;
    // a graceful stop commits it all the same.
    for k in 31..=40 {
        let answer = client
            .step(step_request("synced", k))
            .await
            .unwrap()
            .into_inner();
        assert!(answer.durable_sequence.is_some_and(|d| d < 40));
    }
    server.terminate();
    assert!(server.wait(Duration::from_secs(20)).success());
    let server = durable(&dir, &[]);
    let mut client = server.client().await;
    assert_eq!(session_info(&mut client, "synced").await.last_sequence, 40);
    // In memory only, nothing claims to be durable.
    let memory = Served::start(&["--state-dir", ""]);
    let mut client = memory.client().await;
    create(&mut client, "m", ControllerKind::Cascade).await;
    let answer = client
        .step(step_request("m", 1))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(answer.durable_sequence, None);
}

#[test]
fn a_second_server_on_a_directory_in_use_refuses_to_start_naming_it() {
    let dir = Scratch::new("durable-lock");
    let _first = durable(&dir, &[]);
    let second = Command::new(BIN)
        .args(["serve", "--addr", "127.0.0.1:0", "--state-dir"])
        .arg(&dir.0)
        .stdout(Stdio::null())
        .output()
        .unwrap();
    assert!(!second.status.success());
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(
        stderr.contains(dir.0.to_str().unwrap()) && stderr.contains("in use"),
        "{stderr}"
    );
}

/// Overwrites the stored checkpoint of `id` (the server must be stopped).
fn damage_checkpoint(dir: &Scratch, id: &str, damage: impl FnOnce(&mut Vec<u8>)) {
    use redb::{Database, ReadableDatabase, ReadableTable, TableDefinition};
    const CHECKPOINT: TableDefinition<&str, &[u8]> = TableDefinition::new("checkpoint");
    let db = Database::create(dir.0.join("sessions.redb")).unwrap();
    let mut bytes = {
        let read = db.begin_read().unwrap();
        let table = read.open_table(CHECKPOINT).unwrap();
        table.get(id).unwrap().expect("stored").value().to_vec()
    };
    damage(&mut bytes);
    let write = db.begin_write().unwrap();
    write
        .open_table(CHECKPOINT)
        .unwrap()
        .insert(id, bytes.as_slice())
        .unwrap();
    write.commit().unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unreadable_checkpoint_is_moved_aside_and_its_session_reported_failed() {
    let dir = Scratch::new("durable-damage");
    let mut server = durable(&dir, &[]);
    let mut client = server.client().await;
    for id in ["damaged", "newer", "sound"] {
        create(&mut client, id, ControllerKind::Composite).await;
        for k in 1..=5 {
            client.step(step_request(id, k)).await.unwrap();
        }
    }
    server.terminate();
    assert!(server.wait(Duration::from_secs(20)).success());
    damage_checkpoint(&dir, "damaged", |b| *b.last_mut().unwrap() ^= 0x20);
    damage_checkpoint(&dir, "newer", |b| b[8] = b[8].wrapping_add(1));

    let server = durable(&dir, &[]);
    let mut client = server.client().await;
    for (id, why) in [("damaged", "checksum"), ("newer", "format version")] {
        let info = session_info(&mut client, id).await;
        assert_eq!(info.state(), proto::SessionState::Failed, "{id}");
        assert!(
            info.state_reason.contains("checkpoint") && info.state_reason.contains(why),
            "{id}: {}",
            info.state_reason
        );
        let refused = client.step(step_request(id, 6)).await.unwrap_err();
        assert_eq!(refused.code(), Code::FailedPrecondition);
    }
    let sound = session_info(&mut client, "sound").await;
    assert_eq!(
        (sound.state(), sound.last_sequence),
        (proto::SessionState::Ready, 5)
    );
    // Reset starts the failed session over; it steps again.
    client
        .reset_session(proto::ResetSessionRequest {
            session_id: "damaged".into(),
        })
        .await
        .unwrap();
    client.step(step_request("damaged", 1)).await.unwrap();
    drop(server);
    // The unreadable bytes are kept for an operator.
    use redb::{Database, ReadableDatabase, ReadableTableMetadata, TableDefinition};
    const ASIDE: TableDefinition<&str, &[u8]> = TableDefinition::new("aside");
    let db = Database::create(dir.0.join("sessions.redb")).unwrap();
    let aside = db
        .begin_read()
        .unwrap()
        .open_table(ASIDE)
        .unwrap()
        .len()
        .unwrap();
    assert_eq!(aside, 2);
}
