//! Validation of configurations and step inputs. Every violation is
//! reported with its field path relative to the configuration
//! (`tracking.ke1.roll`) or the step input (`attitude.pitch`). Nothing
//! allocates unless a violation is found, so input checks are cheap per step.

use nalgebra::Vector3;

use crate::composite::MAX_GRID;
use crate::config::*;
use crate::error::{FieldViolation, Result, join_path as join, number};
use crate::kind::ControllerKind;
use crate::step::StepInput;

// The generic checks live in `Violations`; the controllers' own extend it here.
use crate::violations::Violations as Checker;

impl Checker {
    fn effectiveness(&mut self, prefix: &str, m: &EffectivenessMatrix) {
        let mut all_finite = true;
        for (row, r) in [("p", &m.p), ("q", &m.q), ("r", &m.r)] {
            for (col, v) in [
                ("aileron", r.aileron),
                ("elevator", r.elevator),
                ("rudder", r.rudder),
            ] {
                all_finite &= self.finite(&join(prefix, &format!("{row}.{col}")), v);
            }
        }
        if !all_finite {
            return;
        }
        for (path, v) in [
            ("p.aileron", m.p.aileron),
            ("q.elevator", m.q.elevator),
            ("r.rudder", m.r.rudder),
        ] {
            if v == 0.0 {
                self.fail(join(prefix, path), "diagonal entry must be non-zero");
            }
        }
        let g = m.matrix();
        let scale: f64 = (0..3).map(|i| g.row(i).norm()).product();
        if scale > 0.0 && g.determinant().abs() <= 1e-6 * scale {
            self.fail(
                prefix,
                "matrix must be invertible (its determinant is zero relative to its rows)",
            );
        }
    }
}

/// Every violation of a composite configuration's own fields, without the
/// rules on derived gains: what the gain derivation checks before it runs
/// (it has no meaning, and no bound on its work, for a surface without
/// travel, a period that is not one or a model that is not finite), so that
/// a refusal still names every mistake at once.
pub(crate) fn composite_fields(cfg: &CompositeConfig) -> Vec<FieldViolation> {
    let mut c = Checker::default();
    composite_own(&mut c, cfg);
    c.into_vec()
}

fn composite(c: &mut Checker, cfg: &CompositeConfig) {
    composite_own(c, cfg);
    if cfg.bandwidths.enabled && c.is_empty() {
        c.extend(crate::tuning::check_composite(cfg));
    }
}

