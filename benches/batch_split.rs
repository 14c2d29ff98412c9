//! One `StepBatch` of 1,000 composite sessions in the session store (no
//! transport), stepped on 1 thread and split over every core: what the
//! split buys, measured against its own one-thread run.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use skyhold_control::{ControllerKind, StepInput};
use skyhold_server::session::{
    AnswerSize, BatchStep, Caller, NewSession, SessionStore, StoreConfig,
};

const SESSIONS: usize = 1000;

fn input(i: usize, k: u64) -> StepInput {
    let t = k as f64 * 0.01;
    StepInput {
        dt: 0.01,
        attitude: Vector3::new(0.3 * t.sin() + 1e-4 * i as f64, 0.05, 0.1 * t.sin()),
        gyro: Some(Vector3::new(0.3 * t.cos(), 0.0, 0.1 * t.cos())),
        airspeed: Some(25.0),
        reference: Vector3::new(0.35, 0.13, 0.17),
        reference_rates: None,
    }
}

fn store(threads: usize) -> (SessionStore, Vec<String>) {
    let store = SessionStore::new(StoreConfig {
        max_sessions: SESSIONS,
        idle_ttl: None,
        checkpoint_every: 1000,
        batch_threads: threads,
    });
    let ids: Vec<String> = (0..SESSIONS).map(|i| format!("drone-{i}")).collect();
    for id in &ids {
        let new = NewSession {
            id: id.clone(),
            kind: ControllerKind::Composite,
            preset: String::new(),
            airframe: None,
        };
        store
            .create(&Caller::Anonymous, new, |_| Vec::new())
            .unwrap();
    }
    (store, ids)
}

fn bench(c: &mut Criterion) {
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    let mut group = c.benchmark_group("batch_split");
    for threads in [1, cores] {
        let (store, ids) = store(threads);
        let mut k = 0u64;
        group.bench_function(format!("{SESSIONS}_composite/{threads}_threads"), |b| {
            b.iter(|| {
                k += 1;
                let steps = ids
                    .iter()
                    .enumerate()
                    .map(|(i, id)| BatchStep {
                        session_id: id,
                        sequence: k,
                        previous_sequence: 0,
                        input: Ok(input(i, k)),
                    })
                    .collect();
                let answer = AnswerSize {
                    bound: 0,
                    limit: usize::MAX,
                };
                black_box(store.step_batch(&Caller::Anonymous, steps, Vec::new(), answer))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
