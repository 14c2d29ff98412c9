//! Airframes nobody wrote a file for: the Aerosonde with every control
//! derivative scaled independently from a third to five times, its inertia
//! from half to twice, a rudder-to-roll coupling of up to the rudder's own
//! yaw moment and a trim speed from 18 to 35 m/s, drawn from a fixed seed. For
//! each, the composite `default` told the vehicle (model = plant, gyro
//! given, the paper scenario in the first yaw mode its surfaces can hold,
//! 2 noise seeds, 64 airframes) must derive gains that meet the discrete-time rules,
//! never lose the aircraft, never chatter and hold the error after 5 s
//! within `MAX_ERROR_DEG`. The bound is the worst measured over the drawn
//! cases with margin (docs/scenario.md, "Any airframe"): the 0.5 deg line of
//! the named files is not met by every airframe a third as agile.

use skyhold_control::{ControllerConfig, ControllerKind, MAX_STEP_GAIN, YawMode, preset};
use skyhold_sim::{self as sim, Airframe, Scenario, Summary};

const CASES: usize = 64;
const MAX_ERROR_DEG: f64 = 1.5;
const MAX_SATURATED: f64 = 0.05;

fn scaled(authority: [f64; 3], inertia: f64, coupling: f64, airspeed: f64) -> Airframe {
    let mut a = Airframe::aerosonde();
    a.name = format!("drawn {authority:.2?} J x{inertia:.2} Cl_dr {coupling:.2} V {airspeed:.0}");
    a.moments.C_l_delta_a *= authority[0];
    a.moments.C_n_delta_a *= authority[0];
    a.moments.C_m_delta_e *= authority[1];
    a.moments.C_n_delta_r *= authority[2];
    // A rudder that rolls the aircraft: up to its own yaw moment, either way.
    a.moments.C_l_delta_r = coupling * a.moments.C_n_delta_r.abs();
    a.inertia.jx *= inertia;
    a.inertia.jy *= inertia;
    a.inertia.jz *= inertia;
    a.inertia.jxz *= inertia;
    a.trim.airspeed = airspeed;
    a
}

fn feasible(s: &Scenario, a: &Airframe) -> bool {
    let share = sim::feasibility::required_surface_share(s, a);
    share.aileron <= 1.0 && share.elevator <= 1.0 && share.rudder <= 1.0
}

fn fly(a: &Airframe) -> Option<(YawMode, Summary, ControllerConfig)> {
    let mode = [YawMode::Track, YawMode::Coordinated]
        .into_iter()
        .find(|&m| {
            let mut s = Scenario::paper();
            s.yaw_mode = m;
            feasible(&s, a)
        })?;
    let mut s = Scenario::paper();
    s.yaw_mode = mode;
    let mut config = preset(ControllerKind::Composite, "default").unwrap();
    sim::configure_for(&s, a, &mut config).unwrap_or_else(|e| panic!("{}: {e}", a.name));
    let runs: Vec<Summary> = (1..=2)
        .map(|seed| sim::run(&s, &config, a, seed).expect("valid run").summary)
        .collect();
    Some((mode, Summary::worst(&runs).unwrap(), config))
}

/// A deterministic draw (xorshift), uniform in `[lo, hi)`.
struct Draw(u64);

impl Draw {
    fn next(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }

    /// Log-uniform in `[lo, hi)`.
    fn factor(&mut self, lo: f64, hi: f64) -> f64 {
        self.next(lo.ln(), hi.ln()).exp()
    }
}

#[test]
fn any_drawn_airframe_flies_told_itself() {
    let mut draw = Draw(0x9e37_79b9_7f4a_7c15);
    let mut errors = Vec::new();
    let mut failures = Vec::new();
    let mut infeasible = 0;
    for _ in 0..CASES {
        let authority = [(); 3].map(|_| draw.factor(1.0 / 3.0, 5.0));
        let a = scaled(
            authority,
            draw.factor(0.5, 2.0),
            draw.next(-1.0, 1.0),
            draw.next(18.0, 35.0),
        );
        let Some((mode, c, config)) = fly(&a) else {
            // No yaw mode's reference is within the surfaces: reported, not graded.
            infeasible += 1;
            continue;
        };
        let ControllerConfig::Composite(cfg) = &config else {
            unreachable!("a composite preset")
        };
        let e = cfg.bandwidths.model_error;
        let step_gain = [cfg.tracking.ke2, cfg.observer.gyro_gain]
            .iter()
            .flat_map(|k| k.vector().iter().copied().collect::<Vec<_>>())
            .fold(0.0f64, |m, g| m.max(e * g * cfg.control_period));
        let err = c.max_abs_tracking_error_deg_after_5s;
        let worst = err.roll.max(err.pitch).max(err.yaw);
        let r = c.command_reversals_per_s;
        println!(
            "{} {mode:?}: max err after 5 s {:.2}/{:.2}/{:.2} sat {:.1}% rev/s {:.1}/{:.1}/{:.1}",
            a.name,
            err.roll,
            err.pitch,
            err.yaw,
            100.0 * c.saturated_fraction,
            r.aileron,
            r.elevator,
            r.rudder,
        );
        let mut why = Vec::new();
        if step_gain > MAX_STEP_GAIN + 1e-9 {
            why.push(format!("per-step gain {step_gain:.3}"));
        }
        if c.lost_control {
            why.push(format!("lost: {:?}", c.lost_control_reason));
        }
        if c.chattering {
            why.push("chatters".into());
        }
        if worst.is_nan() || worst > MAX_ERROR_DEG {
            why.push(format!("max error after 5 s {worst:.2} deg"));
        }
        if c.saturated_fraction > MAX_SATURATED {
            why.push(format!("saturated {:.1}%", 100.0 * c.saturated_fraction));
        }
        if !why.is_empty() {
            failures.push(format!("{}: {}", a.name, why.join("; ")));
        }
        errors.push(worst);
    }
    errors.sort_by(f64::total_cmp);
    let within = errors.iter().filter(|&&e| e <= 0.5).count();
    println!(
        "{} flown ({infeasible} infeasible): {within} within 0.5 deg, median {:.2}, worst {:.2} deg",
        errors.len(),
        errors[errors.len() / 2],
        errors[errors.len() - 1],
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