fn composite_own(c: &mut Checker, cfg: &CompositeConfig) {
    c.surfaces("surfaces", &cfg.surfaces);
    for (name, r) in [
        ("roll", &cfg.sensor_range.roll),
        ("pitch", &cfg.sensor_range.pitch),
        ("yaw", &cfg.sensor_range.yaw),
    ] {
        if let Some(r) = r {
            c.range(&join("sensor_range", name), r);
        }
    }
    c.positive("max_dt", cfg.max_dt);
    c.positive("control_period", cfg.control_period);
    c.axes("kinematics.b1", &cfg.kinematics.b1, Checker::positive);
    let o = &cfg.observer;
    c.axes("observer.a1", &o.a1, Checker::non_negative);
    c.axes("observer.a2", &o.a2, Checker::non_negative);
    c.axes("observer.c1", &o.c1, Checker::positive);
    c.axes("observer.c2", &o.c2, Checker::non_negative);
    c.axes("observer.gyro_gain", &o.gyro_gain, Checker::non_negative);
    c.axes("observer.c1_no_gyro", &o.c1_no_gyro, Checker::positive);
    c.axes("observer.c2_no_gyro", &o.c2_no_gyro, Checker::non_negative);
    let r = &cfg.rbf;
    for (name, n) in [
        ("rbf.attitude_centres", r.attitude_centres),
        ("rbf.rate_centres", r.rate_centres),
    ] {
        if n == 0 || n as usize > MAX_GRID {
            c.fail(name, format!("must be in 1..={MAX_GRID}, got {n}"));
        }
    }
    c.positive("rbf.attitude_span", r.attitude_span);
    c.positive("rbf.rate_span", r.rate_span);
    c.positive("rbf.width", r.width);
    c.non_negative("rbf.gamma1", r.gamma1);
    c.non_negative("rbf.gamma2", r.gamma2);
    c.non_negative("rbf.sigma1", r.sigma1);
    c.non_negative("rbf.sigma2", r.sigma2);
    c.non_negative("rbf.weight_limit", r.weight_limit);
    c.axes("fault.iota", &cfg.fault.iota, Checker::positive);
    c.axes("fault.eta", &cfg.fault.eta, Checker::non_negative);
    c.axes("fault.epsilon", &cfg.fault.epsilon, Checker::positive);
    c.axes("fault.rate", &cfg.fault.rate, Checker::positive);
    c.non_negative("fault.reference_window", cfg.fault.reference_window);
    if cfg.fault.estimate_gyro_bias && cfg.fault.reference_window <= 0.0 {
        c.fail(
            "fault.estimate_gyro_bias",
            "needs a healthy period to fit the bias over: fault.reference_window > 0",
        );
    }
    c.axes("disturbance.k1", &cfg.disturbance.k1, Checker::positive);
    c.axes("disturbance.k2", &cfg.disturbance.k2, Checker::positive);
    c.axes(
        "disturbance.k2_no_gyro",
        &cfg.disturbance.k2_no_gyro,
        Checker::positive,
    );
    c.axes("auxiliary.tau1", &cfg.auxiliary.tau1, Checker::positive);
    c.axes("auxiliary.tau2", &cfg.auxiliary.tau2, Checker::positive);
    c.positive("auxiliary.zeta1_limit", cfg.auxiliary.zeta1_limit);
    c.positive("auxiliary.zeta2_limit", cfg.auxiliary.zeta2_limit);
    c.axes("tracking.ke1", &cfg.tracking.ke1, Checker::positive);
    c.axes("tracking.ke2", &cfg.tracking.ke2, Checker::positive);
    c.axes(
        "tracking.cross_coupling",
        &cfg.tracking.cross_coupling,
        Checker::positive,
    );
    c.positive(
        "tracking.filter_time_constant",
        cfg.tracking.filter_time_constant,
    );
    c.positive(
        "tracking.reference_filter_bandwidth",
        cfg.tracking.reference_filter_bandwidth,
    );
    c.axes(
        "tracking.output_bandwidth",
        &cfg.tracking.output_bandwidth,
        Checker::non_negative,
    );
    c.axes(
        "tracking.no_gyro_speed",
        &cfg.tracking.no_gyro_speed,
        |c, path, v| {
            if !(v.is_finite() && v > 0.0 && v <= 1.0) {
                c.fail(path, format!("must be in (0, 1], got {}", number(v)));
            }
        },
    );
    c.axes(
        "tracking.airspeed_exponent",
        &cfg.tracking.airspeed_exponent,
        |c, path, v| c.between(path, v, 0.0, 1.0),
    );
    c.axes(
        "tracking.output_bandwidth_no_gyro",
        &cfg.tracking.output_bandwidth_no_gyro,
        Checker::non_negative,
    );
    let e = &cfg.effectiveness;
    c.effectiveness("effectiveness.nominal", &e.nominal);
    c.positive("effectiveness.trim_airspeed", e.trim_airspeed);
    c.non_negative("effectiveness.gamma", e.gamma);
    c.positive("effectiveness.radius", e.radius);
    c.positive("effectiveness.forgetting_time", e.forgetting_time);
    c.positive("effectiveness.regression_bandwidth", e.regression_bandwidth);
    c.positive("effectiveness.excitation", e.excitation);
    c.non_negative("effectiveness.dead_zone", e.dead_zone);
    if c.finite("effectiveness.min_singular", e.min_singular)
        && !(e.min_singular > 0.0 && e.min_singular <= 1.0)
    {
        c.fail(
            "effectiveness.min_singular",
            format!(
                "must be in (0, 1] so the nominal is admissible, got {}",
                number(e.min_singular)
            ),
        );
    }
    c.positive("effectiveness.min_scale", e.min_scale);
    if c.finite("effectiveness.max_scale", e.max_scale) && e.min_scale.is_finite() {
        if e.min_scale > 1.0 {
            c.fail(
                "effectiveness.min_scale",
                format!(
                    "must be <= 1 so the nominal matrix is admissible, got {}",
                    number(e.min_scale)
                ),
            );
        }
        if e.max_scale < 1.0 || e.max_scale <= e.min_scale {
            c.fail(
                "effectiveness.max_scale",
                format!(
                    "must be >= 1 and exceed min_scale, got {}",
                    number(e.max_scale)
                ),
            );
        }
    }
}

