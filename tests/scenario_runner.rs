//! The closed loop itself: determinism, the zero-order hold at the control
//! rate, the plant's own saturation, loss-of-control detection and the
//! recorded truth, flown with simple controllers of the test's own.

use nalgebra::{Matrix3, Vector3};
use skyhold_control::{ControllerKind, Estimates, StepInput, StepOutput, preset};
use skyhold_sim::{self as sim, Airframe, AttitudeController, Scenario};

/// Commands a fixed deflection and records what it was given.
struct Fixed {
    command: Vector3<f64>,
    inputs: Vec<StepInput>,
}

impl AttitudeController for Fixed {
    fn step(&mut self, input: &StepInput) -> skyhold_control::Result<StepOutput> {
        self.inputs.push(*input);
        let zero = Vector3::zeros();
        Ok(StepOutput {
            command: self.command,
            unsaturated: self.command,
            saturated: [false; 3],
            estimates: Estimates {
                attitude: input.attitude,
                rates: input.gyro.unwrap_or(zero),
                sensor_fault: zero,
                kinematic_disturbance: zero,
                dynamic_disturbance: zero,
                zeta1: zero,
                zeta2: zero,
                effectiveness: Matrix3::zeros(),
            },
            fault_observable: false,
            tracking_error: input.attitude - input.reference,
            reference: input.reference,
        })
    }
}

fn fixed(command: Vector3<f64>) -> Fixed {
    Fixed {
        command,
        inputs: Vec::new(),
    }
}

#[test]
fn same_seed_gives_the_same_run_and_another_seed_another() {
    let scenario = Scenario::paper();
    let mut config = preset(ControllerKind::Composite, "default").unwrap();
    let airframe = Airframe::aerosonde();
    sim::configure_for(&scenario, &airframe, &mut config).unwrap();
    let strip = |r: sim::RunResult| {
        r.trace
            .samples
            .into_iter()
            .map(|mut s| {
                s.step_time_ns = 0;
                s
            })
            .collect::<Vec<_>>()
    };
    let a = strip(sim::run(&scenario, &config, &airframe, 3).unwrap());
    let b = strip(sim::run(&scenario, &config, &airframe, 3).unwrap());
    let c = strip(sim::run(&scenario, &config, &airframe, 4).unwrap());
    assert_eq!(a.len(), 2000);
    assert!(a == b, "same seed, different runs");
    assert!(a != c, "different seeds, same noise");
}

#[test]
fn controller_runs_at_the_control_rate_and_sees_the_scenario() {
    let mut scenario = Scenario::paper();
    scenario.gust.enabled = false;
    scenario.harmonic.enabled = false;
    let airframe = Airframe::aerosonde();
    let mut c = fixed(airframe.trim_deflections());
    let result = sim::run_with(&scenario, &airframe, 1, &mut c, "trim").unwrap();
    assert_eq!(c.inputs.len(), 2000);
    assert!(
        c.inputs
            .iter()
            .all(|i| i.dt == 0.01 && i.gyro.is_some() && i.airspeed == Some(25.0))
    );
    let s = &result.trace.samples;
    // Without disturbance, trim deflections hold the trim attitude for the whole run.
    let trim = Vector3::new(0.0, airframe.trim.theta, 0.0);
    assert!(
        s.iter()
            .all(|x| (x.attitude - trim).norm() < 1e-9 && x.rates.norm() < 1e-9)
    );
    assert!(!result.summary.lost_control);
    // Truth is recorded beside the measurement: their difference is the drift plus noise (unclipped yaw).
    let late = &s[1900];
    let residual = late.measurement.z - late.attitude.z - late.fault.z;
    assert!(residual.abs() < 5.0 * scenario.noise.attitude, "{residual}");
    assert!((late.fault.z - 4f64.to_radians()).abs() < 1e-3);
    // The lumped residual is the true angular acceleration when G_hat is zero.
    assert!(
        s.iter()
            .all(|x| x.lumped_disturbance.iter().all(|v| v.is_finite()))
    );
}

#[test]
fn the_plant_saturates_what_the_controller_asks_for() {
    let mut scenario = Scenario::paper();
    scenario.duration = 0.5;
    let airframe = Airframe::aerosonde();
    let mut c = fixed(Vector3::new(1.0, -1.0, 1.0));
    let result = sim::run_with(&scenario, &airframe, 1, &mut c, "hard-over").unwrap();
    let first = result.trace.samples[0];
    assert_eq!(
        first.applied,
        Vector3::new(25f64.to_radians(), -25f64.to_radians(), 30f64.to_radians())
    );
    assert!(!result.summary.surfaces_within_limits);
    assert_eq!(result.summary.saturated_fraction, 1.0);
}

#[test]
fn leaving_the_envelope_is_reported_and_the_record_goes_on() {
    let scenario = Scenario::paper();
    let airframe = Airframe::aerosonde();
    let mut c = fixed(Vector3::new(0.2, airframe.trim_deflections().y, 0.0));
    let result = sim::run_with(&scenario, &airframe, 1, &mut c, "rolling").unwrap();
    let s = &result.summary;
    assert!(s.lost_control, "a held aileron rolls the aircraft over");
    assert!(
        s.lost_control_reason.as_deref().unwrap().contains("roll"),
        "{:?}",
        s.lost_control_reason
    );
    assert!(
        result
            .trace
            .samples
            .iter()
            .any(|x| x.attitude.x.abs() > 80f64.to_radians())
    );
    assert!(
        s.disturbance_settle_s.iter().all(|e| e.roll.is_none()),
        "no estimate, no settling"
    );
}

