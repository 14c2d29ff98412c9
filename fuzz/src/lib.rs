//! What the fuzz targets check, one function per target; each target in
//! `fuzz_targets/` is a one-line call into here.
//!
//! Inputs are framed as `[kind: u8][length: u16 LE][that many bytes]...`,
//! so that one input is a sequence of requests (create, step, step again,
//! reset...) and libFuzzer's mutations keep whole messages apart. The seed
//! corpus (`fuzz/corpus/<target>/`) is written by `fuzz/seeds.py`.

use std::sync::{Arc, OnceLock};

use prost::Message;
use skyhold_control::{Controller, ControllerKind, preset, preset_names};
use skyhold_proto as proto;
use skyhold_proto::control_service_server::ControlService as _;
use skyhold_server::service::ControlService;
use skyhold_server::service::convert::overlay;
use skyhold_server::service::status::MAX_MESSAGE_BYTES;
use skyhold_server::session::{Caller, SessionStore, StoreConfig};
use tonic::{Code, Request};

/// The pieces of a framed input.
pub fn frames(data: &[u8]) -> impl Iterator<Item = (u8, &[u8])> {
    let mut rest = data;
    std::iter::from_fn(move || {
        let (&kind, tail) = rest.split_first()?;
        let (len, tail) = match tail {
            [a, b, tail @ ..] => (usize::from(u16::from_le_bytes([*a, *b])), tail),
            _ => (tail.len(), &[][..]),
        };
        let (body, tail) = tail.split_at(len.min(tail.len()));
        rest = tail;
        Some((kind, body))
    })
}

fn runtime() -> &'static tokio::runtime::Runtime {
    static RT: OnceLock<tokio::runtime::Runtime> = OnceLock::new();
    RT.get_or_init(|| {
        tokio::runtime::Builder::new_current_thread()
            .build()
            .expect("runtime")
    })
}

/// The sessions every input starts with, one per kind.
const SESSIONS: [(&str, proto::ControllerKind); 4] = [
    ("composite", proto::ControllerKind::Composite),
    ("backstepping", proto::ControllerKind::Backstepping),
    ("cascade", proto::ControllerKind::Cascade),
    ("indi", proto::ControllerKind::Indi),
];

/// Codes a request can earn by itself; anything else is a server bug.
fn is_clients_error(code: Code) -> bool {
    matches!(
        code,
        Code::InvalidArgument
            | Code::NotFound
            | Code::AlreadyExists
            | Code::ResourceExhausted
            | Code::FailedPrecondition
    )
}

fn check_status(status: &tonic::Status) {
    assert!(is_clients_error(status.code()), "{status:?}");
    assert!(status.message().len() <= MAX_MESSAGE_BYTES, "{status:?}");
}

fn check_step_error(error: &proto::StepError) {
    assert!(is_clients_error(Code::from(error.code)), "{error:?}");
}

fn check_step(step: &proto::StepResponse) {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if let Some(c) = &step.command {
        assert!(finite(&[c.aileron, c.elevator, c.rudder]), "{step:?}");
    }
    if let Some(e) = &step.estimates
        && let Some(a) = &e.attitude
    {
        assert!(finite(&[a.roll, a.pitch, a.yaw]), "{step:?}");
    }
}

/// The state of a session, to compare before and after a refused request.
fn state_of(store: &SessionStore, id: &str) -> Option<String> {
    store
        .snapshot(&Caller::Anonymous, id)
        .ok()
        .map(|s| format!("{s:?}"))
}

/// The `requests` target.
pub fn requests(data: &[u8]) {
    let store = Arc::new(SessionStore::new(StoreConfig {
        max_sessions: 16,
        idle_ttl: None,
        checkpoint_every: 1000,
        // A pool per input would cost more than the input; the split's
        // answers are the serial ones (tests/service/steps.rs).
        batch_threads: 1,
    }));
    let service = ControlService::new(store.clone(), 64 * 1024);
    runtime().block_on(async {
        for (id, kind) in SESSIONS {
            service
                .create_session(Request::new(proto::CreateSessionRequest {
                    session_id: id.into(),
                    kind: kind as i32,
                    ..Default::default()
                }))
                .await
                .expect("seed session");
        }
        for (kind, body) in frames(data).take(64) {
            handle(&service, &store, kind, body).await;
        }
    });
}

