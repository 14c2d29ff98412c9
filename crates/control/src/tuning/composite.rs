//! The composite controller's gains from its bandwidths (see `tuning` for
//! the rules and docs/controller.md for their derivation).

use nalgebra::{Matrix3, Vector3};

use super::axis_loop::AxisLoop;
use super::estimators::estimator_boost;
use super::{
    CompositeBandwidths, MAX_STEP_GAIN, MIN_AIRSPEED_SCALE, MIN_DAMPING, MIN_DECAY_SHARE,
    RATE_OVER_ATTITUDE, REVERSAL_THRESHOLD, noise_share,
};
use crate::airframe_model::NaturalDynamics;
use crate::config::{Axes, CompositeConfig};
use crate::error::{Error, FieldViolation, Result, join_path, number};

const AXES: [&str; 3] = ["roll", "pitch", "yaw"];

/// G errors the robust check samples, as exponents of `model_error`.
const RHO_SAMPLES: [f64; 7] = [-1.0, -2.0 / 3.0, -1.0 / 3.0, 0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0];

fn get(a: &Axes, i: usize) -> f64 {
    a.vector()[i]
}

fn set(a: &mut Axes, i: usize, v: f64) {
    match i {
        0 => a.roll = v,
        1 => a.pitch = v,
        _ => a.yaw = v,
    }
}

/// The ratio rules on a set of bandwidths (requested or effective), by path
/// under `prefix`.
fn ratio_violations(
    prefix: &str,
    attitude: &Axes,
    rate: &Axes,
    gyro: &Axes,
    model_error: f64,
    period: Option<f64>,
) -> Vec<FieldViolation> {
    let mut v = Vec::new();
    for (i, axis) in AXES.iter().enumerate() {
        let (a, r, l) = (get(attitude, i), get(rate, i), get(gyro, i));
        if r < RATE_OVER_ATTITUDE * model_error * a {
            v.push(FieldViolation::new(
                join_path(prefix, &format!("rate.{axis}")),
                format!(
                    "the rate loop ({} rad/s) at the weakest authority the model error allows \
                     ({} / {} = {:.3} rad/s) must be at least {RATE_OVER_ATTITUDE} times \
                     the attitude loop ({} rad/s)",
                    number(r),
                    number(r),
                    number(model_error),
                    r / model_error,
                    number(a)
                ),
            ));
        }
        let Some(period) = period else { continue };
        for (name, k) in [("rate", r), ("gyro", l)] {
            let g = model_error * k * period;
            if g > MAX_STEP_GAIN {
                v.push(FieldViolation::new(
                    join_path(prefix, &format!("{name}.{axis}")),
                    format!(
                        "per-step loop gain {} x {} rad/s x {} s = {g:.3} exceeds \
                         {MAX_STEP_GAIN} (stable below 2) at the largest G error; lower it or \
                         raise the control rate",
                        number(model_error),
                        number(k),
                        number(period)
                    ),
                ));
            }
        }
    }
    v
}

/// The rules a tuned configuration must meet, on its requested bandwidths
/// and on its effective gains (explicit gains included): checked by
/// `validate` on every configuration whose bandwidths are enabled.
pub(crate) fn check_composite(cfg: &CompositeConfig) -> Vec<FieldViolation> {
    let mut v = check_composite_requested(cfg);
    if v.is_empty() {
        v.extend(check_effective(cfg));
    }
    v
}

/// The noise, model-error and ratio rules on the requested bandwidths.
fn check_requested_rules(cfg: &CompositeConfig) -> Vec<FieldViolation> {
    let b = &cfg.bandwidths;
    let mut v = Vec::new();
    if !(b.model_error.is_finite() && b.model_error >= 1.0) {
        v.push(FieldViolation::new(
            "bandwidths.model_error",
            format!("must be finite and >= 1, got {}", number(b.model_error)),
        ));
        return v;
    }
    for (name, x) in [
        ("bandwidths.attitude_noise", b.attitude_noise),
        ("bandwidths.gyro_noise", b.gyro_noise),
    ] {
        if !(x.is_finite() && x >= 0.0) {
            v.push(FieldViolation::new(
                name,
                format!("must be finite and >= 0, got {}", number(x)),
            ));
        }
    }
    // The requested bandwidths are targets the derivation slows down to
    // the per-step limit; only their ratio is theirs to keep.
    v.extend(ratio_violations(
        "bandwidths",
        &b.attitude,
        &b.rate,
        &b.gyro,
        b.model_error,
        None,
    ));
    v
}

