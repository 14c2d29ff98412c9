//! Gains from bandwidths and the vehicle's model as the controller's model:
//! the derived gains meet the discrete-time rules for any airframe, the
//! rules reject what breaks them with the loop named, explicit gains still
//! override, and the `paper` preset stays raw.

use skyhold_control::{
    AirframeModel, Axes, AxisLoop, CompositeConfig, Controller, ControllerConfig, ControllerKind,
    Error, MAX_STEP_GAIN, RATE_OVER_ATTITUDE, preset,
};
use skyhold_sim::{Airframe, AirframeFile};

fn airframe(name: &str) -> Airframe {
    Airframe::from_file(format!(
        "{}/airframes/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn composite_for(model: &AirframeModel) -> CompositeConfig {
    let mut config = preset(ControllerKind::Composite, "default").unwrap();
    config.for_airframe(model).unwrap();
    match config {
        ControllerConfig::Composite(c) => c,
        _ => unreachable!("a composite preset"),
    }
}

fn fields(e: Error) -> Vec<String> {
    match e {
        Error::InvalidArgument(v) => v.into_iter().map(|v| v.field).collect(),
        other => panic!("expected InvalidArgument, got {other:?}"),
    }
}

fn axis(a: &Axes, i: usize) -> f64 {
    a.vector()[i]
}

/// The derived configuration's per-axis loop with a gyro, as `tuning` checks it.
fn loop_of(c: &CompositeConfig, i: usize, rho: f64) -> AxisLoop {
    AxisLoop {
        period: c.control_period,
        ke1: axis(&c.tracking.ke1, i),
        ke2: axis(&c.tracking.ke2, i),
        cross: axis(&c.tracking.cross_coupling, i),
        c1: axis(&c.observer.c1, i),
        c2: axis(&c.observer.c2, i),
        gyro_gain: axis(&c.observer.gyro_gain, i),
        k2: axis(&c.disturbance.k2, i),
        tau1: axis(&c.auxiliary.tau1, i),
        tau2: axis(&c.auxiliary.tau2, i),
        filter_time_constant: c.tracking.filter_time_constant,
        output_bandwidth: axis(&c.tracking.output_bandwidth, i),
        cancel_injections: c.tracking.cancel_injections,
        rho,
        damping: 0.0,
        stiffness: 0.0,
    }
}

#[test]
fn derived_gains_meet_the_rules_on_every_airframe_and_follow_its_authority() {
    let names = [
        "aerosonde",
        "aerosonde_first_edition",
        "aerosonde_heavy",
        "aerosonde_fast",
        "zagi_winglets",
    ];
    for name in names {
        let model = airframe(name);
        let c = composite_for(&model);
        assert!(Controller::new(&ControllerConfig::Composite(c)).is_ok());
        assert_eq!(c.effectiveness.nominal, model.nominal_effectiveness());
        assert_eq!(c.surfaces, model.surfaces);
        assert_eq!(c.effectiveness.trim_airspeed, model.trim.airspeed);
        let e = c.bandwidths.model_error;
        for i in 0..3 {
            let (ke1, ke2, l) = (
                axis(&c.tracking.ke1, i),
                axis(&c.tracking.ke2, i),
                axis(&c.observer.gyro_gain, i),
            );
            assert!(
                ke2 / e >= RATE_OVER_ATTITUDE * ke1 - 1e-9,
                "{name} axis {i}"
            );
            assert!(e * ke2 * c.control_period <= MAX_STEP_GAIN + 1e-9, "{name}");
            assert!(e * l * c.control_period <= MAX_STEP_GAIN + 1e-9, "{name}");
            // Stable for a true effectiveness from a third to three times the nominal.
            for rho in [1.0 / e, 1.0, e] {
                let modes = loop_of(&c, i, rho).modes().unwrap();
                assert!(
                    modes.iter().all(|&(r, _)| r < 1.0),
                    "{name} axis {i} rho {rho}: {modes:?}"
                );
            }
        }
    }
    // More authority carries faster loops (less of the noise reaches the
    // surfaces): the flying wing's pitch is faster than the heavy Aerosonde's.
    let zagi = composite_for(&airframe("zagi_winglets"));
    let heavy = composite_for(&airframe("aerosonde_heavy"));
    assert!(zagi.tracking.ke1.pitch > 1.5 * heavy.tracking.ke1.pitch);
}

#[test]
fn a_slower_control_rate_derives_slower_loops_within_the_per_step_limit() {
    let model = AirframeModel::aerosonde();
    let mut config = preset(ControllerKind::Composite, "default").unwrap();
    if let ControllerConfig::Composite(c) = &mut config {
        c.control_period = 0.04;
    }
    config.for_airframe(&model).unwrap();
    let ControllerConfig::Composite(slow) = config else {
        unreachable!()
    };
    let fast = composite_for(&model);
    let e = slow.bandwidths.model_error;
    assert!(slow.tracking.ke2.roll < fast.tracking.ke2.roll);
    assert!(e * slow.tracking.ke2.roll * 0.04 <= MAX_STEP_GAIN + 1e-9);
}

#[test]
fn breaking_a_rule_is_rejected_with_the_loop_named() {
    // The rate loop no faster than twice the attitude loop at a third of the authority.
    let mut c = composite_for(&AirframeModel::aerosonde());
    c.bandwidths.rate.pitch = 20.0;
    let mut config = ControllerConfig::Composite(c);
    let err = config.derive_gains(None).unwrap_err();
    assert_eq!(fields(err.clone()), ["bandwidths.rate.pitch"]);
    assert!(err.to_string().contains("rate loop"), "{err}");
    // The same configuration is refused by Controller::new too.
    assert!(Controller::new(&ControllerConfig::Composite(c)).is_err());

    // An explicit gain past the per-step limit (3 x 60 x 0.01 = 1.8 > 1.5).
    let mut c = composite_for(&AirframeModel::aerosonde());
    c.tracking.ke2.yaw = 60.0;
    let err = Controller::new(&ControllerConfig::Composite(c)).unwrap_err();
    assert!(
        fields(err.clone()).contains(&"tracking.ke2.yaw".to_string()),
        "{err}"
    );
    assert!(err.to_string().contains("per-step loop gain"), "{err}");

    // A bandwidth that is not a number.
    let mut c = composite_for(&AirframeModel::aerosonde());
    c.bandwidths.output.roll = f64::NAN;
    let err = ControllerConfig::Composite(c)
        .derive_gains(None)
        .unwrap_err();
    assert_eq!(fields(err), ["bandwidths.output.roll"]);
}

#[test]
fn explicit_gains_override_and_the_paper_preset_stays_raw() {
    let mut c = composite_for(&AirframeModel::aerosonde());
    c.tracking.ke1.roll = 3.0; // within the rules, different from the derived one
    assert!(Controller::new(&ControllerConfig::Composite(c)).is_ok());
    let ControllerConfig::Composite(paper) = preset(ControllerKind::Composite, "paper").unwrap()
    else {
        unreachable!()
    };
    assert!(!paper.bandwidths.enabled);
    // Table 2: Ke2 = 2 is slower than Ke1 = 10, which a tuned configuration may not be.
    assert_eq!(
        (paper.tracking.ke1.roll, paper.tracking.ke2.roll),
        (10.0, 2.0)
    );
    assert!(paper.tracking.cancel_injections);
    let mut config = ControllerConfig::Composite(paper);
    config.derive_gains(None).unwrap();
    assert_eq!(
        config,
        ControllerConfig::Composite(paper),
        "raw gains are left alone"
    );
    assert!(Controller::new(&config).is_ok());
}

#[test]
fn every_kind_takes_the_vehicle() {
    let model = airframe("zagi_winglets");
    for kind in ControllerKind::ALL {
        let mut config = preset(kind, "default").unwrap();
        config.for_airframe(&model).unwrap();
        match &config {
            ControllerConfig::Composite(c) => assert_eq!(c.surfaces, model.surfaces),
            ControllerConfig::Backstepping(c) => {
                assert_eq!(c.effectiveness, model.nominal_effectiveness());
                assert_eq!(c.trim_airspeed, model.trim.airspeed);
            }
            ControllerConfig::Cascade(c) => {
                assert_eq!(c.surfaces, model.surfaces);
                assert_eq!(c.control_signs, Axes::new(1.0, -1.0, -1.0));
            }
            ControllerConfig::Indi(c) => {
                assert_eq!(c.surfaces, model.surfaces);
                assert_eq!(c.effectiveness, model.nominal_effectiveness());
                assert_eq!(c.trim_airspeed, model.trim.airspeed);
            }
        }
        assert!(Controller::new(&config).is_ok(), "{kind}");
    }
    let mut bad = model.clone();
    bad.inertia.jx = -1.0;
    let err = preset(ControllerKind::Cascade, "default")
        .unwrap()
        .for_airframe(&bad)
        .unwrap_err();
    assert_eq!(fields(err), ["airframe.inertia.jx"]);
}
