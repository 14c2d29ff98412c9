//! The seed corpus of the fuzz targets (`fuzz/corpus/<target>/`), made from
//! the same requests the service tests send, in the framing of
//! `fuzz/src/lib.rs` (`[kind: u8][length: u16 LE][message]...`). The test
//! fails when the committed seeds differ from these;
//! `SKYHOLD_WRITE_CORPUS=1 cargo test --release --test service fuzz_corpus` writes
//! them (after a change to the contract, say).

use crate::common;

use std::collections::BTreeMap;
use std::path::PathBuf;

use common::{create_request, step_request};
use prost::Message;
use skyhold_proto as proto;
use skyhold_proto::ControllerKind;
use skyhold_server::service::convert::ToProto;

/// Frame kinds, as `fuzz/src/lib.rs` reads them.
const CREATE: u8 = 0;
const GET: u8 = 1;
const LIST: u8 = 2;
const RESET: u8 = 3;
const DELETE: u8 = 4;
const STEP: u8 = 5;
const BATCH: u8 = 6;

fn frame(out: &mut Vec<u8>, kind: u8, message: &impl Message) {
    let body = message.encode_to_vec();
    out.push(kind);
    out.extend_from_slice(&u16::try_from(body.len()).unwrap().to_le_bytes());
    out.extend_from_slice(&body);
}

fn request_seeds() -> BTreeMap<String, Vec<u8>> {
    let mut seeds = BTreeMap::new();
    // The sessions the `request` target starts with.
    for id in ["composite", "backstepping", "cascade"] {
        let mut flight = Vec::new();
        for k in 1..=5 {
            frame(&mut flight, STEP, &step_request(id, k));
        }
        frame(&mut flight, STEP, &step_request(id, 5));
        frame(&mut flight, STEP, &step_request(id, 3));
        frame(
            &mut flight,
            RESET,
            &proto::ResetSessionRequest {
                session_id: id.into(),
            },
        );
        frame(&mut flight, STEP, &step_request(id, 1));
        seeds.insert(format!("flight-{id}"), flight);
    }
    let mut lifecycle = Vec::new();
    frame(
        &mut lifecycle,
        CREATE,
        &create_request("new", ControllerKind::Composite),
    );
    frame(
        &mut lifecycle,
        CREATE,
        &proto::CreateSessionRequest {
            preset: "paper".into(),
            ..create_request("", ControllerKind::Composite)
        },
    );
    frame(
        &mut lifecycle,
        GET,
        &proto::GetSessionRequest {
            session_id: "new".into(),
        },
    );
    frame(
        &mut lifecycle,
        LIST,
        &proto::ListSessionsRequest {
            page_size: 2,
            page_token: String::new(),
        },
    );
    frame(
        &mut lifecycle,
        DELETE,
        &proto::DeleteSessionRequest {
            session_id: "new".into(),
        },
    );
    seeds.insert("lifecycle".into(), lifecycle);
    let mut batch = Vec::new();
    frame(
        &mut batch,
        BATCH,
        &proto::StepBatchRequest {
            steps: vec![
                step_request("composite", 1),
                step_request("cascade", 1),
                step_request("composite", 2),
            ],
            view: proto::ResponseView::Commands as i32,
        },
    );
    seeds.insert("batch".into(), batch);
    seeds
}

fn config_seeds() -> BTreeMap<String, Vec<u8>> {
    let mut seeds = BTreeMap::new();
    for kind in skyhold_control::ControllerKind::ALL {
        for name in skyhold_control::preset_names(kind) {
            let config = skyhold_control::preset(kind, name).unwrap();
            seeds.insert(format!("{kind}-{name}"), config.to_proto().encode_to_vec());
        }
    }
    seeds
}

/// Checkpoints of a session of each kind after a short flight (the one
/// non-reproducible value, the compute time, zeroed), and a step-log record.
fn snapshot_seeds() -> BTreeMap<String, Vec<u8>> {
    use skyhold_server::service::convert::step_input;
    use skyhold_server::session::{Session, checkpoint, step_log};
    let mut seeds = BTreeMap::new();
    for kind in skyhold_control::ControllerKind::ALL {
        let config = skyhold_control::preset(kind, "default").unwrap();
        let controller = skyhold_control::Controller::new(&config).unwrap();
        let mut session = Session::new(kind.to_string(), "default".into(), controller, None);
        for k in 1..=5 {
            session
                .step(k, 0, step_input(&step_request("s", k)))
                .unwrap();
        }
        let mut snapshot = session.snapshot();
        if let Some(last) = &mut snapshot.last {
            last.compute_time_ns = 0;
        }
        seeds.insert(format!("checkpoint-{kind}"), checkpoint::encode(&snapshot));
    }
    let record = step_input(&step_request("s", 1)).unwrap();
    seeds.insert("step-record".into(), step_log::to_bytes(&record));
    seeds
}

#[test]
fn the_committed_seed_corpus_is_the_one_these_requests_make() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus");
    let write = std::env::var_os("SKYHOLD_WRITE_CORPUS").is_some();
    for (target, seeds) in [
        ("request", request_seeds()),
        ("config", config_seeds()),
        ("snapshot", snapshot_seeds()),
    ] {
        let dir = root.join(target);
        if write {
            std::fs::create_dir_all(&dir).unwrap();
        }
        for (name, bytes) in seeds {
            let path = dir.join(&name);
            if write {
                std::fs::write(&path, &bytes).unwrap();
            }
            let committed = std::fs::read(&path).unwrap_or_else(|_| {
                panic!("{} is missing: run SKYHOLD_WRITE_CORPUS=1 cargo test --release --test service fuzz_corpus", path.display())
            });
            assert_eq!(
                committed,
                bytes,
                "{} is stale: write the corpus again",
                path.display()
            );
        }
    }
}