/// The ratio and per-step rules on the effective gains, named by the gains' own paths.
fn check_effective(cfg: &CompositeConfig) -> Vec<FieldViolation> {
    let b = &cfg.bandwidths;
    let mut v = Vec::new();
    {
        for mut violation in ratio_violations(
            "",
            &cfg.tracking.ke1,
            &cfg.tracking.ke2,
            &cfg.observer.gyro_gain,
            b.model_error,
            Some(cfg.control_period),
        ) {
            violation.field = violation
                .field
                .replacen("rate.", "tracking.ke2.", 1)
                .replacen("gyro.", "observer.gyro_gain.", 1);
            v.push(violation);
        }
    }
    v
}

/// The attitude bandwidth at which the backstepping cross term keeps the
/// paper's unit gain; elsewhere it scales with Ke1^2, so that every loop of
/// an axis scales with one speed (the weighted Lyapunov function
/// `|e1|^2 / 2 + |e2|^2 / (2 kappa)` keeps the design's proof for any kappa > 0).
pub const CROSS_COUPLING_REFERENCE: f64 = 5.0;

fn cross_coupling(ke1: f64) -> f64 {
    (ke1 / CROSS_COUPLING_REFERENCE).powi(2)
}

/// Factors on the disturbance observer, the gyro injection and the output
/// filter at a `blend` between the preset's ratios (0) and the robust shape
/// (1): a slower disturbance observer, a faster injection and output filter,
/// whose damping holds over the whole G error at any speed (the preset's
/// ratios are the better disturbance rejection, damped only where the
/// discrete step adds damping, at high speed).
fn blended(blend: f64) -> (f64, f64, f64) {
    (1.0 - 0.75 * blend, 1.0 + blend, 1.0 + 2.0 * blend)
}

/// The speed an axis that is robust at none was tried at, as a share of
/// its requested bandwidths, and whether the noise (not the per-step
/// limit of the control rate) set it.
#[derive(Debug, Clone, Copy)]
struct Slowed {
    speed: f64,
    by_noise: bool,
}

/// Blends tried in turn when an axis is not robust at any speed the noise allows.
const BLENDS: [f64; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];

/// For every axis the fastest speed within the per-step limit and the noise
/// budget, and the first blend at which the loop is then robust (at that
/// speed or down to a quarter of it); for an axis where none is, the speed
/// the limits allowed at the last blend, and which limit set it.
fn solve(
    start: [f64; 3],
    g_inv: &Matrix3<f64>,
    budget: &Vector3<f64>,
    noise: impl Fn(usize, f64, f64) -> f64,
    step_limit: impl Fn(usize, f64) -> f64,
    robust: impl Fn(usize, f64, f64) -> bool,
) -> [std::result::Result<(f64, f64), Slowed>; 3] {
    let mut blend = [0usize; 3];
    loop {
        let mut stepped = start;
        for (i, s) in stepped.iter_mut().enumerate() {
            *s = s.min(step_limit(i, BLENDS[blend[i]]));
        }
        let speed = noise_limited(stepped, g_inv, budget, |i, s| noise(i, s, BLENDS[blend[i]]));
        let found: [Option<f64>; 3] =
            std::array::from_fn(|i| robust_speed(speed[i], |s| robust(i, s, BLENDS[blend[i]])));
        let mut retry = false;
        for i in 0..3 {
            if found[i].is_none() && blend[i] + 1 < BLENDS.len() {
                blend[i] += 1;
                retry = true;
            }
        }
        if !retry {
            return std::array::from_fn(|i| {
                found[i].map(|s| (s, BLENDS[blend[i]])).ok_or(Slowed {
                    speed: speed[i],
                    by_noise: speed[i] < stepped[i],
                })
            });
        }
    }
}

