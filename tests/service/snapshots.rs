//! SnapshotSession and RestoreSession: a session moved to another server
//! answers bit for bit as the one that stayed; a snapshot that is corrupt,
//! of another format or that contradicts itself is INVALID_ARGUMENT naming
//! the field, and leaves every session as it was.

use crate::common;

use common::{TestServer, comparable, create, session_info, step_request, violated_fields};
use skyhold_proto::{self as proto, ControllerKind};
use tonic::Code;

async fn snapshot(
    client: &mut skyhold_proto::control_service_client::ControlServiceClient<
        tonic::transport::Channel,
    >,
    id: &str,
) -> proto::SessionSnapshot {
    client
        .snapshot_session(proto::SnapshotSessionRequest {
            session_id: id.into(),
        })
        .await
        .unwrap()
        .into_inner()
        .snapshot
        .unwrap()
}

fn restore(
    snapshot: proto::SessionSnapshot,
    id: &str,
    replace: bool,
) -> proto::RestoreSessionRequest {
    proto::RestoreSessionRequest {
        snapshot: Some(snapshot),
        session_id: id.into(),
        replace,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_moved_to_another_server_steps_bit_identical_to_the_one_that_stayed() {
    let (a, b) = (TestServer::start().await, TestServer::start().await);
    let (mut ca, mut cb) = (a.client().await, b.client().await);
    for (i, kind) in [
        ControllerKind::Composite,
        ControllerKind::Backstepping,
        ControllerKind::Cascade,
    ]
    .into_iter()
    .enumerate()
    {
        let id = format!("moved-{i}");
        create(&mut ca, &id, kind).await;
        create(&mut ca, &format!("{id}-stays"), kind).await;
        for k in 1..=77 {
            ca.step(step_request(&id, k)).await.unwrap();
            ca.step(step_request(&format!("{id}-stays"), k))
                .await
                .unwrap();
        }
        let taken = snapshot(&mut ca, &id).await;
        let info = taken.session.clone().unwrap();
        assert_eq!(
            (taken.format_version, info.last_sequence, info.step_count),
            (1, 77, 77)
        );
        assert_eq!(taken.last_response.as_ref().unwrap().sequence, 77);
        let restored = cb
            .restore_session(restore(taken.clone(), "", false))
            .await
            .unwrap()
            .into_inner()
            .session
            .unwrap();
        assert_eq!(
            (restored.session_id.as_str(), restored.last_sequence),
            (id.as_str(), 77)
        );
        // A retry of the last step gets the cached answer, byte for byte, on
        // the new server.
        let again = cb.step(step_request(&id, 77)).await.unwrap().into_inner();
        assert_eq!(Some(again), taken.last_response);
        // Restored under another id on the server it came from, too.
        let copy = format!("{id}-copy");
        ca.restore_session(restore(taken, &copy, false))
            .await
            .unwrap();
        // All three go on alike: the moved one on b, the copy and the one
        // that never moved on a.
        for k in 78..=140 {
            let stayed = comparable(
                ca.step(step_request(&format!("{id}-stays"), k))
                    .await
                    .unwrap()
                    .into_inner(),
            );
            for other in [
                cb.step(step_request(&id, k)).await,
                ca.step(step_request(&copy, k)).await,
            ] {
                let mut other = comparable(other.unwrap().into_inner());
                other.session_id.clone_from(&stayed.session_id);
                assert_eq!(other, stayed, "{id} step {k}");
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_snapshots_are_invalid_argument_naming_the_field_and_change_nothing() {
    let server = TestServer::start().await;
    let mut client = server.client().await;
    create(&mut client, "src", ControllerKind::Composite).await;
    for k in 1..=10 {
        client.step(step_request("src", k)).await.unwrap();
    }
    let good = snapshot(&mut client, "src").await;
    let refused = |name: &'static str, snapshot: proto::SessionSnapshot| (name, snapshot);
    let mut damaged = good.clone();
    *damaged.state.last_mut().unwrap() ^= 1;
    let mut foreign = good.clone();
    foreign.format_version = 99;
    let mut newer_state = good.clone();
    newer_state.state[8] += 1;
    let mut not_ours = good.clone();
    not_ours.state = b"{\"session\": \"from elsewhere\"}".to_vec();
    let mut lying = good.clone();
    lying.session.as_mut().unwrap().last_sequence = 3;
    let mut wrong_kind = good.clone();
    wrong_kind.session.as_mut().unwrap().kind = ControllerKind::Cascade as i32;
    // The state is what is restored: an edited description would be
    // ignored silently, so every field of it must say what the state holds.
    let edited = |edit: &dyn Fn(&mut proto::SessionSnapshot)| {
        let mut s = good.clone();
        edit(&mut s);
        s
    };
    for (field, snapshot) in [
        refused("snapshot.state", damaged),
        refused("snapshot.format_version", foreign),
        refused("snapshot.format_version", newer_state),
        refused("snapshot.state", not_ours),
        refused("snapshot.session.last_sequence", lying),
        refused("snapshot.session.kind", wrong_kind),
        refused(
            "snapshot.session.kind",
            edited(&|s| s.session.as_mut().unwrap().kind = 99),
        ),
        refused(
            "snapshot.session.preset",
            edited(&|s| s.session.as_mut().unwrap().preset = "paper".into()),
        ),
        refused(
            "snapshot.session.session_id",
            edited(&|s| s.session.as_mut().unwrap().session_id = "other".into()),
        ),
        refused(
            "snapshot.session.owner",
            edited(&|s| s.session.as_mut().unwrap().owner = "mallory".into()),
        ),
        refused(
            "snapshot.session.state",
            edited(&|s| s.session.as_mut().unwrap().state = proto::SessionState::Failed as i32),
        ),
        refused(
            "snapshot.session.config",
            edited(&|s| {
                let config = s.session.as_mut().unwrap().config.as_mut().unwrap();
                let Some(proto::controller_config::Kind::Composite(c)) = config.kind.as_mut()
                else {
                    panic!("a composite configuration: {config:?}")
                };
                c.tracking.as_mut().unwrap().ke1.as_mut().unwrap().roll = Some(123.0);
            }),
        ),
        refused(
            "snapshot.last_response",
            edited(&|s| {
                s.last_response
                    .as_mut()
                    .unwrap()
                    .command
                    .as_mut()
                    .unwrap()
                    .aileron += 0.1
            }),
        ),
        refused(
            "snapshot.last_response",
            edited(&|s| s.last_response = None),
        ),
        refused("snapshot.session", edited(&|s| s.session = None)),
    ] {
        let status = client
            .restore_session(restore(snapshot, "dst", false))
            .await
            .unwrap_err();
        assert_eq!(status.code(), Code::InvalidArgument, "{field}: {status:?}");
        assert_eq!(violated_fields(&status), [field]);
    }
    let status = client
        .restore_session(proto::RestoreSessionRequest::default())
        .await
        .unwrap_err();
    assert_eq!(violated_fields(&status), ["snapshot"]);
    let status = client
        .get_session(proto::GetSessionRequest {
            session_id: "dst".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::NotFound, "nothing was created");

    // An id in use is ALREADY_EXISTS unless `replace`.
    create(&mut client, "taken", ControllerKind::Cascade).await;
    let status = client
        .restore_session(restore(good.clone(), "taken", false))
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::AlreadyExists);
    assert_eq!(
        session_info(&mut client, "taken").await.kind(),
        ControllerKind::Cascade
    );
    client
        .restore_session(restore(good, "taken", true))
        .await
        .unwrap();
    let replaced = session_info(&mut client, "taken").await;
    assert_eq!(
        (replaced.kind(), replaced.last_sequence),
        (ControllerKind::Composite, 10)
    );
}

#[tokio::test]
async fn a_description_that_sets_a_field_since_retired_still_agrees() {
    // A snapshot taken before `yaw_time_constant` was retired still carries
    // it in its description: the state is the same, so it restores.
    let server = TestServer::start().await;
    let mut client = server.client().await;
    create(&mut client, "old", ControllerKind::Cascade).await;
    client.step(step_request("old", 1)).await.unwrap();
    let mut old = snapshot(&mut client, "old").await;
    let config = old.session.as_mut().unwrap().config.as_mut().unwrap();
    let Some(proto::controller_config::Kind::Cascade(c)) = config.kind.as_mut() else {
        panic!("a cascade configuration: {config:?}")
    };
    #[allow(deprecated)]
    {
        c.yaw_time_constant = Some(2.0);
    }
    client
        .restore_session(restore(old, "restored", false))
        .await
        .unwrap();
    assert_eq!(session_info(&mut client, "restored").await.last_sequence, 1);
}
