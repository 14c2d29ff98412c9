//! The control API: validation with field paths, state untouched on error,
//! determinism, snapshots, presets and reset.

use nalgebra::Vector3;
use skyhold_control::Error;
use skyhold_control::{Controller, ControllerConfig, ControllerKind, Range, StepInput, preset};

fn input(k: usize) -> StepInput {
    let t = k as f64 * 0.01;
    StepInput {
        dt: 0.01,
        attitude: Vector3::new(0.1 * t.sin(), 0.05, -3.1 - 0.05 * t),
        gyro: Some(Vector3::new(0.1 * t.cos(), 0.0, -0.05)),
        airspeed: Some(25.0),
        reference: Vector3::new(0.2, 0.08, 3.1),
        reference_rates: None,
    }
}

fn fields(e: Error) -> Vec<String> {
    match e {
        Error::InvalidArgument(v) => v.into_iter().map(|v| v.field).collect(),
        other => panic!("expected InvalidArgument, got {other:?}"),
    }
}

#[test]
fn presets_are_valid_and_unknown_names_are_rejected() {
    for kind in ControllerKind::ALL {
        let cfg = preset(kind, "default").unwrap();
        assert!(cfg.validate().is_empty(), "{kind:?}: {:?}", cfg.validate());
        assert_eq!(Controller::new(&cfg).unwrap().kind(), kind);
    }
    assert!(
        preset(ControllerKind::Composite, "paper")
            .unwrap()
            .validate()
            .is_empty()
    );
    assert_eq!(
        fields(preset(ControllerKind::Cascade, "paper").unwrap_err()),
        ["preset"]
    );
}

#[test]
fn config_validation_lists_every_violation_with_its_path() {
    let ControllerConfig::Composite(mut c) = preset(ControllerKind::Composite, "default").unwrap()
    else {
        unreachable!()
    };
    c.tracking.ke1.roll = -1.0;
    c.observer.c1.yaw = f64::NAN;
    c.surfaces.rudder = Range {
        min: 0.3,
        max: -0.3,
    };
    c.rbf.attitude_centres = 10;
    c.max_dt = 0.0;
    c.effectiveness.nominal.q.elevator = 0.0;
    // A bias fit needs a healthy period to fit over.
    c.fault.estimate_gyro_bias = true;
    c.fault.reference_window = 0.0;
    let got = fields(Controller::new(&ControllerConfig::Composite(c)).unwrap_err());
    for want in [
        "tracking.ke1.roll",
        "observer.c1.yaw",
        "surfaces.rudder.max",
        "rbf.attitude_centres",
        "max_dt",
        "effectiveness.nominal.q.elevator",
        "fault.estimate_gyro_bias",
    ] {
        assert!(got.iter().any(|f| f == want), "missing {want} in {got:?}");
    }
}

#[test]
fn bad_inputs_name_their_fields_and_leave_the_state_unchanged() {
    for kind in ControllerKind::ALL {
        let mut c = Controller::new(&preset(kind, "default").unwrap()).unwrap();
        for k in 0..50 {
            c.step(&input(k)).unwrap();
        }
        let before = c.clone();
        let mut bad = input(50);
        bad.dt = 0.5;
        bad.attitude.y = f64::INFINITY;
        bad.gyro = Some(Vector3::new(0.0, f64::NAN, 0.0));
        bad.airspeed = Some(-1.0);
        bad.reference.z = f64::NAN;
        bad.reference_rates = Some(Vector3::new(0.0, f64::NAN, 0.0));
        let got = fields(c.step(&bad).unwrap_err());
        assert_eq!(
            got,
            [
                "dt",
                "attitude.pitch",
                "gyro.q",
                "airspeed",
                "reference.yaw",
                "reference_rates.pitch"
            ],
            "{kind:?}"
        );
        assert_eq!(c, before, "{kind:?}: state changed on error");
        // A valid step after the error continues exactly as if it never happened.
        let mut twin = before.clone();
        assert_eq!(c.step(&input(50)).unwrap(), twin.step(&input(50)).unwrap());
    }
}