/// The per-axis loop of axis `i` with gyro rates (`gyro`) or without,
/// every bandwidth scaled by `speed`, and the gyro-rate estimators (the
/// observer's attitude and gyro injections and the disturbance observer)
/// `boost` times more (`estimators.rs`; 1 but where the period holds the
/// rate loop back).
fn axis_loop(
    b: &CompositeBandwidths,
    period: f64,
    i: usize,
    speed: f64,
    blend: f64,
    gyro: bool,
    boost: f64,
) -> AxisLoop {
    let s = speed;
    let (dob, injection, output) = blended(blend);
    let common = AxisLoop {
        period,
        ke1: s * get(&b.attitude, i),
        ke2: s * get(&b.rate, i),
        cross: cross_coupling(s * get(&b.attitude, i)),
        c1: 0.0,
        c2: 0.0,
        gyro_gain: 0.0,
        k2: 0.0,
        tau1: s * get(&b.auxiliary, i),
        tau2: s * get(&b.auxiliary, i),
        filter_time_constant: 1.0 / (s * get(&b.command_filter, i)),
        output_bandwidth: 0.0,
        cancel_injections: false,
        rho: 1.0,
        damping: 0.0,
        stiffness: 0.0,
    };
    match gyro {
        true => {
            let e = s * boost;
            let w = e * get(&b.observer.bandwidth, i);
            AxisLoop {
                c1: 2.0 * b.observer.damping * w,
                c2: w * w,
                gyro_gain: injection * e * get(&b.gyro, i),
                k2: dob * e * get(&b.disturbance, i),
                output_bandwidth: output * s * get(&b.output, i),
                ..common
            }
        }
        false => {
            let w = s * get(&b.observer_no_gyro.bandwidth, i);
            AxisLoop {
                c1: 2.0 * b.observer_no_gyro.damping * w,
                c2: w * w,
                k2: dob * s * get(&b.disturbance_no_gyro, i),
                output_bandwidth: output * s * get(&b.output_no_gyro, i),
                ..common
            }
        }
    }
}

/// Every mode of the loop decays, for every sampled G error, with and
/// without the airframe's own dynamics.
fn robust(a: &AxisLoop, model_error: f64, natural: &[(f64, f64)]) -> bool {
    let min_decay = MIN_DECAY_SHARE * a.ke1;
    RHO_SAMPLES.iter().all(|&p| {
        natural.iter().all(|&(damping, stiffness)| {
            let l = AxisLoop {
                rho: model_error.powf(p),
                damping,
                stiffness,
                ..*a
            };
            l.modes().is_some_and(|modes| {
                modes
                    .iter()
                    .all(|&(r, z)| r < 1.0 && -r.ln() / a.period >= min_decay && z >= MIN_DAMPING)
            })
        })
    })
}

/// The fastest speed at most `start`, and no slower than a quarter of it,
/// at which `robust` holds (it need not be monotonic: the loops are
/// checked from the top down).
fn robust_speed(start: f64, robust: impl Fn(f64) -> bool) -> Option<f64> {
    (0..=12)
        .map(|k| start * 0.25f64.powf(k as f64 / 12.0))
        .find(|&s| robust(s))
}

/// Below this share of its requested bandwidths, an axis the noise slowed
/// is reported as slowed by the noise, not as a loop to retune.
const NOISE_BOUND_SPEED: f64 = 0.05;

/// An axis no speed and blend makes robust, slowed to `slowed`.
fn not_robust(axis: usize, mode: &str, model_error: f64, slowed: Slowed) -> FieldViolation {
    let (name, without) = (
        AXES[axis],
        if mode.is_empty() {
            ""
        } else {
            " without a gyro"
        },
    );
    let (speed, error) = (slowed.speed, number(model_error));
    let description = if speed < NOISE_BOUND_SPEED && slowed.by_noise {
        format!(
            "the stated sensor noise, through G^-1 onto surfaces that reverse at \
             {REVERSAL_THRESHOLD} of their travel, allows the {name} loops{without} only \
             {speed:.1e} of their bandwidths, too slow to keep every mode decaying for a G \
             error up to {error}x: the vehicle's authority about this axis, its surfaces' \
             travel or the stated noise (bandwidths.attitude_noise, bandwidths.gyro_noise) \
             leaves the loop no room"
        )
    } else if speed < NOISE_BOUND_SPEED {
        format!(
            "the control rate allows the {name} loops{without} only {speed:.1e} of their \
             bandwidths (the per-step limit), too slow to keep every mode decaying for a G \
             error up to {error}x: raise the control rate"
        )
    } else {
        format!(
            "the {name} loops{without} do not keep every mode decaying (damping >= \
             {MIN_DAMPING}) for a G error up to {error}x at any speed the noise and the \
             control rate allow (at most {speed:.2} of the requested bandwidths): lower the \
             disturbance observer, gyro or output bandwidths relative to the rate loop"
        )
    };
    FieldViolation::new(format!("bandwidths.disturbance{mode}.{name}"), description)
}

