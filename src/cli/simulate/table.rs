//! The comparison tables `skyhold simulate` prints: the full table of the
//! scenario as asked, then roll/pitch, yaw and sideslip apart, with and
//! without the sensor drift.

use skyhold_control::Axes;
use skyhold_sim::{Airframe, Scenario, Summary, SurfaceValues};

/// Two decimals, `-` for a value over an empty window.
fn deg(x: f64) -> String {
    if x.is_nan() {
        "-".to_string()
    } else {
        format!("{x:.2}")
    }
}

fn triple(a: &Axes) -> String {
    format!("{}/{}/{}", deg(a.roll), deg(a.pitch), deg(a.yaw))
}

fn settle(s: &Summary) -> String {
    if !s.disturbance_estimated {
        return "-".into();
    }
    s.disturbance_settle_s
        .iter()
        .map(|e| e.worst().map_or("never".to_string(), |t| format!("{t:.2}")))
        .collect::<Vec<_>>()
        .join("/")
}

fn surfaces(v: &SurfaceValues, digits: usize) -> String {
    format!(
        "{:.*}/{:.*}/{:.*}",
        digits, v.aileron, digits, v.elevator, digits, v.rudder
    )
}

pub fn print_table(
    scenario: &Scenario,
    airframe: &Airframe,
    model: &Airframe,
    seeds: &[u64],
    rows: &[Summary],
) {
    let seeds_text = match seeds {
        [one] => format!("seed {one}"),
        many => format!(
            "worst of {} seeds {}..={}",
            many.len(),
            many[0],
            many[many.len() - 1]
        ),
    };
    let told = if model == airframe {
        String::new()
    } else {
        format!(" (controllers told {})", model.name)
    };
    let yaw = scenario.yaw_mode;
    println!(
        "scenario {} on {}{told} ({} s, yaw {yaw}, gyro {}, fault {}, clip {}, gust {}, noise {}), {seeds_text}",
        scenario.name,
        airframe.name,
        scenario.duration,
        on(scenario.gyro),
        on(scenario.fault.enabled),
        on(scenario.clipping),
        on(scenario.gust.enabled),
        on(scenario.noise.enabled)
    );
    println!(
        "errors in deg as roll/pitch/yaw; d2 settle: s after each gust edge (worst axis, - = no estimate);"
    );
    println!(
        "sat% of steps saturated; within: surfaces within limits; f.obs: fault observable; lost: lost control;"
    );
    println!(
        "rev/s: command reversals per second, aileron/elevator/rudder; |du/dt| deg/s; chat: more than 5 reversals/s"
    );
    println!();
    println!(
        "{:<13} {:>17} {:>17} {:>17} {:>17} {:>11} {:>6} {:>7} {:>5} {:>5} {:>15} {:>15} {:>5}",
        "controller",
        "max err t>=5s",
        "rms err",
        "observer @2s",
        "fault err t>=10",
        "d2 settle",
        "sat%",
        "within",
        "f.obs",
        "lost",
        "rev/s",
        "|du/dt|",
        "chat"
    );
    for s in rows {
        println!(
            "{:<13} {:>17} {:>17} {:>17} {:>17} {:>11} {:>6.1} {:>7} {:>5} {:>5} {:>15} {:>15} {:>5}",
            s.controller,
            triple(&s.max_abs_tracking_error_deg_after_5s),
            triple(&s.rms_tracking_error_deg),
            triple(&s.observer_error_deg_at_2s),
            triple(&s.fault_estimate_error_deg_max_after_10s),
            settle(s),
            100.0 * s.saturated_fraction,
            yes(s.surfaces_within_limits),
            yes(s.fault_observable),
            yes(s.lost_control),
            surfaces(&s.command_reversals_per_s, 1),
            surfaces(&s.surface_rate_deg_s, 0),
            yes(s.chattering),
        );
    }
    if let Some(s) = rows.first()
        && !s.reference_feasible
    {
        println!(
            "the reference is outside what the surfaces can do: it needs {} of the aileron/elevator/rudder limits",
            surfaces(&s.required_surface_share, 2)
        );
    }
    for s in rows {
        if let (Some(a), Some(b)) = (s.effectiveness_error_start, s.effectiveness_error_end)
            && model != airframe
        {
            println!(
                "{}: effectiveness model error |D^-1 (G_hat - G)| {a:.2} at the start, {b:.2} at the end",
                s.controller
            );
        }
    }
    for s in rows.iter().filter(|s| s.lost_control) {
        println!(
            "{} lost control: {}",
            s.controller,
            s.lost_control_reason.as_deref().unwrap_or("?")
        );
    }
    if let Some(c) = rows.iter().find(|s| s.controller == "composite") {
        let max = |a: &Axes| a.roll.max(a.pitch).max(a.yaw);
        for b in rows.iter().filter(|s| s.controller != "composite") {
            let ratio = max(&c.max_abs_tracking_error_deg_after_5s)
                / max(&b.max_abs_tracking_error_deg_after_5s);
            if ratio.is_nan() {
                println!(
                    "max error after 5 s, composite / {}: undefined (a run ended before 5 s)",
                    b.controller
                );
            } else {
                println!(
                    "max error after 5 s, composite / {}: {ratio:.3}",
                    b.controller
                );
            }
        }
    }
}

/// Roll/pitch, yaw and sideslip apart, with and without the sensor drift
/// where the run has one: what a controller's control is worth, and what
/// its fault handling adds.
pub fn print_fair_table(rows: &[Summary], clean: &[Option<Summary>]) {
    let cells = |s: &Summary| {
        let r = &s.rms_tracking_error_deg_after_5s;
        format!(
            "{:>11} {:>6} {:>6}",
            format!("{}/{}", deg(r.roll), deg(r.pitch)),
            deg(r.yaw),
            deg(s.rms_sideslip_deg_after_5s)
        )
    };
    let with_clean = clean.iter().any(Option::is_some);
    println!(
        "RMS after 5 s, deg: roll/pitch (the attitude loop), yaw (the heading), beta (sideslip, the turn's coordination)"
    );
    if with_clean {
        println!(
            "{:<13} {:^25} | {:^25}",
            "", "no sensor drift", "with the drift"
        );
        println!(
            "{:<13} {:>11} {:>6} {:>6} | {:>11} {:>6} {:>6}",
            "controller", "roll/pitch", "yaw", "beta", "roll/pitch", "yaw", "beta"
        );
    } else {
        println!(
            "{:<13} {:>11} {:>6} {:>6}",
            "controller", "roll/pitch", "yaw", "beta"
        );
    }
    for (s, c) in rows.iter().zip(clean) {
        match c {
            Some(c) => println!("{:<13} {} | {}", s.controller, cells(c), cells(s)),
            None => println!("{:<13} {}", s.controller, cells(s)),
        }
    }
}

fn on(b: bool) -> &'static str {
    if b { "on" } else { "off" }
}

fn yes(b: bool) -> &'static str {
    if b { "yes" } else { "no" }
}