fn backstepping(c: &mut Checker, cfg: &BacksteppingConfig) {
    c.surfaces("surfaces", &cfg.surfaces);
    c.positive("max_dt", cfg.max_dt);
    c.positive("control_period", cfg.control_period);
    c.axes("ke1", &cfg.ke1, Checker::positive);
    c.axes("ke2", &cfg.ke2, Checker::positive);
    c.effectiveness("effectiveness", &cfg.effectiveness);
    c.positive("trim_airspeed", cfg.trim_airspeed);
    c.positive(
        "derivative_filter_bandwidth",
        cfg.derivative_filter_bandwidth,
    );
}

fn cascade(c: &mut Checker, cfg: &CascadeConfig) {
    c.surfaces("surfaces", &cfg.surfaces);
    c.positive("max_dt", cfg.max_dt);
    c.positive("control_period", cfg.control_period);
    c.positive("roll_time_constant", cfg.roll_time_constant);
    c.positive("pitch_time_constant", cfg.pitch_time_constant);
    c.axes("max_rates", &cfg.max_rates, Checker::positive);
    for (name, a) in [
        ("roll", &cfg.roll),
        ("pitch", &cfg.pitch),
        ("yaw", &cfg.yaw),
    ] {
        c.non_negative(&join(name, "p"), a.p);
        c.non_negative(&join(name, "i"), a.i);
        c.non_negative(&join(name, "imax"), a.imax);
        c.non_negative(&join(name, "ff"), a.ff);
    }
    c.positive("trim_airspeed", cfg.trim_airspeed);
    c.positive(
        "derivative_filter_bandwidth",
        cfg.derivative_filter_bandwidth,
    );
    c.axes("control_signs", &cfg.control_signs, |c, path, v| {
        if v != 1.0 && v != -1.0 {
            c.fail(path, format!("must be 1 or -1, got {}", number(v)));
        }
    });
    c.non_negative("heading_time_constant", cfg.heading_time_constant);
    if !(cfg.max_bank > 0.0 && cfg.max_bank < std::f64::consts::FRAC_PI_2) {
        c.fail(
            "max_bank",
            format!("must be in (0, pi/2) rad, got {}", number(cfg.max_bank)),
        );
    }
    // The trim airspeed lies inside its own band.
    if !(cfg.min_airspeed_ratio > 0.0 && cfg.min_airspeed_ratio <= 1.0) {
        c.fail(
            "min_airspeed_ratio",
            format!("must be in (0, 1], got {}", number(cfg.min_airspeed_ratio)),
        );
    }
    if !(cfg.max_airspeed_ratio >= 1.0 && cfg.max_airspeed_ratio.is_finite()) {
        c.fail(
            "max_airspeed_ratio",
            format!(
                "must be finite and at least 1, got {}",
                number(cfg.max_airspeed_ratio)
            ),
        );
    }
}

fn indi(c: &mut Checker, cfg: &IndiConfig) {
    c.surfaces("surfaces", &cfg.surfaces);
    c.positive("max_dt", cfg.max_dt);
    c.positive("control_period", cfg.control_period);
    if !cfg.gyro {
        c.fail("gyro", GYRO_REQUIRED);
    }
    c.axes("attitude_gain", &cfg.attitude_gain, Checker::positive);
    c.axes("rate_gain", &cfg.rate_gain, Checker::positive);
    c.axes("filter.bandwidth", &cfg.filter.bandwidth, Checker::positive);
    c.positive("filter.damping", cfg.filter.damping);
    c.effectiveness("effectiveness", &cfg.effectiveness);
    c.positive("trim_airspeed", cfg.trim_airspeed);
    c.positive("reference_filter_bandwidth", cfg.reference_filter_bandwidth);
    if cfg.bandwidths.enabled && c.is_empty() {
        c.extend(crate::tuning::check_indi(cfg));
    }
}