/// Reversal threshold of each surface, rad.
fn thresholds(cfg: &CompositeConfig) -> Vector3<f64> {
    let s = &cfg.surfaces;
    Vector3::new(
        s.aileron.max - s.aileron.min,
        s.elevator.max - s.elevator.min,
        s.rudder.max - s.rudder.min,
    ) * REVERSAL_THRESHOLD
}

/// Each axis's share of each surface's noise variance: row j the surface,
/// column i axis i's increment spread `sigma[i]` through `G^-1`.
pub(super) fn surface_noise(g_inv: &Matrix3<f64>, sigma: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::from_fn(|j, i| (g_inv[(j, i)] * sigma[i]).powi(2))
}

/// The largest speeds (each <= its start) at which the noise-driven
/// increments of every surface command stay within the budget; `noise(i,
/// speed)` is axis i's increment spread in rad/s^2.
fn noise_limited(
    start: [f64; 3],
    g_inv: &Matrix3<f64>,
    budget: &Vector3<f64>,
    noise: impl Fn(usize, f64) -> f64,
) -> [f64; 3] {
    let mut speed = start;
    for _ in 0..40 {
        let sigma = Vector3::from_fn(|i, _| noise(i, speed[i]));
        let contribution = surface_noise(g_inv, &sigma);
        let per_surface = Vector3::from_fn(|j, _| contribution.row(j).sum().sqrt());
        let ratios = per_surface.component_div(budget);
        let (j, worst) = ratios.argmax();
        if worst <= 1.0 {
            break;
        }
        let total = contribution.row(j).sum();
        for (i, s) in speed.iter_mut().enumerate() {
            let share = if total > 0.0 {
                contribution[(j, i)] / total
            } else {
                1.0 / 3.0
            };
            // Noise grows about as speed^2.5: shrink each axis by its share.
            if !worst.is_finite() {
                *s *= 0.5;
            } else {
                *s *= worst.powf(-share / 2.5).max(0.5);
            }
        }
    }
    speed
}

/// Each axis's `k` of `tracking.airspeed_exponent`. At the airspeed scale
/// `MIN_AIRSPEED_SCALE` G is that share of the nominal, and the speeds the
/// noise rule allows there (through `G^-1 / s`, every axis at once) are
/// `s^k` of those at trim; noise grows about as a power of speed, so the
/// step interpolates between. The slowed loops are checked robust at
/// `SCHEDULE_RUNGS` airspeeds down to the lowest (the airframe's own
/// dynamics at each): a loop whose damping at the largest G error comes
/// from the discrete step loses it as it slows, and then takes the largest
/// smaller `k` that holds (0: its gains at every airspeed). `noise(i,
/// speed, blend, boost)` is the axis's noise spread, `robust(i, speed,
/// blend, boost, scale)` whether its loop is robust at that airspeed scale.
fn airspeed_exponent(
    with: &[(f64, f64); 3],
    boost: &[f64; 3],
    g_inv: &Matrix3<f64>,
    budget: &Vector3<f64>,
    noise: impl Fn(usize, f64, f64, f64) -> f64,
    robust: impl Fn(usize, f64, f64, f64, f64) -> bool,
) -> [f64; 3] {
    let speed: [f64; 3] = std::array::from_fn(|i| with[i].0);
    let low = noise_limited(speed, &(g_inv / MIN_AIRSPEED_SCALE), budget, |i, s| {
        noise(i, s, with[i].1, boost[i])
    });
    std::array::from_fn(|i| {
        let (blend, boost) = (with[i].1, boost[i]);
        let noise_k = ((low[i] / speed[i]).ln() / MIN_AIRSPEED_SCALE.ln()).clamp(0.0, 1.0);
        let holds = |k: f64| {
            (1..=SCHEDULE_RUNGS).all(|j| {
                let scale = MIN_AIRSPEED_SCALE.powf(j as f64 / SCHEDULE_RUNGS as f64);
                robust(i, speed[i] * scale.powf(k), blend, boost, scale)
            })
        };
        (0..SCHEDULE_RUNGS)
            .map(|n| noise_k * (1.0 - n as f64 / SCHEDULE_RUNGS as f64))
            .find(|&k| holds(k))
            .unwrap_or(0.0)
    })
}

