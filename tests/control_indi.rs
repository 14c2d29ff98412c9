//! INDI's own rules in the control API: it needs a gyro (at creation and at
//! every step, both named `gyro`), its configuration is checked field by
//! field, and its hedges carry what the saturated surfaces could not do.

use nalgebra::Vector3;
use skyhold_control::{Controller, ControllerConfig, ControllerKind, Error, StepInput, preset};

fn indi() -> skyhold_control::IndiConfig {
    match preset(ControllerKind::Indi, "default").unwrap() {
        ControllerConfig::Indi(c) => c,
        other => panic!("the indi preset is {:?}", other.kind()),
    }
}

fn fields(e: Error) -> Vec<String> {
    match e {
        Error::InvalidArgument(v) => v.into_iter().map(|v| v.field).collect(),
        other => panic!("expected InvalidArgument, got {other:?}"),
    }
}

fn input(reference_roll: f64) -> StepInput {
    StepInput {
        dt: 0.01,
        attitude: Vector3::new(0.0, 0.05, 0.0),
        gyro: Some(Vector3::zeros()),
        airspeed: Some(25.0),
        reference: Vector3::new(reference_roll, 0.05, 0.0),
        reference_rates: None,
    }
}

#[test]
fn a_vehicle_without_a_gyro_is_refused_at_creation_by_the_field_gyro() {
    let mut c = indi();
    c.gyro = false;
    let got = fields(Controller::new(&ControllerConfig::Indi(c)).unwrap_err());
    assert_eq!(got, ["gyro"]);
}

#[test]
fn a_step_without_gyro_rates_is_refused_by_the_field_gyro_and_changes_nothing() {
    let mut c = Controller::new(&ControllerConfig::Indi(indi())).unwrap();
    c.step(&input(0.1)).unwrap();
    let before = c.clone();
    let mut no_gyro = input(0.1);
    no_gyro.gyro = None;
    assert_eq!(fields(c.step(&no_gyro).unwrap_err()), ["gyro"]);
    assert_eq!(c, before);
}

#[test]
fn bad_gains_and_filters_are_named_by_their_paths() {
    let mut c = indi();
    c.filter.bandwidth.pitch = 0.0;
    c.filter.damping = f64::NAN;
    c.rate_gain.yaw = -1.0;
    c.trim_airspeed = 0.0;
    c.effectiveness.q.elevator = 0.0;
    let got = fields(Controller::new(&ControllerConfig::Indi(c)).unwrap_err());
    for want in [
        "filter.bandwidth.pitch",
        "filter.damping",
        "rate_gain.yaw",
        "trim_airspeed",
        "effectiveness.q.elevator",
    ] {
        assert!(got.iter().any(|f| f == want), "missing {want} in {got:?}");
    }
}

#[test]
fn explicit_gains_that_break_the_bandwidth_rules_are_named() {
    let mut c = indi();
    // A filter too fast for 100 Hz at a 3x G error, and a rate loop no
    // faster than its attitude loop.
    c.filter.bandwidth.roll = 200.0;
    c.rate_gain.pitch = c.attitude_gain.pitch;
    let got = fields(Controller::new(&ControllerConfig::Indi(c)).unwrap_err());
    assert!(got.iter().any(|f| f == "filter.bandwidth.roll"), "{got:?}");
    assert!(got.iter().any(|f| f == "rate_gain.pitch"), "{got:?}");
}

#[test]
fn saturation_moves_the_hedged_reference_and_the_hedge_leaks_away_after() {
    let mut c = Controller::new(&ControllerConfig::Indi(indi())).unwrap();
    // A 60 deg roll demand from level: the aileron saturates at once.
    let mut out = c.step(&input(60f64.to_radians())).unwrap();
    for _ in 0..20 {
        out = c.step(&input(60f64.to_radians())).unwrap();
    }
    assert!(out.saturated[0], "{:?}", out.unsaturated);
    assert!(
        out.estimates.zeta2.x > 0.0,
        "rate hedge {}",
        out.estimates.zeta2
    );
    assert!(
        out.estimates.zeta1.x > 0.0,
        "attitude hedge {}",
        out.estimates.zeta1
    );
    // Back at the reference it measures, nothing saturates and the hedges decay.
    for _ in 0..300 {
        out = c.step(&input(0.0)).unwrap();
    }
    assert!(!out.saturated[0]);
    assert!(out.estimates.zeta1.norm() < 1e-3 && out.estimates.zeta2.norm() < 1e-3);
}
