//! Gains from bandwidths and the vehicle's model as the controller's model:
//! the derived gains meet the discrete-time rules for any airframe, the
//! rules reject what breaks them with the loop named, explicit gains still
//! override, and the `paper` preset stays raw.

use skyhold_control::{
    AirframeModel, Axes, AxisLoop, CompositeConfig, Controller, ControllerConfig, ControllerKind,
    Error, MAX_STEP_GAIN, MIN_AIRSPEED_SCALE, RATE_OVER_ATTITUDE, REVERSAL_THRESHOLD, noise_share,
    preset,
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

/// The standard deviation of each surface's per-step increment from the
/// stated sensor noise, with gyro rates, at the airspeed scale `scale` (G
/// that share of the nominal) and the gains `c` has there.
fn surface_noise(c: &CompositeConfig, scale: f64) -> [f64; 3] {
    let c = c.effective(true, scale);
    let b = c.bandwidths;
    let g_inv = c.effectiveness.nominal.matrix().try_inverse().unwrap() / scale;
    let sigma: [f64; 3] = std::array::from_fn(|i| {
        loop_of(&c, i, 1.0).increment_noise(b.attitude_noise, b.gyro_noise)
    });
    std::array::from_fn(|j| {
        (0..3)
            .map(|i| (g_inv[(j, i)] * sigma[i]).powi(2))
            .sum::<f64>()
            .sqrt()
    })
}

#[test]
fn below_the_trim_airspeed_the_loops_slow_so_the_noise_on_the_surfaces_stays_in_budget() {
    for name in [
        "aerosonde",
        "aerosonde_first_edition",
        "aerosonde_heavy",
        "aerosonde_fast",
        "zagi_winglets",
    ] {
        let c = composite_for(&airframe(name));
        let k = c.tracking.airspeed_exponent.vector();
        assert!(k.iter().all(|k| (0.0..=1.0).contains(k)), "{name}: {k:?}");
        // At and above trim the gains are those derived.
        for scale in [1.0, 1.44, 4.0] {
            assert_eq!(c.effective(true, scale), c, "{name} at scale {scale}");
        }
        // Without gyro rates the airspeed changes nothing.
        assert_eq!(c.effective(false, 0.5), c.effective(false, 1.0), "{name}");
        let s = c.surfaces;
        let budget = [
            s.aileron.max - s.aileron.min,
            s.elevator.max - s.elevator.min,
            s.rudder.max - s.rudder.min,
        ]
        .map(|travel| travel * REVERSAL_THRESHOLD * noise_share(c.control_period));
        let at_trim = surface_noise(&c, 1.0);
        let mut fixed = c;
        fixed.tracking.airspeed_exponent = Axes::splat(0.0);
        for scale in [0.8, 0.5, MIN_AIRSPEED_SCALE, 0.1] {
            let slowed = c.effective(true, scale);
            let f = scale.max(MIN_AIRSPEED_SCALE);
            for i in 0..3 {
                let expected = axis(&c.tracking.ke1, i) * f.powf(k[i]);
                assert!((axis(&slowed.tracking.ke1, i) - expected).abs() <= 1e-12 * expected);
                // Slowed as a whole: still stable over the whole G error.
                let e = c.bandwidths.model_error;
                for rho in [1.0 / e, 1.0, e] {
                    let modes = loop_of(&slowed, i, rho).modes().unwrap();
                    assert!(
                        modes.iter().all(|&(r, _)| r < 1.0),
                        "{name} axis {i} {modes:?}"
                    );
                }
            }
            let (noise, unscheduled) = (surface_noise(&c, f), surface_noise(&fixed, f));
            for j in 0..3 {
                // Never noisier than fixed gains; within the budget (or no
                // worse than at trim) wherever the whole exponent held.
                assert!(
                    noise[j] <= unscheduled[j] * (1.0 + 1e-9),
                    "{name} surface {j}"
                );
                if name == "aerosonde" {
                    assert!(
                        noise[j] <= budget[j].max(at_trim[j]) * 1.05,
                        "{name} surface {j} at {scale}: {} > {}",
                        noise[j],
                        budget[j]
                    );
                }
            }
        }
    }
    // The Aerosonde's loops are all held back by the noise: every axis slows.
    let k = composite_for(&airframe("aerosonde"))
        .tracking
        .airspeed_exponent;
    assert!(k.vector().iter().all(|&k| k > 0.2), "{k:?}");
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

    // A huge one is repeated in exponent form, not in its 301 digits.
    let mut c = composite_for(&AirframeModel::aerosonde());
    c.bandwidths.attitude.roll = 1e300;
    let err = ControllerConfig::Composite(c)
        .derive_gains(None)
        .unwrap_err();
    assert!(
        err.to_string().contains("(1e300 rad/s)") && err.to_string().len() < 400,
        "{err}"
    );

    // A bandwidth that is not a number.
    let mut c = composite_for(&AirframeModel::aerosonde());
    c.bandwidths.output.roll = f64::NAN;
    let err = ControllerConfig::Composite(c)
        .derive_gains(None)
        .unwrap_err();
    assert_eq!(fields(err), ["bandwidths.output.roll"]);
}

/// Runs a derivation on its own thread: one that never returns (as an
/// unbounded eigenvalue iteration on a badly scaled loop once did) fails
/// here instead of holding the test, or a server's create, forever.
fn derived(mut config: ControllerConfig, model: Option<AirframeModel>) -> Result<(), Error> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let result = match &model {
            Some(m) => config.for_airframe(m),
            None => config.derive_gains(None),
        };
        let _ = tx.send(result);
    });
    rx.recv_timeout(std::time::Duration::from_secs(300))
        .expect("the derivation returns")
}