/// Airspeeds (and smaller exponents) the airspeed schedule is checked at.
const SCHEDULE_RUNGS: usize = 8;

/// Derives the gains of a composite configuration whose bandwidths are
/// enabled, for its nominal effectiveness, surfaces and control period;
/// `natural` is the airframe's own per-axis dynamics when known. Leaves a
/// configuration with bandwidths off as it is. Fails, naming the loop, when
/// the requested bandwidths break the ratio or per-step rules.
pub fn derive_composite(
    cfg: &mut CompositeConfig,
    natural: Option<&NaturalDynamics>,
) -> Result<()> {
    if !cfg.bandwidths.enabled {
        return Ok(());
    }
    let mut violations = crate::validate::composite_fields(cfg);
    if violations.is_empty() {
        violations = check_composite_requested(cfg);
    }
    if !violations.is_empty() {
        return Err(Error::InvalidArgument(violations));
    }
    let b = cfg.bandwidths;
    let t = cfg.control_period;
    let e = b.model_error;
    let g_inv = cfg
        .effectiveness
        .nominal
        .matrix()
        .try_inverse()
        .ok_or_else(|| Error::invalid("effectiveness.nominal", "matrix must be invertible"))?;
    let budget = thresholds(cfg) * noise_share(t);
    // The airframe's own dynamics at the airspeed scale `q` (`(V /
    // V_trim)^2`): stiffness goes with the dynamic pressure, damping with
    // it over V.
    let variants_at = |i: usize, q: f64| -> Vec<(f64, f64)> {
        let mut v = vec![(0.0, 0.0)];
        if let Some(n) = natural {
            v.push((n.damping[i] * q.sqrt(), n.stiffness[i] * q));
        }
        v
    };
    let variants = |i: usize| variants_at(i, 1.0);

    // The speed rule 1 allows a loop of bandwidth `k` (rad/s at speed 1).
    let per_step = |k: f64| MAX_STEP_GAIN / (e * k * t);
    let noise_of = |a: &AxisLoop| a.increment_noise(b.attitude_noise, b.gyro_noise);
    // With a gyro: per-step limit, then noise, then robustness.
    let with = solve(
        [1.0; 3],
        &g_inv,
        &budget,
        |i, s, l| noise_of(&axis_loop(&b, t, i, s, l, true, 1.0)),
        |i, l| per_step(get(&b.rate, i).max(blended(l).1 * get(&b.gyro, i))),
        |i, s, l| robust(&axis_loop(&b, t, i, s, l, true, 1.0), e, &variants(i)),
    );
    let mut violations = Vec::new();
    let with: [(f64, f64); 3] = std::array::from_fn(|i| {
        with[i].unwrap_or_else(|slowed| {
            violations.push(not_robust(i, "", e, slowed));
            (1.0, 0.0)
        })
    });
    // Without a gyro: the no-gyro loops, at most as fast as with one, limited
    // by robustness alone. The rate estimate is then the differentiated
    // attitude: loops slow enough for its noise not to reach the surfaces
    // lose the aircraft to the first gust (docs/controller.md), so losing it
    // is the worse failure. The observer carries no model of the airframe's
    // own short period, so the check covers the G error on the bare axis.
    let without = solve(
        std::array::from_fn(|i| with[i].0),
        &g_inv,
        &Vector3::repeat(f64::INFINITY),
        |_, _, _| 0.0,
        |_, _| f64::INFINITY,
        |i, s, l| robust(&axis_loop(&b, t, i, s, l, false, 1.0), e, &[(0.0, 0.0)]),
    );
    let without: [(f64, f64); 3] = std::array::from_fn(|i| {
        without[i].unwrap_or_else(|slowed| {
            violations.push(not_robust(i, "_no_gyro", e, slowed));
            (1.0, 0.0)
        })
    });
    if !violations.is_empty() {
        return Err(Error::InvalidArgument(violations));
    }
    let speed: [f64; 3] = std::array::from_fn(|i| with[i].0);
    let boost = estimator_boost(
        &with,
        &g_inv,
        &budget,
        |i, l| {
            let control = per_step(get(&b.rate, i));
            let injection = per_step(blended(l).1 * get(&b.gyro, i));
            (control, injection)
        },
        |i, s, l, k| {
            let a = axis_loop(&b, t, i, s, l, true, k);
            robust(&a, e, &variants(i)).then(|| noise_of(&a))
        },
    );

    let exponent = airspeed_exponent(
        &with,
        &boost,
        &g_inv,
        &budget,
        |i, s, l, k| noise_of(&axis_loop(&b, t, i, s, l, true, k)),
        |i, s, l, k, q| robust(&axis_loop(&b, t, i, s, l, true, k), e, &variants_at(i, q)),
    );

    for i in 0..3 {
        let ((s, l), (g, m)) = (with[i], without[i]);
        let with = axis_loop(&b, t, i, s, l, true, boost[i]);
        let without = axis_loop(&b, t, i, g, m, false, 1.0);
        set(&mut cfg.tracking.ke1, i, with.ke1);
        set(&mut cfg.tracking.ke2, i, with.ke2);
        set(&mut cfg.tracking.cross_coupling, i, with.cross);
        set(&mut cfg.observer.gyro_gain, i, with.gyro_gain);
        set(&mut cfg.observer.c1, i, with.c1);
        set(&mut cfg.observer.c2, i, with.c2);
        set(&mut cfg.observer.c1_no_gyro, i, without.c1);
        set(&mut cfg.observer.c2_no_gyro, i, without.c2);
        set(&mut cfg.disturbance.k2, i, with.k2);
        set(&mut cfg.disturbance.k2_no_gyro, i, without.k2);
        set(&mut cfg.auxiliary.tau1, i, with.tau1);
        set(&mut cfg.auxiliary.tau2, i, with.tau2);
        set(&mut cfg.tracking.output_bandwidth, i, with.output_bandwidth);
        set(
            &mut cfg.tracking.output_bandwidth_no_gyro,
            i,
            without.output_bandwidth,
        );
        set(&mut cfg.tracking.no_gyro_speed, i, g / s);
        set(&mut cfg.tracking.airspeed_exponent, i, exponent[i]);
    }
    // One virtual-control filter for all axes: the fastest axis's.
    cfg.tracking.filter_time_constant = (0..3)
        .map(|i| 1.0 / (speed[i] * get(&b.command_filter, i)))
        .fold(f64::INFINITY, f64::min);
    cfg.tracking.cancel_injections = false;
    Ok(())
}

