//! The any-airframe acceptance on the paper scenario, over the airframes of
//! `airframes/` (a third to five times the Aerosonde's authority per axis, a
//! strong rudder-to-roll coupling, a flying wing with a small rudder), each
//! flown in every yaw mode whose reference its surfaces can hold
//! (`reference_feasible`; a sideslip hold beyond the rudder is reported, not
//! graded), 8 noise seeds, the composite `default` preset:
//!
//! - model = plant, with a gyro: max error after 5 s <= 0.5 deg, saturated
//!   <= 5% of steps, no chattering, never lost;
//! - model != plant (the nominal G off by 3x either way, or missing the
//!   coupling), with a gyro: never lost, max error after 10 s <= 1.0 deg, no
//!   chattering, G_hat closer to the truth at the end than at the start;
//! - no gyro, model = plant: never lost where both baselines fly, error minus
//!   drift after 5 s <= 0.6 deg;
//! - model = plant, with a gyro, flown at 0.6 and 0.8 of the trim airspeed
//!   (a third and two thirds less authority): never lost, no chattering,
//!   saturated <= 5% of steps, max error after 5 s <= 1.0 deg;
//! - model = plant, with a gyro, the surfaces taking each command `LATENCY`
//!   (two control periods) after its sample, the controller not told: the
//!   lines of model = plant;
//! - model = plant, with a gyro, at twice the control rate (200 Hz): the
//!   lines of model = plant.
//!
//! Every case is printed with its numbers. The cases that do not meet a line
//! are listed in `KNOWN` with the reason (docs/scenario.md, "Any airframe"):
//! the test fails if one of them starts to pass (update the list and the
//! docs) or if any other case fails.

use std::collections::BTreeMap;

use skyhold_control::{Axes, ControllerKind, YawMode, preset};
use skyhold_sim::{self as sim, Airframe, AirframeFile, Scenario, Summary};

const SEEDS: std::ops::RangeInclusive<u64> = 1..=8;
const FILES: [&str; 5] = [
    "aerosonde",
    "aerosonde_first_edition",
    "aerosonde_heavy",
    "aerosonde_fast",
    "zagi_winglets",
];
/// (plant, model): the nominal a third of the truth, three times it, and
/// without the coupling.
const MISMATCHES: [(&str, &str); 3] = [
    ("aerosonde_heavy", "aerosonde"),
    ("aerosonde", "aerosonde_heavy"),
    ("aerosonde_first_edition", "aerosonde"),
];

/// The shares of the trim airspeed the slow-flight cases fly at.
const SLOW: [f64; 2] = [0.6, 0.8];
/// The slow-flight cases' error line, deg: the loops slow with the authority
/// (docs/controller.md, "Below the trim airspeed").
const SLOW_ERROR_DEG: f64 = 1.0;

/// The latency of the latency cases, s: two control periods at 100 Hz, the
/// RPC and a servo's dead time (docs/controller.md, "Latency").
const LATENCY: f64 = 0.02;

/// The control rate of the fast cases, Hz.
const FAST_RATE_HZ: f64 = 200.0;

/// The cases that miss a line, with why (see the module docs).
const KNOWN: &[(&str, &str)] = &[
    (
        "model = plant aerosonde_heavy track",
        "a third of the authority: the 1 rad/s^2 yaw gust with the paper's sensor noise needs a faster yaw loop than the rudder (8.3 rad/s^2 per rad) can carry without chattering",
    ),
    ("model = plant aerosonde_heavy coordinated", "as in track"),
    (
        "at 0.6 of trim airspeed aerosonde_heavy coordinated",
        "as at trim, with a third less authority again: 1.6 deg",
    ),
    (
        "at 0.8 of trim airspeed aerosonde_heavy coordinated",
        "as at trim: 1.1 deg",
    ),
    (
        "latency 0.02 s aerosonde_first_edition coordinated",
        "the latency, not told to the derivation, costs its pitch 0.17 deg: 0.57",
    ),
    ("latency 0.02 s aerosonde_heavy track", "as without latency"),
    (
        "latency 0.02 s aerosonde_heavy coordinated",
        "as without latency",
    ),
    (
        "latency 0.02 s zagi_winglets coordinated",
        "as without latency",
    ),
    (
        "model = plant zagi_winglets coordinated",
        "the small rudder (10.5 rad/s^2 per rad): the yaw loop is slowed by the noise budget",
    ),
    (
        "no gyro aerosonde track",
        "without a gyro the rate is the differentiated attitude: loops quiet enough not to chatter lose the aircraft to the first gust, so the no-gyro loops are limited by stability only: they chatter (50 reversals/s) and the error minus drift is 0.68 deg",
    ),
    (
        "no gyro aerosonde coordinated",
        "as without a gyro in track",
    ),
    (
        "no gyro aerosonde_fast track",
        "as without a gyro in track (0.98 deg)",
    ),
    (
        "no gyro aerosonde_fast coordinated",
        "as without a gyro in track",
    ),
    (
        "no gyro aerosonde_first_edition coordinated",
        "as without a gyro in track",
    ),
    (
        "no gyro aerosonde_heavy track",
        "as without a gyro in track",
    ),
    (
        "no gyro aerosonde_heavy coordinated",
        "as without a gyro in track",
    ),
    (
        "no gyro zagi_winglets coordinated",
        "as without a gyro in track",
    ),
];

