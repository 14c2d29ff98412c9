//! One control step per controller kind (default presets, with gyro and
//! airspeed), on a state warmed up by a few hundred steps.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use skyhold_control::{Controller, ControllerKind, StepInput, preset};
use std::hint::black_box;

fn input(k: usize) -> StepInput {
    let t = k as f64 * 0.01;
    StepInput {
        dt: 0.01,
        attitude: Vector3::new(0.3 * t.sin(), 0.05 + 0.05 * t.cos(), 0.1 * t.sin()),
        gyro: Some(Vector3::new(0.3 * t.cos(), -0.05 * t.sin(), 0.1 * t.cos())),
        airspeed: Some(25.0),
        reference: Vector3::new(0.35, 0.13, 0.17),
        reference_rates: None,
    }
}

fn bench(c: &mut Criterion) {
    let inputs: Vec<StepInput> = (0..1000).map(input).collect();
    for kind in ControllerKind::ALL {
        let mut controller = Controller::new(&preset(kind, "default").unwrap()).unwrap();
        for i in &inputs[..300] {
            controller.step(i).unwrap();
        }
        let mut k = 300;
        c.bench_function(&format!("step/{kind}"), |b| {
            b.iter(|| {
                k = if k + 1 < inputs.len() { k + 1 } else { 300 };
                black_box(controller.step(black_box(&inputs[k])).unwrap())
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