/// The rules on the requested bandwidths alone.
fn check_composite_requested(cfg: &CompositeConfig) -> Vec<FieldViolation> {
    let b = &cfg.bandwidths;
    let mut v = Vec::new();
    let groups = [
        ("attitude", b.attitude),
        ("rate", b.rate),
        ("gyro", b.gyro),
        ("observer.bandwidth", b.observer.bandwidth),
        ("observer_no_gyro.bandwidth", b.observer_no_gyro.bandwidth),
        ("disturbance", b.disturbance),
        ("disturbance_no_gyro", b.disturbance_no_gyro),
        ("auxiliary", b.auxiliary),
        ("command_filter", b.command_filter),
        ("output", b.output),
        ("output_no_gyro", b.output_no_gyro),
    ];
    for (name, a) in groups {
        for (i, axis) in AXES.iter().enumerate() {
            let x = get(&a, i);
            if !(x.is_finite() && x > 0.0) {
                v.push(FieldViolation::new(
                    format!("bandwidths.{name}.{axis}"),
                    format!("must be finite and > 0 rad/s, got {}", number(x)),
                ));
            }
        }
    }
    for (name, z) in [
        ("observer.damping", b.observer.damping),
        ("observer_no_gyro.damping", b.observer_no_gyro.damping),
    ] {
        if !(z.is_finite() && z > 0.0) {
            v.push(FieldViolation::new(
                format!("bandwidths.{name}"),
                format!("must be finite and > 0, got {}", number(z)),
            ));
        }
    }
    if !v.is_empty() {
        return v;
    }
    for (i, axis) in AXES.iter().enumerate() {
        for (name, faster) in [
            ("command_filter", get(&b.command_filter, i)),
            ("output", get(&b.output, i)),
        ] {
            let r = get(&b.rate, i);
            if faster < r {
                v.push(FieldViolation::new(
                    format!("bandwidths.{name}.{axis}"),
                    format!(
                        "{} rad/s must be at least the rate loop's {} rad/s",
                        number(faster),
                        number(r)
                    ),
                ));
            }
        }
    }
    v.extend(check_requested_rules(cfg));
    v
}