fn airframe(name: &str) -> Airframe {
    let path = format!("{}/airframes/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    Airframe::from_file(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn scenario(mode: YawMode, gyro: bool) -> Scenario {
    let mut s = Scenario::paper();
    s.yaw_mode = mode;
    s.gyro = gyro;
    s
}

/// The worst case over the seeds of `kind` flying `plant` told `model`.
fn fly(kind: ControllerKind, s: &Scenario, plant: &Airframe, model: &Airframe) -> Summary {
    let mut config = preset(kind, "default").expect("preset");
    sim::configure_for(s, model, &mut config)
        .unwrap_or_else(|e| panic!("{} told {}: {e}", plant.name, model.name));
    let runs: Vec<Summary> = SEEDS
        .map(|seed| {
            sim::run(s, &config, plant, seed)
                .expect("valid run")
                .summary
        })
        .collect();
    Summary::worst(&runs).expect("eight runs")
}

fn worst(a: &Axes) -> f64 {
    a.roll.max(a.pitch).max(a.yaw)
}

/// `value <= bound`, false for NaN (a window a lost run never reached).
fn within(value: f64, bound: f64) -> bool {
    value <= bound
}

fn line(s: &Summary) -> String {
    let e = s.max_abs_tracking_error_deg_after_5s;
    let r = s.command_reversals_per_s;
    format!(
        "max err >5s {:.2}/{:.2}/{:.2} >10s {:.2} -drift {:.2} sat {:.1}% rev/s {:.1}/{:.1}/{:.1} lost {} G {:?}->{:?}",
        e.roll,
        e.pitch,
        e.yaw,
        worst(&s.max_abs_tracking_error_deg_after_10s),
        worst(&s.max_tracking_error_minus_drift_deg_after_5s),
        100.0 * s.saturated_fraction,
        r.aileron,
        r.elevator,
        r.rudder,
        s.lost_control,
        s.effectiveness_error_start
            .map(|v| (v * 100.0).round() / 100.0),
        s.effectiveness_error_end
            .map(|v| (v * 100.0).round() / 100.0),
    )
}

/// The lines of a case flown told itself with a gyro that `c` misses: never
/// lost, max error after 5 s <= `max_error_deg`, saturated <= 5% of steps,
/// no chattering.
fn told_itself_misses(c: &Summary, max_error_deg: f64) -> Vec<String> {
    let mut misses = Vec::new();
    if c.lost_control {
        misses.push(format!("lost: {:?}", c.lost_control_reason));
    }
    let e = worst(&c.max_abs_tracking_error_deg_after_5s);
    if !within(e, max_error_deg) {
        misses.push(format!("max error after 5 s {e:.2} deg > {max_error_deg}"));
    }
    if !within(c.saturated_fraction, 0.05) {
        misses.push(format!(
            "saturated {:.1}% > 5%",
            100.0 * c.saturated_fraction
        ));
    }
    if c.chattering {
        misses.push("chatters".into());
    }
    misses
}

/// Every case's verdict: `Ok` or the lines it misses.
type Verdicts = BTreeMap<String, Result<(), String>>;

fn judge(verdicts: &mut Verdicts, case: String, s: &Summary, misses: Vec<String>) {
    println!(
        "{case}: {} {}",
        line(s),
        if misses.is_empty() { "ok" } else { "MISSES" }
    );
    let verdict = if misses.is_empty() {
        Ok(())
    } else {
        Err(misses.join("; "))
    };
    verdicts.insert(case, verdict);
}

/// Fails unless the failing cases are exactly the known ones.
fn compare_with_known(verdicts: &Verdicts) {
    let known: BTreeMap<&str, &str> = KNOWN.iter().copied().collect();
    let mut wrong = Vec::new();
    for (case, verdict) in verdicts {
        match (verdict, known.get(case.as_str())) {
            (Err(why), None) => wrong.push(format!("{case} misses: {why}")),
            (Ok(()), Some(reason)) => wrong.push(format!(
                "{case} now passes (known as: {reason}): remove it from KNOWN and update the docs"
            )),
            _ => {}
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

/// The yaw modes in which `model`'s surfaces can hold the scenario's reference.
fn feasible_modes(airframe: &Airframe, gyro: bool) -> Vec<YawMode> {
    feasible(airframe, |m| scenario(m, gyro))
}

/// The scenarios of `scenario(mode)` whose reference `airframe`'s surfaces can hold.
fn feasible(airframe: &Airframe, scenario: impl Fn(YawMode) -> Scenario) -> Vec<YawMode> {
    [YawMode::Track, YawMode::Coordinated]
        .into_iter()
        .filter(|&m| {
            let share = sim::feasibility::required_surface_share(&scenario(m), airframe);
            share.aileron <= 1.0 && share.elevator <= 1.0 && share.rudder <= 1.0
        })
        .collect()
}

/// Every file told itself with a gyro, in each yaw mode its surfaces can
/// hold, on `vary` of the paper scenario, held to the lines of model =
/// plant; each case named `label`, the file and the mode.
fn told_itself_with_a_gyro(label: &str, vary: impl Fn(Scenario) -> Scenario) {
    let mut verdicts = Verdicts::new();
    for name in FILES {
        let a = airframe(name);
        let modes = feasible_modes(&a, true);
        assert!(!modes.is_empty(), "{name}: no yaw mode is feasible");
        for mode in modes {
            let c = fly(
                ControllerKind::Composite,
                &vary(scenario(mode, true)),
                &a,
                &a,
            );
            let misses = told_itself_misses(&c, 0.5);
            judge(
                &mut verdicts,
                format!("{label} {name} {}", mode.name()),
                &c,
                misses,
            );
        }
    }
    compare_with_known(&verdicts);
}

#[test]
fn model_equals_plant_with_a_gyro() {
    told_itself_with_a_gyro("model = plant", |s| s);
}

#[test]
fn model_differs_from_plant_with_a_gyro() {
    let mut verdicts = Verdicts::new();
    for (plant, model) in MISMATCHES {
        let (p, m) = (airframe(plant), airframe(model));
        for mode in feasible_modes(&p, true) {
            let c = fly(ControllerKind::Composite, &scenario(mode, true), &p, &m);
            let mut misses = Vec::new();
            if c.lost_control {
                misses.push(format!("lost: {:?}", c.lost_control_reason));
            }
            let e = worst(&c.max_abs_tracking_error_deg_after_10s);
            if !within(e, 1.0) {
                misses.push(format!("max error after 10 s {e:.2} deg > 1.0"));
            }
            if c.chattering {
                misses.push("chatters".into());
            }
            match (c.effectiveness_error_start, c.effectiveness_error_end) {
                (Some(start), Some(end)) if end < 0.95 * start => {}
                other => misses.push(format!("G_hat not closer to the truth: {other:?}")),
            }
            judge(
                &mut verdicts,
                format!("plant {plant} model {model} {}", mode.name()),
                &c,
                misses,
            );
        }
    }
    compare_with_known(&verdicts);
}

#[test]
fn without_a_gyro() {
    let mut verdicts = Verdicts::new();
    for name in FILES {
        let a = airframe(name);
        for mode in feasible_modes(&a, false) {
            let s = scenario(mode, false);
            let c = fly(ControllerKind::Composite, &s, &a, &a);
            let back = fly(ControllerKind::Backstepping, &s, &a, &a);
            let cascade = fly(ControllerKind::Cascade, &s, &a, &a);
            let mut misses = Vec::new();
            if c.lost_control && !back.lost_control && !cascade.lost_control {
                misses.push(format!(
                    "lost where both baselines fly: {:?}",
                    c.lost_control_reason
                ));
            }
            if c.fault_observable {
                misses.push("the fault is reported observable without a gyro".into());
            }
            let e = worst(&c.max_tracking_error_minus_drift_deg_after_5s);
            if !within(e, 0.6) {
                misses.push(format!("error minus drift {e:.2} deg > 0.6"));
            }
            if c.chattering {
                misses.push("chatters".into());
            }
            judge(
                &mut verdicts,
                format!("no gyro {name} {}", mode.name()),
                &c,
                misses,
            );
        }
    }
    compare_with_known(&verdicts);
}

#[test]
fn below_the_trim_airspeed_with_a_gyro() {
    let mut verdicts = Verdicts::new();
    for name in FILES {
        let a = airframe(name);
        for share in SLOW {
            let slow = |mode| Scenario {
                airspeed: Some(share * a.trim.airspeed),
                ..scenario(mode, true)
            };
            for mode in feasible(&a, slow) {
                let c = fly(ControllerKind::Composite, &slow(mode), &a, &a);
                let misses = told_itself_misses(&c, SLOW_ERROR_DEG);
                judge(
                    &mut verdicts,
                    format!("at {share} of trim airspeed {name} {}", mode.name()),
                    &c,
                    misses,
                );
            }
        }
    }
    compare_with_known(&verdicts);
}

#[test]
fn with_a_latency_and_a_gyro() {
    told_itself_with_a_gyro(&format!("latency {LATENCY} s"), |s| Scenario {
        latency: LATENCY,
        ..s
    });
}

#[test]
fn at_twice_the_control_rate_with_a_gyro() {
    // The lines of model = plant at 200 Hz: the noise rule's share is the
    // one that reverses as often a second as at 100 Hz (docs/controller.md,
    // rule 4), and the faster step leaves every loop more room.
    told_itself_with_a_gyro(&format!("at {FAST_RATE_HZ} Hz"), |s| Scenario {
        control_rate_hz: FAST_RATE_HZ,
        ..s
    });
}