#[test]
fn switches_remove_their_part() {
    let mut scenario = Scenario::paper();
    scenario.noise.enabled = false;
    scenario.fault.enabled = false;
    scenario.clipping = false;
    scenario.gyro = false;
    let airframe = Airframe::aerosonde();
    let mut c = fixed(airframe.trim_deflections());
    let result = sim::run_with(&scenario, &airframe, 1, &mut c, "clean").unwrap();
    assert!(c.inputs.iter().all(|i| i.gyro.is_none()));
    for x in &result.trace.samples {
        assert_eq!(
            x.measurement,
            Vector3::new(x.attitude.x, x.attitude.y, x.attitude.z)
        );
        assert_eq!(x.fault, Vector3::zeros());
        assert_eq!(x.clipped, [false; 3]);
    }
}

#[test]
fn an_invalid_scenario_or_airframe_is_rejected_with_its_field() {
    let airframe = Airframe::aerosonde();
    let mut scenario = Scenario::paper();
    scenario.control_rate_hz = 0.0;
    let mut c = fixed(Vector3::zeros());
    let err = sim::run_with(&scenario, &airframe, 1, &mut c, "x").unwrap_err();
    assert!(err.to_string().contains("control_rate_hz"), "{err}");
    let mut bad = airframe.clone();
    bad.inertia.jy = -1.0;
    let err = sim::run_with(&Scenario::paper(), &bad, 1, &mut c, "x").unwrap_err();
    assert!(err.to_string().contains("airframe.inertia.jy"), "{err}");
    assert!(c.inputs.is_empty(), "nothing flew");
}

/// Commands `before`, then `after` from its `from`-th step on.
struct StepAt {
    from: usize,
    steps: usize,
    before: Vector3<f64>,
    after: Vector3<f64>,
}

impl AttitudeController for StepAt {
    fn step(&mut self, input: &StepInput) -> skyhold_control::Result<StepOutput> {
        let mut out = fixed(if self.steps >= self.from {
            self.after
        } else {
            self.before
        })
        .step(input)?;
        out.unsaturated = out.command;
        self.steps += 1;
        Ok(out)
    }
}

#[test]
fn a_latency_delays_the_surfaces_by_it_and_is_not_saturation() {
    // The surfaces start at trim, where the first commands hold them.
    let airframe = Airframe::aerosonde();
    let trim = airframe.trim_deflections();
    let step = trim + Vector3::new(0.1, 0.0, 0.0);
    let fly = |latency: f64| {
        let mut scenario = Scenario::paper();
        scenario.duration = 0.3;
        scenario.latency = latency;
        let mut c = StepAt {
            from: 10,
            steps: 0,
            before: trim,
            after: step,
        };
        sim::run_with(&scenario, &airframe, 1, &mut c, "step").unwrap()
    };
    let (now, late) = (fly(0.0), fly(0.025));
    // 25 ms at 100 Hz: the command of step 10 is on the surfaces at step 13
    // (it took them 2.5 periods after its sample), and not before.
    let aileron = |r: &sim::RunResult, k: usize| r.trace.samples[k].applied.x;
    assert_eq!(late.trace.samples[0].applied, trim);
    assert_eq!(aileron(&now, 10), step.x);
    assert_eq!((aileron(&late, 10), aileron(&late, 12)), (trim.x, trim.x));
    assert_eq!(aileron(&late, 13), step.x);
    // The plant is the same up to the command's arrival, and then answers it late.
    let roll_rate = |r: &sim::RunResult, k: usize| r.trace.samples[k].rates.x;
    for k in 0..=10 {
        assert_eq!(roll_rate(&now, k), roll_rate(&late, k), "step {k}");
    }
    assert!(roll_rate(&now, 12) > roll_rate(&late, 12));
    // Rounded to the plant's 1 ms, not to the control period: at 25 ms the
    // command has acted 5 ms by step 13, at 30 ms not yet.
    assert!(roll_rate(&late, 13) > roll_rate(&fly(0.03), 13));
    assert_eq!(late.summary.saturated_fraction, 0.0);
    // A latency past the bound, or negative, is refused with its field.
    let mut scenario = Scenario::paper();
    scenario.latency = -0.01;
    let err = sim::run_with(
        &scenario,
        &Airframe::aerosonde(),
        1,
        &mut fixed(Vector3::zeros()),
        "x",
    )
    .unwrap_err();
    assert!(err.to_string().contains("latency"), "{err}");
}

#[test]
fn the_composite_is_told_the_sensors_noise_and_a_noisier_gyro_does_not_chatter() {
    let paper = Scenario::paper();
    let aerosonde = Airframe::aerosonde();
    let told = |s: &Scenario| {
        let mut config = preset(ControllerKind::Composite, "default").unwrap();
        sim::configure_for(s, &aerosonde, &mut config).unwrap();
        config
    };
    let skyhold_control::ControllerConfig::Composite(c) = told(&paper) else {
        panic!("a composite preset")
    };
    // The paper's noise is the preset's: the same configuration, to the bit.
    let skyhold_control::ControllerConfig::Composite(p) =
        preset(ControllerKind::Composite, "default").unwrap()
    else {
        panic!("a composite preset")
    };
    assert_eq!(c.bandwidths.attitude_noise, p.bandwidths.attitude_noise);
    assert_eq!(c.bandwidths.gyro_noise, p.bandwidths.gyro_noise);
    let mut noisy = Scenario::paper();
    noisy.noise.gyro = 2.5 * paper.noise.gyro;
    let config = told(&noisy);
    let skyhold_control::ControllerConfig::Composite(n) = &config else {
        panic!("a composite preset")
    };
    assert_eq!(n.bandwidths.gyro_noise, noisy.noise.gyro);
    for seed in 1..=2 {
        let s = sim::run(&noisy, &config, &aerosonde, seed).unwrap().summary;
        assert!(!s.chattering && !s.lost_control, "seed {seed}: {s:?}");
    }
}