async fn handle(service: &ControlService, store: &SessionStore, kind: u8, body: &[u8]) {
    macro_rules! unary {
        ($ty:ty, $method:ident) => {{
            let Ok(req) = <$ty>::decode(body) else { return };
            if let Err(status) = service.$method(Request::new(req)).await {
                check_status(&status);
            }
        }};
    }
    match kind % 7 {
        0 => unary!(proto::CreateSessionRequest, create_session),
        1 => unary!(proto::GetSessionRequest, get_session),
        2 => unary!(proto::ListSessionsRequest, list_sessions),
        3 => unary!(proto::ResetSessionRequest, reset_session),
        4 => unary!(proto::DeleteSessionRequest, delete_session),
        5 => {
            let Ok(req) = proto::StepRequest::decode(body) else {
                return;
            };
            let before = state_of(store, &req.session_id);
            match service.step(Request::new(req.clone())).await {
                Ok(response) => check_step(response.get_ref()),
                Err(status) => {
                    check_status(&status);
                    assert_eq!(
                        before,
                        state_of(store, &req.session_id),
                        "refused step changed the session"
                    );
                }
            }
        }
        _ => {
            let Ok(req) = proto::StepBatchRequest::decode(body) else {
                return;
            };
            match service.step_batch(Request::new(req)).await {
                Ok(response) => {
                    for result in &response.get_ref().results {
                        match &result.result {
                            Some(proto::step_batch_result::Result::Step(s)) => check_step(s),
                            Some(proto::step_batch_result::Result::Error(e)) => check_step_error(e),
                            None => panic!("a batch item without an answer"),
                        }
                    }
                }
                Err(status) => check_status(&status),
            }
        }
    }
}

/// A fixed, gentle manoeuvre to fly a fuzzed configuration with, in steps
/// of 10 ms (or `max_dt` if shorter).
fn input(k: u32, max_dt: f64) -> skyhold_control::StepInput {
    let v3 = nalgebra::Vector3::new;
    let t = f64::from(k) * 0.01;
    skyhold_control::StepInput {
        dt: max_dt.min(0.01),
        attitude: v3(0.1 * t.sin(), 0.05, 0.02 * t),
        gyro: Some(v3(0.1 * t.cos(), 0.0, 0.02)),
        airspeed: Some(25.0),
        reference: v3(0.2, 0.1, 0.05),
        reference_rates: None,
    }
}

/// The `config` target.
pub fn config(data: &[u8]) {
    let Ok(overrides) = proto::ControllerConfig::decode(data) else {
        return;
    };
    for kind in ControllerKind::ALL {
        for name in preset_names(kind) {
            let mut config = preset(kind, name).expect("preset");
            let violations = overlay(&mut config, Some(&overrides));
            if !violations.is_empty() {
                assert!(violations.iter().all(|v| !v.field.is_empty()));
                continue;
            }
            let Ok(mut controller) = Controller::new(&config) else {
                continue;
            };
            let max_dt = config.max_dt();
            for k in 1..=20 {
                match controller.step(&input(k, max_dt)) {
                    Ok(out) => {
                        assert!(out.command.iter().all(|x| x.is_finite()));
                        let (lo, hi) = surface_bounds(&config);
                        for i in 0..3 {
                            assert!(
                                out.command[i] >= lo[i] - 1e-12 && out.command[i] <= hi[i] + 1e-12,
                                "{out:?}"
                            );
                        }
                    }
                    Err(skyhold_control::Error::NonFiniteState) => {}
                    Err(other) => panic!("a valid input refused: {other:?}"),
                }
            }
        }
    }
}

fn surface_bounds(config: &skyhold_control::ControllerConfig) -> ([f64; 3], [f64; 3]) {
    let s = config.surfaces();
    (
        [s.aileron.min, s.elevator.min, s.rudder.min],
        [s.aileron.max, s.elevator.max, s.rudder.max],
    )
}

/// The `snapshot` target: any bytes, read as a stored checkpoint, as its
/// CBOR payload (past a header, or alone: the checksum keeps most mutations
/// out of the payload otherwise) and as a step-log record. Each is refused
/// with a reason or reads back to a session that re-encodes to the same
/// session and steps (an error is fine, a panic is not).
pub fn snapshot(data: &[u8]) {
    use skyhold_server::session::{Session, checkpoint, step_log};
    let header = checkpoint::encode_header_len();
    let decoded = [
        checkpoint::decode(data),
        checkpoint::decode_payload(data),
        checkpoint::decode_payload(data.get(header..).unwrap_or_default()),
    ];
    for snapshot in decoded.into_iter().flatten() {
        // Bit for bit (a forged snapshot may hold NaNs, which `==` would refuse).
        let bytes = checkpoint::encode(&snapshot);
        let again = checkpoint::decode(&bytes).expect("re-encoded reads back");
        assert_eq!(
            checkpoint::encode(&again),
            bytes,
            "a session re-encodes to itself"
        );
        let Ok(mut session) = Session::restore(snapshot) else {
            continue;
        };
        let next = session.last_sequence().saturating_add(1);
        let _ = session.step(next, 0, Ok(input(1, 0.01)));
    }
    if let Ok(record) = step_log::decode(data) {
        assert_eq!(
            step_log::to_bytes(&record),
            data,
            "a record re-encodes to its bytes"
        );
    }
}
