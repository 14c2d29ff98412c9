//! The server's per-step message work apart from the controller: decoding a
//! request and converting it to a `StepInput`, and converting a step record
//! to a response and encoding it; one step, a batch of 1,000, and the same
//! 1,000 steps as a formation's columns (`codec/formation_1000`, beside
//! `codec/batch_1000` in the same run).
//!
//! `cargo bench --bench codec`

use std::hint::black_box;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use prost::Message;

use skyhold_bench::workload::{BatchFeed, SessionFeed};
use skyhold_control::{Controller, ControllerKind, preset};
use skyhold_proto::{FormationStep, StepFormationRequest, step_formation_request};
use skyhold_proto::{
    StepBatchRequest, StepBatchResponse, StepBatchResult, StepRequest, step_batch_result,
};
use skyhold_server::service::convert::{
    formation_answer, formation_rows, step_input, step_response,
};
use skyhold_server::session::StepRecord;

const BATCH: usize = 1000;

/// A real step record of a composite session a few steps in.
fn record(feed: &mut SessionFeed) -> StepRecord {
    let mut controller =
        Controller::new(&preset(ControllerKind::Composite, "default").unwrap()).unwrap();
    let mut output = None;
    for _ in 0..10 {
        let input = step_input(&feed.next_step()).unwrap();
        output = Some(controller.step(&input).unwrap());
    }
    StepRecord {
        sequence: feed.sequence(),
        step_index: feed.sequence(),
        output: output.unwrap(),
        compute_time_ns: 1234,
        // As a server with a state store (the default) answers.
        durable_sequence: Some(feed.sequence().saturating_sub(1)),
    }
}

fn one_step(c: &mut Criterion) {
    let mut feed = SessionFeed::new("bench-0-stream-0".into(), 0.001, 0);
    let request = feed.next_step().encode_to_vec();
    let record = record(&mut feed);
    let response_len = step_response("bench-0-stream-0".into(), &record).encoded_len();
    eprintln!(
        "codec: StepRequest {} bytes, StepResponse {response_len} bytes on the wire",
        request.len()
    );
    let mut group = c.benchmark_group("codec/step");
    group.throughput(Throughput::Elements(1));
    group.bench_function("decode_request", |b| {
        b.iter(|| {
            let req = StepRequest::decode(black_box(request.as_slice())).unwrap();
            black_box(step_input(&req).unwrap());
            req
        })
    });
    let mut buf = Vec::with_capacity(1024);
    group.bench_function("encode_response", |b| {
        b.iter(|| {
            let response = step_response(
                black_box("bench-0-stream-0").to_string(),
                black_box(&record),
            );
            buf.clear();
            response.encode(&mut buf).unwrap();
            black_box(buf.len())
        })
    });
    group.finish();
}

fn batch(c: &mut Criterion) {
    let ids: Vec<String> = (0..BATCH).map(|i| format!("bench-0-batch-{i}")).collect();
    let request = BatchFeed::new(SessionFeed::many(&ids, 0.001))
        .next_batch()
        .encode_to_vec();
    let mut feed = SessionFeed::new("bench-0-batch-0".into(), 0.001, 0);
    let record = record(&mut feed);
    let mut group = c.benchmark_group("codec/batch_1000");
    group.throughput(Throughput::Elements(BATCH as u64));
    group.bench_function("decode_request", |b| {
        b.iter(|| {
            let req = StepBatchRequest::decode(black_box(request.as_slice())).unwrap();
            for step in &req.steps {
                black_box(step_input(step).unwrap());
            }
            req
        })
    });
    group.bench_function("encode_response", |b| {
        b.iter_batched(
            || ids.clone(),
            |ids| {
                let results = ids
                    .into_iter()
                    .map(|id| StepBatchResult {
                        result: Some(step_batch_result::Result::Step(step_response(id, &record))),
                    })
                    .collect();
                black_box(StepBatchResponse { results }.encode_to_vec())
            },
            BatchSize::SmallInput,
        )
    });
    group.finish();
}

fn le(values: impl IntoIterator<Item = f64>) -> Vec<u8> {
    values.into_iter().flat_map(f64::to_le_bytes).collect()
}

/// The batch's 1,000 steps as one formation step: the same numbers, in columns.
fn formation(c: &mut Criterion) {
    let ids: Vec<String> = (0..BATCH).map(|i| format!("bench-0-batch-{i}")).collect();
    let steps = BatchFeed::new(SessionFeed::many(&ids, 0.001))
        .next_batch()
        .steps;
    let vector = |f: fn(&StepRequest) -> [f64; 3]| le(steps.iter().flat_map(f));
    let columns = FormationStep {
        sequence: steps
            .iter()
            .flat_map(|s| s.sequence.to_le_bytes())
            .collect(),
        previous_sequence: Vec::new(),
        dt: le(steps.iter().map(|s| s.dt)),
        attitude: vector(|s| {
            let a = s.attitude.unwrap();
            [a.roll, a.pitch, a.yaw]
        }),
        gyro: vector(|s| {
            let g = s.gyro.unwrap();
            [g.p, g.q, g.r]
        }),
        airspeed: le(steps.iter().map(|s| s.airspeed.unwrap())),
        reference: vector(|s| {
            let r = s.reference.unwrap();
            [r.roll, r.pitch, r.yaw]
        }),
        reference_rates: Vec::new(),
    };
    let request = StepFormationRequest {
        message: Some(step_formation_request::Message::Step(columns)),
    }
    .encode_to_vec();
    let mut feed = SessionFeed::new("bench-0-batch-0".into(), 0.001, 0);
    let record = record(&mut feed);
    let mut group = c.benchmark_group("codec/formation_1000");
    group.throughput(Throughput::Elements(BATCH as u64));
    group.bench_function("decode_request", |b| {
        b.iter(|| {
            let req = StepFormationRequest::decode(black_box(request.as_slice())).unwrap();
            let Some(step_formation_request::Message::Step(step)) = &req.message else {
                panic!("the request is a step")
            };
            black_box(formation_rows(step, BATCH).unwrap())
        })
    });
    for (name, estimates) in [("encode_answer", false), ("encode_answer_estimates", true)] {
        group.bench_function(name, |b| {
            b.iter_batched(
                || vec![Ok(record); BATCH],
                |outcomes| black_box(formation_answer(outcomes, estimates, true).encode_to_vec()),
                BatchSize::SmallInput,
            )
        });
    }
    group.finish();
}

criterion_group!(benches, one_step, batch, formation);
criterion_main!(benches);
