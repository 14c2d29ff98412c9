//! Properties over random inputs (proptest), for every controller kind and
//! preset:
//! - any finite input inside the operating envelope below keeps every
//!   output finite and every command within its surface limits;
//! - any rejected step (a bad value, a bad time step, a stale or zero
//!   sequence) leaves the session bit-for-bit as it was, and the session
//!   then steps exactly like a twin that never saw the bad request.
//!
//! The envelope (docs/reliability.md): |roll|, |pitch| <= 1.2 rad, any yaw
//! in [-pi, pi]; gyro rates within 5 rad/s or absent (present for a kind
//! that requires them); airspeed 8 to 60 m/s
//! or absent; reference |roll|, |pitch| <= 0.8 rad, any yaw; reference
//! rates within 1 rad/s or absent; dt from 0.1 ms to the session's max_dt.

use nalgebra::Vector3;
use proptest::prelude::*;
use skyhold_control::{
    Controller, ControllerConfig, ControllerKind, StepInput, preset, preset_names,
};
use skyhold_server::session::Session;

fn presets() -> Vec<ControllerConfig> {
    ControllerKind::ALL
        .iter()
        .flat_map(|&kind| {
            preset_names(kind)
                .iter()
                .map(move |name| preset(kind, name).unwrap())
        })
        .collect()
}

fn surfaces(config: &ControllerConfig) -> ([f64; 3], [f64; 3]) {
    let s = config.surfaces();
    (
        [s.aileron.min, s.elevator.min, s.rudder.min],
        [s.aileron.max, s.elevator.max, s.rudder.max],
    )
}

fn vector(xy: f64, z: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-xy..=xy, -xy..=xy, -z..=z).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

/// One step inside the envelope; `dt_fraction` of the session's max_dt.
fn envelope_step() -> impl Strategy<Value = (f64, StepInput)> {
    let pi = std::f64::consts::PI;
    (
        0.001f64..=1.0,
        vector(1.2, pi),
        proptest::option::of(vector(5.0, 5.0)),
        proptest::option::of(8.0f64..=60.0),
        vector(0.8, pi),
        proptest::option::of(vector(1.0, 1.0)),
    )
        .prop_map(
            |(dt_fraction, attitude, gyro, airspeed, reference, reference_rates)| {
                (
                    dt_fraction,
                    StepInput {
                        dt: 0.0,
                        attitude,
                        gyro,
                        airspeed,
                        reference,
                        reference_rates,
                    },
                )
            },
        )
}

/// The step for `config`: its time step a fraction of the session's
/// max_dt, and gyro rates (at rest when drawn absent) for a kind that
/// requires them, since without them it refuses every step.
fn with_dt((fraction, mut input): (f64, StepInput), config: &ControllerConfig) -> StepInput {
    let max_dt = config.max_dt();
    input.dt = (fraction * max_dt).max(1e-4).min(max_dt);
    if config.kind().requires_gyro() {
        input.gyro.get_or_insert_with(Vector3::zeros);
    }
    input
}

/// How a request is bad.
#[derive(Debug, Clone)]
enum Bad {
    NonFinite { field: usize, value: f64 },
    Dt(f64),
    Airspeed(f64),
    StaleSequence,
    ZeroSequence,
}

fn bad() -> impl Strategy<Value = Bad> {
    let non_finite = prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)];
    prop_oneof![
        (0usize..12, non_finite).prop_map(|(field, value)| Bad::NonFinite { field, value }),
        prop_oneof![Just(0.0), Just(-0.01), Just(f64::NAN), 10.0f64..1e6].prop_map(Bad::Dt),
        prop_oneof![Just(0.0), -100.0f64..0.0, Just(f64::NAN)].prop_map(Bad::Airspeed),
        Just(Bad::StaleSequence),
        Just(Bad::ZeroSequence),
    ]
}

fn spoil(mut input: StepInput, bad: &Bad) -> StepInput {
    match *bad {
        Bad::NonFinite { field, value } => {
            let (vector, i) = match field / 3 {
                0 => (&mut input.attitude, field % 3),
                1 => (input.gyro.get_or_insert_with(Vector3::zeros), field % 3),
                2 => (&mut input.reference, field % 3),
                _ => (
                    input.reference_rates.get_or_insert_with(Vector3::zeros),
                    field % 3,
                ),
            };
            vector[i] = value;
        }
        Bad::Dt(dt) => input.dt = dt,
        Bad::Airspeed(v) => input.airspeed = Some(v),
        Bad::StaleSequence | Bad::ZeroSequence => {}
    }
    input
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn inside_the_envelope_every_output_is_finite_and_every_command_within_its_limits(
        steps in proptest::collection::vec(envelope_step(), 1..80)
    ) {
        for config in presets() {
            let mut controller = Controller::new(&config).unwrap();
            let (lo, hi) = surfaces(&config);
            for step in &steps {
                let input = with_dt(*step, &config);
                let out = controller.step(&input);
                prop_assert!(out.is_ok(), "{:?} refused {:?}: {:?}", config.kind(), input, out);
                let out = out.unwrap();
                for i in 0..3 {
                    prop_assert!(out.command[i].is_finite());
                    prop_assert!(out.command[i] >= lo[i] && out.command[i] <= hi[i], "{:?}", out.command);
                    prop_assert!(out.unsaturated[i].is_finite());
                    prop_assert!(out.tracking_error[i].is_finite());
                }
            }
        }
    }

    #[test]
    fn a_rejected_step_leaves_the_session_bit_for_bit_as_it_was(
        before in proptest::collection::vec(envelope_step(), 1..30),
        bad in bad(),
        after in proptest::collection::vec(envelope_step(), 1..10),
    ) {
        for config in presets() {
            let new = || Session::new("p".into(), "default".into(), Controller::new(&config).unwrap(), None);
            let (mut session, mut twin) = (new(), new());
            let mut sequence = 0;
            for step in &before {
                sequence += 1;
                let input = with_dt(*step, &config);
                session.step(sequence, 0, Ok(input)).unwrap();
                twin.step(sequence, 0, Ok(input)).unwrap();
            }
            let state = format!("{:?}", session.snapshot());
            let input = spoil(with_dt(after[0], &config), &bad);
            let attempt = match bad {
                Bad::StaleSequence if sequence > 1 => sequence - 1,
                Bad::ZeroSequence => 0,
                // A stale sequence needs two steps behind it; else a bad value.
                _ => sequence + 1,
            };
            let refused = session.step(attempt, 0, Ok(input));
            if attempt == sequence + 1 && matches!(bad, Bad::StaleSequence) {
                // Nothing was spoiled: a valid step, taken by both.
                let taken = refused.unwrap();
                let twin_taken = twin.step(attempt, 0, Ok(with_dt(after[0], &config))).unwrap();
                prop_assert_eq!(taken.output, twin_taken.output);
                sequence += 1;
            } else {
                prop_assert!(refused.is_err(), "{:?} accepted {:?}", bad, refused);
                prop_assert_eq!(&state, &format!("{:?}", session.snapshot()));
            }
            for step in &after[1..] {
                sequence += 1;
                let input = with_dt(*step, &config);
                let a = session.step(sequence, 0, Ok(input)).unwrap();
                let b = twin.step(sequence, 0, Ok(input)).unwrap();
                prop_assert_eq!(a.output, b.output);
                prop_assert_eq!(a.step_index, b.step_index);
            }
        }
    }
}
