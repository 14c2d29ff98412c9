//! The summary of a run, per controller. Errors are in degrees, times in s.
//!
//! - `max_abs_tracking_error_deg_after_5s` (and `_after_10s`),
//!   `rms_tracking_error_deg` (whole run) and `rms_tracking_error_deg_after_5s`:
//!   true attitude against the reference, yaw wrapped.
//! - `rms_sideslip_deg_after_5s`: the true sideslip's RMS over t >= 5 s,
//!   how well the turns are coordinated (the roll and pitch errors grade
//!   the attitude loop, the yaw error the heading, this the rudder's job).
//! - `max_tracking_error_minus_drift_deg_after_5s`: max over t >= 5 s of
//!   |tracking error| - |sensor drift|, the offset a controller keeps beyond
//!   the drift (what bounds the no-gyro case, where the drift is unobservable).
//! - `observer_error_deg_at_2s`: |attitude estimate - truth| at t = 2 s.
//! - `fault_estimate_error_deg_max_after_10s`: max |fault estimate - true drift|.
//! - `disturbance_settle_s`: per gust edge and axis, the time from the edge
//!   until the dynamic-disturbance estimate stays within 10% of the gust
//!   amplitude of the lumped residual (`Sample::lumped_disturbance`) up to the
//!   next edge (after the last edge: for as long as the gust lasted); `null`
//!   when it never settles in that window, or when the controller has no
//!   disturbance estimate (all zero). The estimate's error is averaged over
//!   `SETTLE_AVERAGE_S` (trailing) first, so one noise sample alone does not
//!   count as unsettled: settling is about the estimate's bias; its noise is
//!   `dynamic_disturbance_noise` (standard deviation of the error over
//!   t >= 10 s, rad/s^2).
//! - `saturated_fraction`: share of steps with any surface at its limit
//!   (flagged by the controller or clipped by the plant).
//! - `surfaces_within_limits`: every command stayed within the plant's limits.
//! - `clipped_fraction`: share of steps each sensor channel was clipped.
//! - `lost_control` with `lost_control_reason` and `completed_s`.
//! - `surface_rate_deg_s` (mean |du/dt| of the applied command),
//!   `command_reversals_per_s` and `chattering` (see `chatter.rs`).
//! - `effectiveness_error_start`, `effectiveness_error_end`: how far the
//!   controller's effectiveness model is from the plant's,
//!   `|D^-1 (G_hat - G)|_F` with `D = diag(|G_ii|)` (each row in units of its
//!   axis's own authority), at the first and the last step; `null` for a
//!   controller without one (the cascade).
//! - `required_surface_share`, `reference_feasible`: the share of each
//!   surface's limit the scenario's reference needs (`feasibility.rs`); an
//!   infeasible reference is reported, not graded.
//!
//! Values over an empty window (a run that ended early) are `null` in JSON.

use serde::{Deserialize, Serialize};

use crate::plant::saturate;
use crate::scenario::Scenario;
use crate::stop::Stop;
use crate::trace::{Sample, Trace};
use skyhold_control::Axes;
use skyhold_control::wrap_angle;

/// Trailing window over which the disturbance-estimate error is averaged
/// before judging whether it has settled, s.
pub const SETTLE_AVERAGE_S: f64 = 0.1;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SurfaceValues {
    pub aileron: f64,
    pub elevator: f64,
    pub rudder: f64,
}

/// Settling of the disturbance estimate after one gust edge, s (None: never).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EdgeSettle {
    pub edge_s: f64,
    pub roll: Option<f64>,
    pub pitch: Option<f64>,
    pub yaw: Option<f64>,
}