fn description(e: Error) -> String {
    match e {
        Error::InvalidArgument(v) => v
            .into_iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join("; "),
        other => panic!("expected InvalidArgument, got {other:?}"),
    }
}

#[test]
fn a_vehicle_the_derivation_cannot_serve_is_refused_naming_what_is_wrong() {
    let default = |kind| preset(kind, "default").unwrap();
    let aerosonde = AirframeModel::aerosonde;
    for kind in [ControllerKind::Composite, ControllerKind::Backstepping] {
        // No travel, or no number: refused on the surface before any loop is tried.
        let mut model = aerosonde();
        model.surfaces.aileron.min = 0.0;
        model.surfaces.aileron.max = 0.0;
        let err = derived(default(kind), Some(model)).unwrap_err();
        assert_eq!(fields(err), ["airframe.surfaces.aileron.max"], "{kind}");
        let mut config = default(kind);
        config.for_airframe(&aerosonde()).unwrap();
        let mut no_period = config.clone();
        match &mut no_period {
            ControllerConfig::Composite(c) => {
                c.control_period = 0.0;
                c.surfaces.elevator.min = f64::NAN;
                c.max_dt = -1.0;
            }
            ControllerConfig::Backstepping(c) => {
                c.control_period = 0.0;
                c.surfaces.elevator.min = f64::NAN;
                c.max_dt = -1.0;
            }
            _ => unreachable!("two kinds"),
        }
        // Every one of them at once, as validation names them.
        let err = derived(no_period, None).unwrap_err();
        assert_eq!(
            fields(err),
            ["surfaces.elevator.min", "max_dt", "control_period"],
            "{kind}"
        );

        // Valid numbers that leave the noise no room: a surface of 1e-6 rad,
        // a rudder of a millionth of the Aerosonde's, air of 1e-9 kg/m^3.
        let mut tiny_travel = aerosonde();
        tiny_travel.surfaces.aileron.min = -1e-6;
        tiny_travel.surfaces.aileron.max = 1e-6;
        let mut no_rudder = aerosonde();
        no_rudder.moments.C_n_delta_r = -1e-6;
        no_rudder.moments.C_l_delta_r = 0.0;
        let mut no_air = aerosonde();
        no_air.atmosphere.rho = 1e-9;
        for model in [tiny_travel, no_rudder, no_air] {
            let err = derived(default(kind), Some(model)).unwrap_err();
            let text = description(err.clone());
            assert!(text.contains("stated sensor noise"), "{kind}: {text}");
            let expected = match kind {
                ControllerKind::Composite => "bandwidths.disturbance.",
                _ => "effectiveness",
            };
            assert!(
                fields(err).iter().all(|f| f.starts_with(expected)),
                "{kind}: {text}"
            );
        }
    }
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

/// The default preset for the Aerosonde at control period `period`, with
/// the sensor noise it is told scaled by `noise`.
fn derived_at(period: f64, noise: f64) -> CompositeConfig {
    let mut config = preset(ControllerKind::Composite, "default").unwrap();
    if let ControllerConfig::Composite(c) = &mut config {
        c.control_period = period;
        c.bandwidths.attitude_noise *= noise;
        c.bandwidths.gyro_noise *= noise;
    }
    config.for_airframe(&AirframeModel::aerosonde()).unwrap();
    let ControllerConfig::Composite(c) = config else {
        unreachable!()
    };
    c
}

#[test]
fn where_the_period_holds_the_rate_loop_back_the_estimators_keep_their_own_per_step_limit() {
    let ratio = |c: &CompositeConfig| c.observer.gyro_gain.roll / c.tracking.ke2.roll;
    let preset_ratio = {
        let b = derived_at(0.01, 1.0).bandwidths;
        b.gyro.roll / b.rate.roll
    };
    // 100 Hz: the period holds nothing back, every loop at the preset's ratios.
    assert!((ratio(&derived_at(0.01, 1.0)) - preset_ratio).abs() < 1e-12);
    // 50 Hz with the paper's sensors: the surfaces' noise leaves no room.
    assert!((ratio(&derived_at(0.02, 1.0)) - preset_ratio).abs() < 1e-12);
    // 50 Hz with half the noise: the gyro injection runs at its own limit.
    let quiet = derived_at(0.02, 0.5);
    let e = quiet.bandwidths.model_error;
    assert!(
        ratio(&quiet) > 1.5 * preset_ratio,
        "{} against {preset_ratio}",
        ratio(&quiet)
    );
    for i in 0..3 {
        let l = axis(&quiet.observer.gyro_gain, i);
        assert!(e * l * 0.02 <= MAX_STEP_GAIN + 1e-9, "axis {i}: L = {l}");
        assert!(e * axis(&quiet.tracking.ke2, i) * 0.02 <= MAX_STEP_GAIN + 1e-9);
        for rho in [1.0 / e, 1.0, e] {
            let modes = loop_of(&quiet, i, rho).modes().unwrap();
            assert!(modes.iter().all(|&(r, _)| r < 1.0), "axis {i} rho {rho}");
        }
    }

    // In the loop: the paper's 20 deg bank step at 50 Hz, noise, disturbances,
    // fault and clipping off. With the estimators held to the rate loop's
    // speed the observer's roll fell 2.43 deg behind the aircraft and the
    // bank overshot to 24.2 deg; at their own limit 0.82 and 22.1.
    let mut scenario = skyhold_sim::Scenario::paper();
    scenario.control_rate_hz = 50.0;
    scenario.noise.enabled = false;
    scenario.gust.enabled = false;
    scenario.harmonic.enabled = false;
    scenario.fault.enabled = false;
    scenario.clipping = false;
    let plant = Airframe::aerosonde();
    let flown =
        skyhold_sim::run(&scenario, &ControllerConfig::Composite(quiet), &plant, 1).unwrap();
    let deg = 180.0 / std::f64::consts::PI;
    let behind = flown
        .trace
        .samples
        .iter()
        .map(|s| (s.attitude.x - s.output.estimates.attitude.x).abs() * deg)
        .fold(0.0, f64::max);
    let peak = flown
        .trace
        .samples
        .iter()
        .map(|s| s.attitude.x * deg)
        .fold(f64::MIN, f64::max);
    assert!(
        behind < 1.0,
        "the observer's roll fell {behind:.2} deg behind"
    );
    assert!(peak < 22.5, "the bank overshot to {peak:.2} deg");
}