#[test]
fn a_huge_value_is_repeated_in_exponent_form_not_in_its_301_digits() {
    let mut c = Controller::new(&preset(ControllerKind::Composite, "default").unwrap()).unwrap();
    let mut bad = input(0);
    bad.dt = 1e300;
    bad.airspeed = Some(-f64::MAX);
    let text = c.step(&bad).unwrap_err().to_string();
    assert!(
        text.contains("got 1e300") && text.contains("got -1.7976931348623157e308"),
        "{text}"
    );
    assert!(text.len() < 200, "{text}");
    // Ordinary values read as written.
    bad.dt = -0.5;
    bad.airspeed = None;
    assert!(c.step(&bad).unwrap_err().to_string().contains("got -0.5"));
}

#[test]
fn a_non_finite_result_is_an_error_and_commits_nothing() {
    // Finite but absurd inputs overflow the arithmetic.
    let mut c = Controller::new(&preset(ControllerKind::Composite, "default").unwrap()).unwrap();
    c.step(&input(0)).unwrap();
    let before = c.clone();
    let mut huge = input(1);
    huge.airspeed = Some(1e300); // (V / V_trim)^2 overflows
    assert!(matches!(c.step(&huge), Err(Error::NonFiniteState)));
    assert_eq!(c, before);
}

#[test]
fn runs_are_deterministic_and_snapshots_resume_exactly() {
    for kind in ControllerKind::ALL {
        let cfg = preset(kind, "default").unwrap();
        let mut a = Controller::new(&cfg).unwrap();
        let mut b = Controller::new(&cfg).unwrap();
        for k in 0..100 {
            assert_eq!(a.step(&input(k)).unwrap(), b.step(&input(k)).unwrap());
        }
        let snapshot = serde_json::to_string(&a).unwrap();
        let mut restored: Controller = serde_json::from_str(&snapshot).unwrap();
        for k in 100..200 {
            let (x, y) = (
                a.step(&input(k)).unwrap(),
                restored.step(&input(k)).unwrap(),
            );
            assert_eq!(x, y, "{kind:?} diverged after restore at step {k}");
        }
    }
}

#[test]
fn reset_returns_to_the_initial_state() {
    for kind in ControllerKind::ALL {
        let cfg = preset(kind, "default").unwrap();
        let fresh = Controller::new(&cfg).unwrap();
        let mut c = fresh.clone();
        for k in 0..30 {
            c.step(&input(k)).unwrap();
        }
        assert_ne!(c, fresh);
        c.reset();
        assert_eq!(c, fresh);
        assert_eq!(c.config(), cfg);
    }
}

#[test]
fn yaw_wraps_through_the_discontinuity() {
    // Measured yaw just past -pi, reference just below +pi: a 0.1 rad error, not 6.2.
    let mut c = Controller::new(&preset(ControllerKind::Composite, "default").unwrap()).unwrap();
    let out = c.step(&input(0)).unwrap();
    assert!(out.tracking_error.z.abs() < 0.2, "{}", out.tracking_error.z);
    assert!(
        out.estimates.attitude.z > -std::f64::consts::PI
            && out.estimates.attitude.z <= std::f64::consts::PI
    );
}

#[test]
fn fault_observability_follows_the_gyro() {
    let mut c = Controller::new(&preset(ControllerKind::Composite, "default").unwrap()).unwrap();
    assert!(c.step(&input(0)).unwrap().fault_observable);
    let mut no_gyro = input(1);
    no_gyro.gyro = None;
    assert!(!c.step(&no_gyro).unwrap().fault_observable);
}

#[test]
fn composite_state_fits_the_session_budget() {
    // 100,000 sessions in 1 GiB leaves about 10 KB each; the state stays well
    // under it (the least-squares covariance of G_hat and the bandwidths the
    // gains derive from took it past the first release's 6 KB).
    let size = std::mem::size_of::<Controller>();
    println!("Controller: {size} bytes");
    assert!(size <= 8 * 1024, "Controller is {size} bytes");
}
