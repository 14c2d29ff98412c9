//! The record of a run: one sample per controller step, every signal, truth
//! and estimates side by side, and its CSV form.

use std::io::{self, Write};

use nalgebra::Vector3;

use skyhold_control::{StepOutput, SurfaceLimits};

/// Everything at one controller step `t` (the values the controller saw and
/// answered, and the truth behind them). SI units: rad, rad/s, rad/s^2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub t: f64,
    /// True attitude and body rates.
    pub attitude: Vector3<f64>,
    pub rates: Vector3<f64>,
    pub reference: Vector3<f64>,
    pub reference_rates: Vector3<f64>,
    /// What the attitude sensor reported, and which channels were clipped.
    pub measurement: Vector3<f64>,
    pub clipped: [bool; 3],
    /// What the rate gyro reported (`None` without a gyro).
    pub gyro: Option<Vector3<f64>>,
    /// True sensor drift.
    pub fault: Vector3<f64>,
    /// True disturbance on the angular accelerations, and its gust part.
    pub disturbance: Vector3<f64>,
    pub gust: Vector3<f64>,
    /// The lumped residual a dynamic-disturbance observer should find: the
    /// true angular acceleration minus what the controller's own model
    /// explains, `x2' - G_hat sat(u)` (aerodynamic moments, the error of
    /// G_hat, inertial coupling and the disturbance together).
    pub lumped_disturbance: Vector3<f64>,
    /// The deflections the plant applied (the command saturated by the plant).
    pub applied: Vector3<f64>,
    /// True tracking error wrap(x1 - x1_d).
    pub tracking_error: Vector3<f64>,
    /// True sideslip, rad.
    pub sideslip: f64,
    /// The controller's answer, estimates included.
    pub output: StepOutput,
    /// Wall time of the controller step, ns (not deterministic).
    pub step_time_ns: u64,
}

/// One run of one controller.
#[derive(Debug, Clone)]
pub struct Trace {
    /// `composite`, `backstepping`, `cascade` (or any label).
    pub controller: String,
    pub seed: u64,
    /// The plant's surface limits.
    pub limits: SurfaceLimits,
    pub samples: Vec<Sample>,
}

type Column = (&'static str, fn(&Sample) -> Vector3<f64>);

fn flags(f: [bool; 3]) -> Vector3<f64> {
    Vector3::new(f[0] as u8 as f64, f[1] as u8 as f64, f[2] as u8 as f64)
}

/// Three-component signals; each becomes `<name>_<axis>` columns.
const COLUMNS: &[Column] = &[
    ("attitude", |s| s.attitude),
    ("rates", |s| s.rates),
    ("reference", |s| s.reference),
    ("reference_rates", |s| s.reference_rates),
    ("tracking_error", |s| s.tracking_error),
    ("measurement", |s| s.measurement),
    ("clipped", |s| flags(s.clipped)),
    ("gyro", |s| s.gyro.unwrap_or(Vector3::repeat(f64::NAN))),
    ("fault", |s| s.fault),
    ("disturbance", |s| s.disturbance),
    ("gust", |s| s.gust),
    ("lumped_disturbance", |s| s.lumped_disturbance),
    ("est_attitude", |s| s.output.estimates.attitude),
    ("est_rates", |s| s.output.estimates.rates),
    ("est_fault", |s| s.output.estimates.sensor_fault),
    ("est_kinematic_disturbance", |s| {
        s.output.estimates.kinematic_disturbance
    }),
    ("est_dynamic_disturbance", |s| {
        s.output.estimates.dynamic_disturbance
    }),
    ("zeta1", |s| s.output.estimates.zeta1),
    ("zeta2", |s| s.output.estimates.zeta2),
    ("ctrl_tracking_error", |s| s.output.tracking_error),
    ("command", |s| s.output.command),
    ("unsaturated", |s| s.output.unsaturated),
    ("saturated", |s| flags(s.output.saturated)),
    ("applied", |s| s.applied),
];

const ATTITUDE_AXES: [&str; 3] = ["roll", "pitch", "yaw"];
const SURFACE_AXES: [&str; 3] = ["aileron", "elevator", "rudder"];

fn axis_names(name: &str) -> [&'static str; 3] {
    match name {
        "command" | "unsaturated" | "saturated" | "applied" => SURFACE_AXES,
        _ => ATTITUDE_AXES,
    }
}

/// The CSV header: `controller,seed,t`, the columns of `COLUMNS`, the nine
/// entries of G_hat (`g_hat_<row>_<surface>`), `sideslip`, `fault_observable`
/// and `step_time_ns`.
pub fn csv_header() -> String {
    let mut h = String::from("controller,seed,t");
    for (name, _) in COLUMNS {
        for axis in axis_names(name) {
            h.push_str(&format!(",{name}_{axis}"));
        }
    }
    for row in ["p", "q", "r"] {
        for surface in SURFACE_AXES {
            h.push_str(&format!(",g_hat_{row}_{surface}"));
        }
    }
    h.push_str(",sideslip,fault_observable,step_time_ns");
    h
}

/// Writes the traces as one CSV table, one row per controller step, the
/// `controller` column telling the runs apart. Without a gyro its columns are empty.
pub fn write_csv(traces: &[&Trace], mut w: impl Write) -> io::Result<()> {
    writeln!(w, "{}", csv_header())?;
    for trace in traces {
        for s in &trace.samples {
            write!(w, "{},{},{}", trace.controller, trace.seed, s.t)?;
            for (_, get) in COLUMNS {
                for x in get(s).iter() {
                    if x.is_nan() {
                        write!(w, ",")?
                    } else {
                        write!(w, ",{x}")?
                    }
                }
            }
            let g = &s.output.estimates.effectiveness;
            for i in 0..3 {
                for j in 0..3 {
                    write!(w, ",{}", g[(i, j)])?;
                }
            }
            writeln!(
                w,
                ",{},{},{}",
                s.sideslip, s.output.fault_observable as u8, s.step_time_ns
            )?;
        }
    }
    w.flush()
}
