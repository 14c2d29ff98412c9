//! The shipped composite preset on the paper scenario of `skyhold::sim`
//! (Aerosonde, RK4 at 1 kHz, controller at 100 Hz), with gyro, over 8 noise
//! seeds: the acceptance lines of the control core. Prints the numbers
//! (`cargo test --release --test control_paper_scenario -- --nocapture`).

use skyhold::control::{Axes, Controller, ControllerKind, StepInput, StepOutput, preset};
use skyhold::sim::{self, Airframe, AttitudeController, Scenario, Summary};

struct Session(Controller);

impl AttitudeController for Session {
    fn step(&mut self, input: &StepInput) -> skyhold::Result<StepOutput> {
        self.0.step(input)
    }
}

fn fly(kind: ControllerKind, name: &str, scenario: &Scenario, seed: u64) -> Summary {
    let mut config = preset(kind, name).unwrap();
    sim::configure_for(scenario, &mut config);
    let mut session = Session(Controller::new(&config).unwrap());
    sim::run_with(
        scenario,
        &Airframe::aerosonde(),
        seed,
        &mut session,
        &format!("{kind:?}"),
    )
    .unwrap()
    .summary
}

fn max_axis(a: &Axes) -> f64 {
    a.roll.max(a.pitch).max(a.yaw)
}

/// The worst error after 5 s, infinite when the aircraft was lost.
fn worst_after_5s(s: &Summary) -> f64 {
    if s.lost_control {
        f64::INFINITY
    } else {
        max_axis(&s.max_abs_tracking_error_deg_after_5s)
    }
}

fn show(a: &Axes) -> String {
    format!("{:.3} / {:.3} / {:.3}", a.roll, a.pitch, a.yaw)
}

#[test]
fn default_composite_meets_the_acceptance_with_gyro_over_8_seeds() {
    let scenario = Scenario::paper();
    assert!(scenario.gyro);
    for seed in 1..=8 {
        let c = fly(ControllerKind::Composite, "default", &scenario, seed);
        let bs = fly(ControllerKind::Backstepping, "default", &scenario, seed);
        let cas = fly(ControllerKind::Cascade, "default", &scenario, seed);
        let settle: Vec<Option<f64>> = c.disturbance_settle_s.iter().map(|e| e.worst()).collect();
        println!(
            "seed {seed}: max err after 5 s {} deg | observer at 2 s {} | fault after 10 s {} | clipped {} | settle {:?} | backstepping {} (lost {}) | cascade {} (lost {})",
            show(&c.max_abs_tracking_error_deg_after_5s),
            show(&c.observer_error_deg_at_2s),
            show(&c.fault_estimate_error_deg_max_after_10s),
            show(&c.clipped_fraction),
            settle,
            worst_after_5s(&bs),
            bs.lost_control,
            worst_after_5s(&cas),
            cas.lost_control,
        );
        assert!(
            !c.lost_control && c.surfaces_within_limits && c.fault_observable,
            "seed {seed}: {c:?}"
        );
        assert!(
            max_axis(&c.max_abs_tracking_error_deg_after_5s) <= 0.5,
            "seed {seed}"
        );
        assert!(max_axis(&c.observer_error_deg_at_2s) <= 0.5, "seed {seed}");
        assert!(
            !settle.is_empty() && settle.iter().all(|s| s.is_some_and(|s| s <= 1.0)),
            "seed {seed}: {settle:?}"
        );
        let fault = &c.fault_estimate_error_deg_max_after_10s;
        let clipped = &c.clipped_fraction;
        for (err, clip, axis) in [
            (fault.roll, clipped.roll, "roll"),
            (fault.pitch, clipped.pitch, "pitch"),
            (fault.yaw, clipped.yaw, "yaw"),
        ] {
            if clip == 0.0 {
                assert!(
                    err <= 0.5,
                    "seed {seed}: fault error {err} deg on unclipped {axis}"
                );
            } else {
                // Frozen while clipped: bounded by the drift it could not see.
                assert!(
                    err <= 4.0,
                    "seed {seed}: fault error {err} deg on clipped {axis}"
                );
            }
        }
        let ours = worst_after_5s(&c);
        assert!(
            ours <= 0.5 * worst_after_5s(&bs) && ours <= 0.5 * worst_after_5s(&cas),
            "seed {seed}"
        );
    }
}

#[test]
fn paper_preset_runs_and_reports_its_numbers() {
    let scenario = Scenario::paper();
    let s = fly(ControllerKind::Composite, "paper", &scenario, 1);
    println!(
        "paper preset: lost {} | max err after 5 s {} deg | observer at 2 s {} | fault after 10 s {} | saturated {:.3}",
        s.lost_control,
        show(&s.max_abs_tracking_error_deg_after_5s),
        show(&s.observer_error_deg_at_2s),
        show(&s.fault_estimate_error_deg_max_after_10s),
        s.saturated_fraction
    );
    assert!(s.completed_s > 0.0 && s.surfaces_within_limits);
}