impl EdgeSettle {
    /// The slowest axis, None if any axis never settles.
    pub fn worst(&self) -> Option<f64> {
        Some(self.roll?.max(self.pitch?).max(self.yaw?))
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub controller: String,
    pub seed: u64,
    pub lost_control: bool,
    pub lost_control_reason: Option<String>,
    /// Simulated time reached, s.
    pub completed_s: f64,
    pub max_abs_tracking_error_deg_after_5s: Axes,
    /// The same after 10 s: what is left once an adaptation has had time.
    pub max_abs_tracking_error_deg_after_10s: Axes,
    pub rms_tracking_error_deg: Axes,
    pub rms_tracking_error_deg_after_5s: Axes,
    pub rms_sideslip_deg_after_5s: f64,
    pub max_tracking_error_minus_drift_deg_after_5s: Axes,
    pub observer_error_deg_at_2s: Axes,
    pub fault_estimate_error_deg_max_after_10s: Axes,
    pub disturbance_settle_s: Vec<EdgeSettle>,
    /// Whether the controller estimates the dynamic disturbance at all
    /// (the baselines do not: their settle times are then `null`).
    pub disturbance_estimated: bool,
    pub dynamic_disturbance_noise: Axes,
    pub saturated_fraction: f64,
    pub surfaces_within_limits: bool,
    pub max_abs_surface_deg: SurfaceValues,
    pub fault_observable: bool,
    pub clipped_fraction: Axes,
    /// Mean |du/dt| per surface, deg/s.
    pub surface_rate_deg_s: SurfaceValues,
    /// Reversals of each surface's command per second (chatter.rs).
    pub command_reversals_per_s: SurfaceValues,
    /// Any surface reversing more than 5 times a second.
    pub chattering: bool,
    pub effectiveness_error_start: Option<f64>,
    pub effectiveness_error_end: Option<f64>,
    pub required_surface_share: SurfaceValues,
    pub reference_feasible: bool,
    /// Mean wall time of one controller step, us (machine-dependent).
    pub mean_step_time_us: f64,
}

/// What the summary compares a run with: the plant's own effectiveness and
/// surface limits, and what the reference needs of them.
pub struct Truth {
    pub effectiveness: nalgebra::Matrix3<f64>,
    pub limits: skyhold_control::SurfaceLimits,
    pub required_surface_share: SurfaceValues,
}

/// `|D^-1 (G_hat - G)|_F`, `D = diag(|G_ii|)`; `None` for an all-zero G_hat.
pub fn effectiveness_error(
    g_hat: &nalgebra::Matrix3<f64>,
    g: &nalgebra::Matrix3<f64>,
) -> Option<f64> {
    if g_hat.iter().all(|&v| v == 0.0) {
        return None;
    }
    let d = g_hat - g;
    Some(
        nalgebra::Matrix3::from_fn(|i, j| d[(i, j)] / g[(i, i)].abs().max(f64::MIN_POSITIVE))
            .norm(),
    )
}

/// Per-axis max of `f` over the samples with t >= `from` (NaN if none).
fn max_after(samples: &[Sample], from: f64, f: impl Fn(&Sample, usize) -> f64) -> Axes {
    let mut m = [f64::NAN; 3];
    for s in samples.iter().filter(|s| s.t >= from - 1e-9) {
        for (i, mi) in m.iter_mut().enumerate() {
            let x = f(s, i);
            *mi = if mi.is_nan() { x } else { mi.max(x) };
        }
    }
    Axes::from(m)
}

fn rms_after(samples: &[Sample], from: f64) -> Axes {
    let window: Vec<_> = samples.iter().filter(|s| s.t >= from - 1e-9).collect();
    let mut r = [f64::NAN; 3];
    if !window.is_empty() {
        for (i, ri) in r.iter_mut().enumerate() {
            let sum: f64 = window.iter().map(|s| s.tracking_error[i].powi(2)).sum();
            *ri = (sum / window.len() as f64).sqrt().to_degrees();
        }
    }
    Axes::from(r)
}

fn rms_sideslip_after(samples: &[Sample], from: f64) -> f64 {
    let window: Vec<f64> = samples
        .iter()
        .filter(|s| s.t >= from - 1e-9)
        .map(|s| s.sideslip)
        .collect();
    if window.is_empty() {
        return f64::NAN;
    }
    (window.iter().map(|b| b * b).sum::<f64>() / window.len() as f64)
        .sqrt()
        .to_degrees()
}

pub fn summarize(
    scenario: &Scenario,
    trace: &Trace,
    stop: Option<&Stop>,
    truth: &Truth,
) -> Summary {
    let s = &trace.samples;
    let dt = 1.0 / scenario.control_rate_hz;
    let (lost_control, lost_control_reason) = match stop {
        None => (false, None),
        Some(Stop::LostControl { t, reason }) => (true, Some(format!("t = {t:.2} s: {reason}"))),
        Some(Stop::ControllerError { t, error }) => (
            true,
            Some(format!("t = {t:.2} s: controller error: {error}")),
        ),
    };
    let completed_s = s.last().map_or(0.0, |x| x.t + dt);
    let at_2s = s
        .iter()
        .min_by(|a, b| (a.t - 2.0).abs().total_cmp(&(b.t - 2.0).abs()))
        .filter(|x| (x.t - 2.0).abs() < dt);
    let observer = at_2s.map_or([f64::NAN; 3], |x| {
        let e = x.output.estimates.attitude - x.attitude;
        [0, 1, 2].map(|i| wrap_angle(e[i]).abs().to_degrees())
    });
    let limits = [
        truth.limits.aileron,
        truth.limits.elevator,
        truth.limits.rudder,
    ];
    let within = s.iter().all(|x| {
        (0..3).all(|i| {
            let c = x.output.command[i];
            c.is_finite() && c >= limits[i].min - 1e-12 && c <= limits[i].max + 1e-12
        })
    });
    let saturated = s
        .iter()
        .filter(|x| {
            x.output.saturated.iter().any(|&b| b)
                || saturate(&truth.limits, &x.output.command) != x.output.command
        })
        .count();
    let share = |n: usize| {
        if s.is_empty() {
            f64::NAN
        } else {
            n as f64 / s.len() as f64
        }
    };
    let clipped = [0, 1, 2].map(|i| share(s.iter().filter(|x| x.clipped[i]).count()));
    let max_surface = max_after(s, f64::NEG_INFINITY, |x, i| x.applied[i].abs().to_degrees());
    let applied: Vec<_> = s.iter().map(|x| x.applied).collect();
    let chatter = crate::chatter::chatter(&applied, &truth.limits, dt, completed_s);
    Summary {
        controller: trace.controller.clone(),
        seed: trace.seed,
        lost_control,
        lost_control_reason,
        completed_s,
        max_abs_tracking_error_deg_after_5s: max_after(s, 5.0, |x, i| {
            x.tracking_error[i].abs().to_degrees()
        }),
        max_abs_tracking_error_deg_after_10s: max_after(s, 10.0, |x, i| {
            x.tracking_error[i].abs().to_degrees()
        }),
        rms_tracking_error_deg: rms_after(s, f64::NEG_INFINITY),
        rms_tracking_error_deg_after_5s: rms_after(s, 5.0),
        rms_sideslip_deg_after_5s: rms_sideslip_after(s, 5.0),
        max_tracking_error_minus_drift_deg_after_5s: max_after(s, 5.0, |x, i| {
            (x.tracking_error[i].abs() - x.fault[i].abs()).to_degrees()
        }),
        observer_error_deg_at_2s: Axes::from(observer),
        fault_estimate_error_deg_max_after_10s: max_after(s, 10.0, |x, i| {
            (x.output.estimates.sensor_fault[i] - x.fault[i])
                .abs()
                .to_degrees()
        }),
        disturbance_settle_s: settle_times(scenario, s, completed_s),
        disturbance_estimated: s
            .iter()
            .any(|x| x.output.estimates.dynamic_disturbance != nalgebra::Vector3::zeros()),
        dynamic_disturbance_noise: error_spread(s, 10.0),
        saturated_fraction: share(saturated),
        surfaces_within_limits: within,
        max_abs_surface_deg: SurfaceValues {
            aileron: max_surface.roll,
            elevator: max_surface.pitch,
            rudder: max_surface.yaw,
        },
        fault_observable: s.last().is_some_and(|x| x.output.fault_observable),
        clipped_fraction: Axes::from(clipped),
        surface_rate_deg_s: chatter.surface_rate_deg_s,
        command_reversals_per_s: chatter.command_reversals_per_s,
        chattering: chatter.chattering,
        effectiveness_error_start: s.first().and_then(|x| {
            effectiveness_error(&x.output.estimates.effectiveness, &truth.effectiveness)
        }),
        effectiveness_error_end: s.last().and_then(|x| {
            effectiveness_error(&x.output.estimates.effectiveness, &truth.effectiveness)
        }),
        required_surface_share: truth.required_surface_share,
        reference_feasible: [
            truth.required_surface_share.aileron,
            truth.required_surface_share.elevator,
            truth.required_surface_share.rudder,
        ]
        .iter()
        .all(|&share| share <= 1.0),
        mean_step_time_us: if s.is_empty() {
            f64::NAN
        } else {
            s.iter().map(|x| x.step_time_ns as f64).sum::<f64>() / s.len() as f64 / 1e3
        },
    }
}

/// Standard deviation of the dynamic-disturbance estimate's error for t >= `from`.
fn error_spread(samples: &[Sample], from: f64) -> Axes {
    let window: Vec<_> = samples.iter().filter(|x| x.t >= from - 1e-9).collect();
    let n = window.len() as f64;
    let spread = |i: usize| {
        let e: Vec<f64> = window
            .iter()
            .map(|x| x.output.estimates.dynamic_disturbance[i] - x.lumped_disturbance[i])
            .collect();
        let mean = e.iter().sum::<f64>() / n;
        (e.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt()
    };
    Axes::from([spread(0), spread(1), spread(2)])
}

fn settle_times(scenario: &Scenario, s: &[Sample], completed_s: f64) -> Vec<EdgeSettle> {
    let edges = scenario.gust_edges();
    let lasting = scenario.gust.end - scenario.gust.start;
    let dt = 1.0 / scenario.control_rate_hz;
    let average = ((SETTLE_AVERAGE_S / dt).round() as usize).max(1);
    let mut out = Vec::with_capacity(edges.len());
    for (k, &edge) in edges.iter().enumerate() {
        let window_end = edges.get(k + 1).copied().unwrap_or(edge + lasting);
        let in_window: Vec<&Sample> = s
            .iter()
            .filter(|x| x.t >= edge - 1e-9 && x.t < window_end - 1e-9)
            .collect();
        let covered = completed_s >= window_end - 1e-9;
        let axis = |i: usize| -> Option<f64> {
            let tolerance = 0.1 * scenario.gust.amplitude[i].abs();
            let has_estimate = s
                .iter()
                .any(|x| x.output.estimates.dynamic_disturbance[i] != 0.0);
            if !covered || tolerance == 0.0 || !has_estimate {
                return None;
            }
            let error =
                |x: &Sample| x.output.estimates.dynamic_disturbance[i] - x.lumped_disturbance[i];
            let start = s.iter().position(|x| x.t >= edge - 1e-9).unwrap_or(0);
            let outside: Vec<bool> = (0..in_window.len())
                .map(|j| {
                    let first = (start + j + 1).saturating_sub(average);
                    let window = &s[first..=start + j];
                    (window.iter().map(error).sum::<f64>() / window.len() as f64).abs() > tolerance
                })
                .collect();
            match outside.iter().rposition(|&o| o) {
                None => Some(0.0),
                Some(last) if last + 1 == in_window.len() => None,
                Some(last) => Some(in_window[last].t + dt - edge),
            }
        };
        out.push(EdgeSettle {
            edge_s: edge,
            roll: axis(0),
            pitch: axis(1),
            yaw: axis(2),
        });
    }
    out
}

/// The larger of two figures; a NaN (an empty window: a run that ended
/// early) wins, since it is the worst.
fn worst(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

/// Per-axis `worst` over runs.
fn worst_axes(items: &[&Summary], f: impl Fn(&Summary) -> Axes) -> Axes {
    let mut w = Axes {
        roll: f64::NEG_INFINITY,
        pitch: f64::NEG_INFINITY,
        yaw: f64::NEG_INFINITY,
    };
    for s in items {
        let a = f(s);
        w = Axes {
            roll: worst(w.roll, a.roll),
            pitch: worst(w.pitch, a.pitch),
            yaw: worst(w.yaw, a.yaw),
        };
    }
    w
}

/// The largest of an optional value over runs; `None` if any run has none.
fn worst_option(runs: &[Summary], f: impl Fn(&Summary) -> Option<f64>) -> Option<f64> {
    runs.iter()
        .map(f)
        .try_fold(f64::NEG_INFINITY, |m, x| Some(m.max(x?)))
}

impl Summary {
    /// The worst case over several runs of one controller (several seeds):
    /// the largest error, settling time and saturation, any loss of control,
    /// surfaces within limits and fault observable only if they were in every run.
    /// `seed` is the first run's.
    pub fn worst(runs: &[Summary]) -> Option<Summary> {
        let first = runs.first()?;
        let items: Vec<&Summary> = runs.iter().collect();
        let max = |f: fn(&Summary) -> f64| runs.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
        let settle = (0..first.disturbance_settle_s.len())
            .map(|k| {
                let axis = |g: fn(&EdgeSettle) -> Option<f64>| {
                    runs.iter()
                        .map(|s| s.disturbance_settle_s.get(k).and_then(g))
                        .try_fold(0.0f64, |m, x| Some(m.max(x?)))
                };
                EdgeSettle {
                    edge_s: first.disturbance_settle_s[k].edge_s,
                    roll: axis(|e| e.roll),
                    pitch: axis(|e| e.pitch),
                    yaw: axis(|e| e.yaw),
                }
            })
            .collect();
        Some(Summary {
            controller: first.controller.clone(),
            seed: first.seed,
            lost_control: runs.iter().any(|s| s.lost_control),
            lost_control_reason: runs.iter().find_map(|s| {
                s.lost_control_reason
                    .as_ref()
                    .map(|r| format!("seed {}: {r}", s.seed))
            }),
            completed_s: runs
                .iter()
                .map(|s| s.completed_s)
                .fold(f64::INFINITY, f64::min),
            max_abs_tracking_error_deg_after_5s: worst_axes(&items, |s| {
                s.max_abs_tracking_error_deg_after_5s
            }),
            max_abs_tracking_error_deg_after_10s: worst_axes(&items, |s| {
                s.max_abs_tracking_error_deg_after_10s
            }),
            rms_tracking_error_deg: worst_axes(&items, |s| s.rms_tracking_error_deg),
            rms_tracking_error_deg_after_5s: worst_axes(&items, |s| {
                s.rms_tracking_error_deg_after_5s
            }),
            // A run that ended before 5 s keeps its NaN (`worst`).
            rms_sideslip_deg_after_5s: runs
                .iter()
                .map(|s| s.rms_sideslip_deg_after_5s)
                .fold(f64::NEG_INFINITY, worst),
            max_tracking_error_minus_drift_deg_after_5s: worst_axes(&items, |s| {
                s.max_tracking_error_minus_drift_deg_after_5s
            }),
            observer_error_deg_at_2s: worst_axes(&items, |s| s.observer_error_deg_at_2s),
            fault_estimate_error_deg_max_after_10s: worst_axes(&items, |s| {
                s.fault_estimate_error_deg_max_after_10s
            }),
            disturbance_settle_s: settle,
            disturbance_estimated: runs.iter().all(|s| s.disturbance_estimated),
            dynamic_disturbance_noise: worst_axes(&items, |s| s.dynamic_disturbance_noise),
            saturated_fraction: max(|s| s.saturated_fraction),
            surfaces_within_limits: runs.iter().all(|s| s.surfaces_within_limits),
            max_abs_surface_deg: SurfaceValues {
                aileron: max(|s| s.max_abs_surface_deg.aileron),
                elevator: max(|s| s.max_abs_surface_deg.elevator),
                rudder: max(|s| s.max_abs_surface_deg.rudder),
            },
            fault_observable: runs.iter().all(|s| s.fault_observable),
            clipped_fraction: worst_axes(&items, |s| s.clipped_fraction),
            surface_rate_deg_s: SurfaceValues {
                aileron: max(|s| s.surface_rate_deg_s.aileron),
                elevator: max(|s| s.surface_rate_deg_s.elevator),
                rudder: max(|s| s.surface_rate_deg_s.rudder),
            },
            command_reversals_per_s: SurfaceValues {
                aileron: max(|s| s.command_reversals_per_s.aileron),
                elevator: max(|s| s.command_reversals_per_s.elevator),
                rudder: max(|s| s.command_reversals_per_s.rudder),
            },
            chattering: runs.iter().any(|s| s.chattering),
            effectiveness_error_start: worst_option(runs, |s| s.effectiveness_error_start),
            effectiveness_error_end: worst_option(runs, |s| s.effectiveness_error_end),
            required_surface_share: first.required_surface_share,
            reference_feasible: runs.iter().all(|s| s.reference_feasible),
            mean_step_time_us: max(|s| s.mean_step_time_us),
        })
    }
}
