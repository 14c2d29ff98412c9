//! INDI's gains from its bandwidths, by the rules of `tuning` applied to
//! its three loops (docs/controller.md, "INDI"):
//!
//! - **The increment loop.** With the filter `H` on both the gyro and the
//!   command, a true effectiveness `rho` times the nominal closes the
//!   increment as `s^2 + 2 zeta w s + rho w^2` (Smeur et al. 2016): stable
//!   for any rho > 0 in continuous time, its frequency `sqrt(rho) w`. The
//!   per-step rule bounds the fastest, `sqrt(model_error) w T <= MAX_STEP_GAIN`.
//! - **Loop separation.** The increment at the weakest authority,
//!   `w / sqrt(model_error)`, is `RATE_OVER_ATTITUDE` times the rate loop,
//!   and the rate loop that times the attitude loop (INDI makes the rate
//!   loop's speed its own gain, whatever G is).
//!
//! An axis whose requested filter breaks the per-step rule runs its three
//! loops slower by one factor, keeping the preset's ratios; a request that
//! breaks the separation is refused with its loop named.

use super::{MAX_STEP_GAIN, RATE_OVER_ATTITUDE};
use crate::config::{Axes, IndiConfig};
use crate::error::{Error, FieldViolation, Result, join_path, number};
use crate::violations::Violations;

const AXES: [&str; 3] = ["roll", "pitch", "yaw"];

/// The separation and per-step rules on one set of loops, named under
/// `rate` / `filter` (the caller maps the names to its paths).
fn rule_violations(
    attitude: &Axes,
    rate: &Axes,
    filter: &Axes,
    model_error: f64,
    period: Option<f64>,
) -> Vec<(String, String)> {
    let root = model_error.sqrt();
    let mut v = Vec::new();
    for (i, axis) in AXES.iter().enumerate() {
        let (a, r, w) = (attitude.vector()[i], rate.vector()[i], filter.vector()[i]);
        if r < RATE_OVER_ATTITUDE * a {
            v.push((
                format!("rate.{axis}"),
                format!(
                    "the rate loop ({r} rad/s) must be at least {RATE_OVER_ATTITUDE} times the \
                     attitude loop ({a} rad/s)"
                ),
            ));
        }
        if w / root < RATE_OVER_ATTITUDE * r {
            v.push((
                format!("filter.{axis}"),
                format!(
                    "the increment loop at the weakest authority ({w} / sqrt({model_error}) = \
                     {:.3} rad/s) must be at least {RATE_OVER_ATTITUDE} times the rate loop ({r} rad/s)",
                    w / root
                ),
            ));
        }
        if let Some(t) = period
            && root * w * t > MAX_STEP_GAIN
        {
            v.push((
                format!("filter.{axis}"),
                format!(
                    "per-step gain sqrt({model_error}) x {w} rad/s x {t} s = {:.3} exceeds \
                     {MAX_STEP_GAIN} at the largest G error; lower it or raise the control rate",
                    root * w * t
                ),
            ));
        }
    }
    v
}

fn requested(cfg: &IndiConfig) -> Vec<FieldViolation> {
    let b = &cfg.bandwidths;
    if !(b.model_error.is_finite() && b.model_error >= 1.0) {
        return vec![FieldViolation::new(
            "bandwidths.model_error",
            format!("must be finite and >= 1, got {}", number(b.model_error)),
        )];
    }
    let mut checks = Violations::new();
    checks.axes("bandwidths.attitude", &b.attitude, Violations::positive);
    checks.axes("bandwidths.rate", &b.rate, Violations::positive);
    checks.axes(
        "bandwidths.filter.bandwidth",
        &b.filter.bandwidth,
        Violations::positive,
    );
    checks.positive("bandwidths.filter.damping", b.filter.damping);
    if !checks.is_empty() {
        return checks.into_vec();
    }
    rule_violations(
        &b.attitude,
        &b.rate,
        &b.filter.bandwidth,
        b.model_error,
        None,
    )
    .into_iter()
    .map(|(path, what)| {
        let path = path.replacen("filter.", "filter.bandwidth.", 1);
        FieldViolation::new(join_path("bandwidths", &path), what)
    })
    .collect()
}

/// The rules on a configuration whose bandwidths are enabled: on the
/// request, then on the effective gains (explicit ones included), named
/// by the gains' own paths. Checked by `validate`.
pub(crate) fn check_indi(cfg: &IndiConfig) -> Vec<FieldViolation> {
    let mut v = requested(cfg);
    if v.is_empty() {
        v = rule_violations(
            &cfg.attitude_gain,
            &cfg.rate_gain,
            &cfg.filter.bandwidth,
            cfg.bandwidths.model_error,
            Some(cfg.control_period),
        )
        .into_iter()
        .map(|(path, what)| {
            let path =
                path.replacen("rate.", "rate_gain.", 1)
                    .replacen("filter.", "filter.bandwidth.", 1);
            FieldViolation::new(path, what)
        })
        .collect();
    }
    v
}

/// Sets the attitude and rate gains and the filter from the bandwidths
/// (nothing when they are off): each axis at the requested speeds, or
/// slower by the one factor its filter needs to meet the per-step rule at
/// the configuration's control period.
pub fn derive_indi(cfg: &mut IndiConfig) -> Result<()> {
    if !cfg.bandwidths.enabled {
        return Ok(());
    }
    let v = requested(cfg);
    if !v.is_empty() {
        return Err(Error::InvalidArgument(v));
    }
    if !(cfg.control_period.is_finite() && cfg.control_period > 0.0) {
        return Err(Error::invalid(
            "control_period",
            format!("must be > 0, got {}", number(cfg.control_period)),
        ));
    }
    let b = cfg.bandwidths;
    let limit = MAX_STEP_GAIN / (b.model_error.sqrt() * cfg.control_period);
    let speed = b.filter.bandwidth.vector().map(|w| (limit / w).min(1.0));
    cfg.attitude_gain = Axes::from(b.attitude.vector().component_mul(&speed));
    cfg.rate_gain = Axes::from(b.rate.vector().component_mul(&speed));
    cfg.filter.bandwidth = Axes::from(b.filter.bandwidth.vector().component_mul(&speed));
    cfg.filter.damping = b.filter.damping;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::presets::indi_default;

    #[test]
    fn a_slow_control_rate_slows_every_loop_of_an_axis_by_one_factor() {
        let mut cfg = indi_default();
        cfg.control_period = 0.05;
        derive_indi(&mut cfg).unwrap();
        let b = cfg.bandwidths;
        let speed = cfg.filter.bandwidth.roll / b.filter.bandwidth.roll;
        assert!(speed < 1.0);
        assert!((cfg.rate_gain.roll / b.rate.roll - speed).abs() < 1e-12);
        assert!((cfg.attitude_gain.roll / b.attitude.roll - speed).abs() < 1e-12);
        let step = b.model_error.sqrt() * cfg.filter.bandwidth.roll * 0.05;
        assert!((step - MAX_STEP_GAIN).abs() < 1e-9, "{step}");
        assert!(check_indi(&cfg).is_empty());
    }

    #[test]
    fn a_filter_too_slow_for_the_rate_loop_is_refused_by_its_path() {
        let mut cfg = indi_default();
        cfg.bandwidths.filter.bandwidth.pitch = 30.0;
        let Err(Error::InvalidArgument(v)) = derive_indi(&mut cfg) else {
            panic!("accepted a filter slower than the rate loop needs");
        };
        assert_eq!(v[0].field, "bandwidths.filter.bandwidth.pitch", "{v:?}");
    }
}
