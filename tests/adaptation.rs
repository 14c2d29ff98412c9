//! The adaptation of G_hat on the simulator's plant (aerodynamic damping,
//! static stability, the Jxz coupling) with the Aerosonde's nominal: on a
//! plant with a third of the nominal authority and on one with a rudder that
//! rolls the aircraft harder than it yaws it (a coupling the nominal lacks),
//! the estimate error `|D^-1 (G_hat - G)|_F` halves within `HALVED_WITHIN`
//! seconds of doublet excitation, is still below the start after 30 s, and
//! G_hat never leaves the admissible set.

use nalgebra::Vector3;
use skyhold_control::{
    Controller, ControllerConfig, ControllerKind, StepInput, effectiveness_admissible, preset,
};
use skyhold_sim::{self as sim, Airframe, AirframeFile, Plant, Scenario, State};

/// Seconds of excitation within which the estimate error halves.
const HALVED_WITHIN: f64 = 2.5;

fn airframe(name: &str) -> Airframe {
    Airframe::from_file(format!(
        "{}/airframes/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

/// Flies `plant` told the Aerosonde through roll, pitch and yaw doublets
/// (sines of 10, 4 and 4 deg at 2, 2.6 and 3.4 s periods), gyro given, for
/// 30 s; returns the error at every step.
fn fly(plant: &Airframe) -> Vec<(f64, f64)> {
    let model = Airframe::aerosonde();
    let mut config = preset(ControllerKind::Composite, "default").unwrap();
    sim::configure_for(&Scenario::paper(), &model, &mut config).unwrap();
    let ControllerConfig::Composite(cfg) = config else {
        unreachable!()
    };
    let mut controller = Controller::new(&config).unwrap();
    let v = plant.trim.airspeed;
    let trim = Vector3::new(0.0, plant.trim.theta, 0.0);
    let mut p = Plant::new(
        plant,
        v,
        0.0,
        false,
        State {
            attitude: trim,
            rates: Vector3::zeros(),
        },
    );
    let truth = plant.effectiveness_at(v);
    let (dt, tau) = (0.01, 2.0 * std::f64::consts::PI);
    let amplitude = Vector3::new(10.0, 4.0, 4.0).map(f64::to_radians);
    let period = Vector3::new(2.0, 2.6, 3.4);
    let mut errors = Vec::new();
    for k in 0..3000 {
        let t = k as f64 * dt;
        let phase = Vector3::from_fn(|i, _| tau * t / period[i]);
        let reference = trim + amplitude.component_mul(&phase.map(f64::sin));
        let rates = Vector3::from_fn(|i, _| amplitude[i] * tau / period[i] * phase[i].cos());
        let s = p.state();
        let out = controller
            .step(&StepInput {
                dt,
                attitude: s.attitude,
                gyro: Some(s.rates),
                airspeed: Some(v),
                reference,
                reference_rates: Some(rates),
            })
            .unwrap();
        // At the trim airspeed G_hat is the estimate at trim itself.
        assert!(
            effectiveness_admissible(&cfg.effectiveness, &out.estimates.effectiveness),
            "t = {t}: G_hat left the set: {}",
            out.estimates.effectiveness
        );
        errors.push((
            t,
            sim::effectiveness_error(&out.estimates.effectiveness, &truth).unwrap(),
        ));
        for j in 0..10 {
            p.step(t + j as f64 * 0.001, 0.001, &out.command, |_| {
                Vector3::zeros()
            });
        }
    }
    errors
}

fn check(plant: &str) {
    let errors = fly(&airframe(plant));
    let start = errors[0].1;
    let halved = errors
        .iter()
        .find(|&&(_, e)| e <= 0.5 * start)
        .map(|&(t, _)| t);
    let end = errors.last().unwrap().1;
    println!("{plant}: error {start:.3} at the start, halved at {halved:?} s, {end:.3} after 30 s");
    assert!(
        halved.is_some_and(|t| t <= HALVED_WITHIN),
        "{plant}: the error {start:.3} did not halve within {HALVED_WITHIN} s ({halved:?})"
    );
    assert!(
        end < start,
        "{plant}: {end:.3} after 30 s, {start:.3} at the start"
    );
}

#[test]
fn a_third_of_the_authority_is_learnt() {
    check("aerosonde_heavy");
}

#[test]
fn an_unmodelled_rudder_to_roll_coupling_is_learnt() {
    check("aerosonde_first_edition");
}
