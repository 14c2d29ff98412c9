//! The faults the paper does not fly (`scenarios/*.toml`, docs/scenario.md,
//! "Faults the paper does not fly"), each over 8 noise seeds with a gyro,
//! the composite `default` beside backstepping and the cascade:
//! - the composite is never lost, never chatters, saturates on at most 5%
//!   of the steps, and its worst max error after 5 s is below every
//!   baseline's;
//! - each file's own lines (`LINES`): what its fault leaves observable. A
//!   channel that clips while the fault is on it, or whose offset was there
//!   before the session, cannot have its fault estimated, and the line says
//!   so.
//!
//! Every file in `scenarios/` must have its lines here, so a new one is
//! accepted by name.

use skyhold_control::{Axes, ControllerKind, preset};
use skyhold_sim::{self as sim, Airframe, Scenario, Summary};

const SEEDS: std::ops::RangeInclusive<u64> = 1..=8;

/// Per file: the most max error after 5 s (roll, pitch, yaw, deg) and why.
const LINES: &[(&str, [f64; 3], &str)] = &[
    (
        "large_drift",
        [0.8, 0.8, 1.3],
        "observed with the gyro; roll clips past 22 deg and is predicted there",
    ),
    (
        "misaligned_sensor",
        [1.0, 1.0, 4.5],
        "roll and pitch offsets show through the bank's kinematics; yaw's (4 deg) cannot show",
    ),
    (
        "roll_sensor_step",
        [3.5, 0.5, 0.5],
        "roll clips from the step on (25 deg read at 22), its fault frozen",
    ),
    (
        "step_in_healthy_period",
        [6.0, 0.5, 0.5],
        "the healthy period ends at the step, so pitch and yaw see all of it; roll clips with it",
    ),
    (
        "strong_gust",
        [0.6, 0.7, 1.0],
        "three times the paper's gust, its harmonic three times faster",
    ),
];

fn fly(kind: ControllerKind, scenario: &Scenario, seed: u64) -> Summary {
    let airframe = Airframe::aerosonde();
    let mut config = preset(kind, "default").expect("preset exists");
    sim::configure_for(scenario, &airframe, &mut config).expect("valid model");
    sim::run(scenario, &config, &airframe, seed)
        .expect("valid run")
        .summary
}

fn worst(a: &Axes) -> f64 {
    a.roll.max(a.pitch).max(a.yaw)
}

#[test]
fn every_fault_scenario_meets_its_lines() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("scenarios/ exists")
        .map(|e| e.expect("readable").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert_eq!(
        files.len(),
        LINES.len(),
        "every file has its lines, and only they"
    );
    let mut failures = Vec::new();
    for path in &files {
        let scenario = Scenario::from_file(path).expect("a valid scenario file");
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        let Some((_, line, why)) = LINES.iter().find(|(n, ..)| *n == name) else {
            panic!("{name}: no lines in LINES");
        };
        let mut worst_axes = [0.0f64; 3];
        for seed in SEEDS {
            let c = fly(ControllerKind::Composite, &scenario, seed);
            let e = &c.max_abs_tracking_error_deg_after_5s;
            for (w, v) in worst_axes.iter_mut().zip([e.roll, e.pitch, e.yaw]) {
                *w = w.max(v);
            }
            if c.lost_control || c.chattering || c.saturated_fraction > 0.05 {
                failures.push(format!(
                    "{name} seed {seed}: lost {}, chattering {}, saturated {:.3}",
                    c.lost_control, c.chattering, c.saturated_fraction
                ));
            }
            for kind in [ControllerKind::Backstepping, ControllerKind::Cascade] {
                let b = fly(kind, &scenario, seed);
                let (ce, be) = (worst(e), worst(&b.max_abs_tracking_error_deg_after_5s));
                // A baseline lost before 5 s has no error after it (NaN).
                let below = if be.is_nan() { b.lost_control } else { ce < be };
                if !below {
                    failures.push(format!(
                        "{name} seed {seed}: composite {ce:.2} deg not below {kind}'s {be:.2}"
                    ));
                }
            }
        }
        println!(
            "{name}: max error after 5 s {:.2} / {:.2} / {:.2} deg (line {:?}: {why})",
            worst_axes[0], worst_axes[1], worst_axes[2], line
        );
        for ((axis, v), bound) in ["roll", "pitch", "yaw"].iter().zip(worst_axes).zip(line) {
            // NaN (no samples after 5 s) fails too.
            if v.is_nan() || v > *bound {
                failures.push(format!(
                    "{name}: {axis} {v:.2} deg above its line {bound} ({why})"
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