impl ControllerConfig {
    /// Every violation, with paths relative to the configuration of its kind.
    pub fn validate(&self) -> Vec<FieldViolation> {
        let mut c = Checker::default();
        match self {
            ControllerConfig::Composite(cfg) => composite(&mut c, cfg),
            ControllerConfig::Backstepping(cfg) => backstepping(&mut c, cfg),
            ControllerConfig::Cascade(cfg) => cascade(&mut c, cfg),
            ControllerConfig::Indi(cfg) => indi(&mut c, cfg),
        }
        c.into_vec()
    }

    pub fn kind(&self) -> ControllerKind {
        match self {
            ControllerConfig::Composite(_) => ControllerKind::Composite,
            ControllerConfig::Backstepping(_) => ControllerKind::Backstepping,
            ControllerConfig::Cascade(_) => ControllerKind::Cascade,
            ControllerConfig::Indi(_) => ControllerKind::Indi,
        }
    }

    /// The largest accepted time step of this configuration.
    pub fn max_dt(&self) -> f64 {
        match self {
            ControllerConfig::Composite(cfg) => cfg.max_dt,
            ControllerConfig::Backstepping(cfg) => cfg.max_dt,
            ControllerConfig::Cascade(cfg) => cfg.max_dt,
            ControllerConfig::Indi(cfg) => cfg.max_dt,
        }
    }

    /// The deflection limits every command of this configuration keeps to.
    pub fn surfaces(&self) -> &SurfaceLimits {
        match self {
            ControllerConfig::Composite(cfg) => &cfg.surfaces,
            ControllerConfig::Backstepping(cfg) => &cfg.surfaces,
            ControllerConfig::Cascade(cfg) => &cfg.surfaces,
            ControllerConfig::Indi(cfg) => &cfg.surfaces,
        }
    }
}

fn vector(c: &mut Checker, prefix: &str, names: [&str; 3], v: &Vector3<f64>) {
    for i in 0..3 {
        if !v[i].is_finite() {
            c.fail(
                join(prefix, names[i]),
                format!("must be finite, got {}", number(v[i])),
            );
        }
    }
}

/// Why INDI refuses to run without a gyro, at creation and at every step.
const GYRO_REQUIRED: &str = "required: INDI takes its angular acceleration from the gyro's \
     rates; use another controller kind for a vehicle without a rate gyro";

const ANGLES: [&str; 3] = ["roll", "pitch", "yaw"];
const RATES: [&str; 3] = ["p", "q", "r"];

/// The time step's rule: finite, positive and, where the session is known,
/// at most its largest accepted step.
pub fn dt_violation(dt: f64, max_dt: Option<f64>) -> Option<FieldViolation> {
    let ok = dt.is_finite() && dt > 0.0 && max_dt.is_none_or(|max| dt <= max);
    (!ok).then(|| {
        let range = match max_dt {
            Some(max) => format!("in (0, {max}] s"),
            None => "finite and > 0 s".to_owned(),
        };
        FieldViolation::new("dt", format!("must be {range}, got {}", number(dt)))
    })
}

/// Checks a step input against the largest accepted time step and, for a
/// kind that needs one, the presence of gyro rates.
pub fn validate_input(input: &StepInput, max_dt: f64, requires_gyro: bool) -> Result<()> {
    let mut c = Checker::default();
    c.extend(dt_violation(input.dt, Some(max_dt)));
    vector(&mut c, "attitude", ANGLES, &input.attitude);
    match &input.gyro {
        Some(g) => vector(&mut c, "gyro", RATES, g),
        None if requires_gyro => c.fail("gyro", GYRO_REQUIRED),
        None => {}
    }
    if let Some(v) = input.airspeed
        && (!v.is_finite() || v <= 0.0)
    {
        c.fail(
            "airspeed",
            format!("must be finite and > 0 m/s, got {}", number(v)),
        );
    }
    vector(&mut c, "reference", ANGLES, &input.reference);
    if let Some(r) = &input.reference_rates {
        vector(&mut c, "reference_rates", ANGLES, r);
    }
    c.into_result()
}
