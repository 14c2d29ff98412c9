//! Configuration of the four controllers: every gain and limit, with serde
//! defaults and a `validate()` that reports every violation by field path.
//!
//! These types are the contract between the control core, the simulator and
//! the gRPC adapter (which mirrors them in `proto/skyhold/v1/config.proto`).
//! Field names are stable: add fields, never rename them.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::tuning::MIN_AIRSPEED_SCALE;

pub use crate::indi_config::{IndiBandwidths, IndiConfig};

/// One value per attitude axis (roll, pitch, yaw), used for diagonal gains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Axes {
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
}

impl Axes {
    pub const fn new(roll: f64, pitch: f64, yaw: f64) -> Self {
        Self { roll, pitch, yaw }
    }

    /// The same value on every axis.
    pub const fn splat(v: f64) -> Self {
        Self::new(v, v, v)
    }

    /// (roll, pitch, yaw) as a vector, for the per-axis arithmetic of the step.
    pub fn vector(&self) -> Vector3<f64> {
        Vector3::new(self.roll, self.pitch, self.yaw)
    }
}

impl From<Vector3<f64>> for Axes {
    fn from(v: Vector3<f64>) -> Self {
        Self::new(v.x, v.y, v.z)
    }
}

impl From<[f64; 3]> for Axes {
    fn from(v: [f64; 3]) -> Self {
        Self::new(v[0], v[1], v[2])
    }
}

/// A closed interval `[min, max]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Range {
    pub min: f64,
    pub max: f64,
}

/// Deflection limits of the three surfaces, in rad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceLimits {
    pub aileron: Range,
    pub elevator: Range,
    pub rudder: Range,
}

/// Range of the attitude sensor per channel, in rad; `None` means the channel
/// never clips (a heading source usually wraps instead of clipping).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorRange {
    pub roll: Option<Range>,
    pub pitch: Option<Range>,
    pub yaw: Option<Range>,
}

/// One row of the control-effectiveness matrix: the angular acceleration of
/// one body axis per rad of each surface, in rad/s^2 per rad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SurfaceRow {
    pub aileron: f64,
    pub elevator: f64,
    pub rudder: f64,
}

/// Control effectiveness G, rows p, q, r (body angular accelerations),
/// columns aileron, elevator, rudder.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EffectivenessMatrix {
    pub p: SurfaceRow,
    pub q: SurfaceRow,
    pub r: SurfaceRow,
}

impl EffectivenessMatrix {
    /// As a matrix: rows p, q, r; columns aileron, elevator, rudder.
    pub fn matrix(&self) -> Matrix3<f64> {
        let row = |r: &SurfaceRow| [r.aileron, r.elevator, r.rudder];
        let [p, q, r] = [row(&self.p), row(&self.q), row(&self.r)];
        Matrix3::new(p[0], p[1], p[2], q[0], q[1], q[2], r[0], r[1], r[2])
    }
}

impl From<&Matrix3<f64>> for EffectivenessMatrix {
    fn from(g: &Matrix3<f64>) -> Self {
        let row = |i: usize| SurfaceRow {
            aileron: g[(i, 0)],
            elevator: g[(i, 1)],
            rudder: g[(i, 2)],
        };
        Self {
            p: row(0),
            q: row(1),
            r: row(2),
        }
    }
}

/// The configuration a session is created with.
#[allow(clippy::large_enum_variant)] // stored inline in a session, by design
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ControllerConfig {
    Composite(CompositeConfig),
    Backstepping(BacksteppingConfig),
    Cascade(CascadeConfig),
    Indi(IndiConfig),
}

/// How the attitude kinematics `x1' = g1 x2` are modelled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KinematicsMode {
    /// `g1 = R(phi, theta)`, the exact Euler kinematic matrix (default).
    Euler,
    /// `g1 = diag(b1)`, the paper's normalised model (`B1 = 2 I`).
    Constant,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KinematicsConfig {
    pub mode: KinematicsMode,
    /// Used only in `constant` mode.
    pub b1: Axes,
}

/// RBFNN state observer (Luenberger form with RBF model terms).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StateObserverConfig {
    /// Output weights of the NN terms (paper: A1).
    pub a1: Axes,
    pub a2: Axes,
    /// Injection gains of the attitude error into x1_hat and x2_hat.
    pub c1: Axes,
    pub c2: Axes,
    /// Injection gain of the rate-gyro error into x2_hat (used when a gyro is given).
    pub gyro_gain: Axes,
    /// c1 and c2 on steps without gyro rates. The observer is then the only
    /// rate source, so it must be much faster than with a gyro: the error
    /// poles are the roots of `s^2 + c1 s + c2` (the defaults place them at
    /// 15 rad/s with damping 0.7).
    #[serde(default = "default_c1_no_gyro")]
    pub c1_no_gyro: Axes,
    #[serde(default = "default_c2_no_gyro")]
    pub c2_no_gyro: Axes,
}

// Fields added after the first release default, when a stored configuration
// lacks them, to the shipped preset's values.
fn default_c1_no_gyro() -> Axes {
    crate::presets::composite_default().observer.c1_no_gyro
}

fn default_c2_no_gyro() -> Axes {
    crate::presets::composite_default().observer.c2_no_gyro
}

/// Per-axis RBF networks on `Z = (x1_hat_i, x2_hat_i)`,
/// `phi_j = exp(-|Z - c_j|^2 / b^2)` on a regular grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RbfConfig {
    /// Grid points along the attitude dimension (1..=MAX_GRID).
    pub attitude_centres: u32,
    /// Grid points along the rate dimension (1..=MAX_GRID).
    pub rate_centres: u32,
    /// Centres span [-attitude_span, attitude_span] rad.
    pub attitude_span: f64,
    /// Centres span [-rate_span, rate_span] rad/s.
    pub rate_span: f64,
    /// Width b of every basis function (in the normalised grid units).
    pub width: f64,
    /// Adaptation rates Gamma of the two layers.
    pub gamma1: f64,
    pub gamma2: f64,
    /// sigma-modification leakage.
    pub sigma1: f64,
    pub sigma2: f64,
    /// Projection bound on every weight magnitude.
    pub weight_limit: f64,
}

/// Sensor-fault observer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FaultObserverConfig {
    /// Leakage iota (paper: 1).
    pub iota: Axes,
    /// Robust-term gain eta and width epsilon of `eta tanh(x / epsilon)`.
    pub eta: Axes,
    pub epsilon: Axes,
    /// Rate at which the fault estimate follows the gyro-referenced residual, 1/s.
    pub rate: Axes,
    /// Healthy period, s: for this long after the gyro reference starts, the
    /// measurement is assumed fault-free and averaged into the reference
    /// (instead of taking its first noisy sample); the fault estimate is
    /// held meanwhile. 0 starts from a single sample.
    #[serde(default = "default_reference_window")]
    pub reference_window: f64,
    /// Fit the rate gyro's constant bias over the first healthy period and,
    /// when it stands out of the stated sensor noise, take it off every gyro
    /// sample after it (`fault_observer.rs`): without it a gyro bias reads
    /// as a sensor drift that grows without bound. Needs `reference_window >
    /// 0`. On in the presets; off in configurations stored before it.
    #[serde(default)]
    pub estimate_gyro_bias: bool,
}

fn default_reference_window() -> f64 {
    crate::presets::composite_default().fault.reference_window
}

/// Chen-type nonlinear disturbance observers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DisturbanceObserverConfig {
    /// Kinematic channel (d1) on/off: it feeds measurement noise through
    /// the command derivative, so a physical plant is often better without it.
    pub kinematic_enabled: bool,
    pub k1: Axes,
    pub k2: Axes,
    /// K2 on steps without gyro rates, where the observer is the only rate
    /// source (its loop is stable only for K2 well below the observer's C1).
    #[serde(default = "default_k2_no_gyro")]
    pub k2_no_gyro: Axes,
}

fn default_k2_no_gyro() -> Axes {
    // What configurations stored before this field flew: K2 capped at C1 / 2.
    Axes::splat(10.5)
}

/// Auxiliary anti-windup system.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AuxiliaryConfig {
    pub tau1: Axes,
    pub tau2: Axes,
    /// Caps on |zeta1| (rad) and |zeta2| (rad/s) when the feasibility
    /// assumption of the saturation is violated.
    pub zeta1_limit: f64,
    pub zeta2_limit: f64,
}

/// Command-filtered backstepping.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackingConfig {
    pub ke1: Axes,
    pub ke2: Axes,
    /// Gain kappa on the cross term `g1^T e1` of the command (the paper's: 1).
    #[serde(default = "unit_axes")]
    pub cross_coupling: Axes,
    /// Time constant theta_a of the first-order virtual-control filter, s.
    pub filter_time_constant: f64,
    /// Bandwidth of the filter that differentiates the reference when its
    /// rates are not given, rad/s.
    pub reference_filter_bandwidth: f64,
    /// Whether the command cancels the observer's injections (`C1 ytil`,
    /// `C2 ytil`, `L (w - x2_hat)`), the paper's certainty-equivalence form.
    /// They carry the sensor noise to the surfaces at the observer's gains
    /// and make the observer's error poles scale with the G error, so the
    /// `default` preset leaves them out (docs/controller.md).
    #[serde(default = "yes")]
    pub cancel_injections: bool,
    /// Bandwidth of the critically damped output filter on each surface's
    /// command, rad/s (0: none); the auxiliary system carries the
    /// difference between the law's command and the filtered, saturated one.
    #[serde(default)]
    pub output_bandwidth: Axes,
    /// The same on steps without gyro rates.
    #[serde(default)]
    pub output_bandwidth_no_gyro: Axes,
    /// On steps without gyro rates, Ke1, Ke2, tau1 and tau2 of each axis are
    /// multiplied by this (in (0, 1]): the loops slow down to what the
    /// attitude-only observer can carry.
    #[serde(default = "unit_axes")]
    pub no_gyro_speed: Axes,
    /// On steps with gyro rates below the trim airspeed, every loop of each
    /// axis is slowed by `s^k` (k this, in [0, 1]; `s = (V / V_trim)^2`,
    /// the authority's share, at least `MIN_AIRSPEED_SCALE`): the same
    /// sensor noise reaches the surfaces `1 / s` times larger as the
    /// authority falls, and the derived `k` keeps it within the budget it
    /// has at trim. 0 keeps the gains at every airspeed.
    #[serde(default)]
    pub airspeed_exponent: Axes,
}

fn unit_axes() -> Axes {
    Axes::splat(1.0)
}

fn yes() -> bool {
    true
}

/// What the yaw channel tracks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum YawMode {
    /// The given yaw reference, as any other angle.
    #[default]
    Track,
    /// The given yaw reference plus the turn of the commanded bank,
    /// `psi_d' = g tan(phi_d) / V` integrated since the session started: a
    /// coordinated turn, whose nose follows its path (zero sideslip), so a
    /// vehicle with little yaw authority is not asked to hold a sideslip.
    Coordinated,
}

impl YawMode {
    pub const ALL: [YawMode; 2] = [YawMode::Track, YawMode::Coordinated];

    /// The mode's name, as the CLI and the serialised configuration spell it.
    pub fn name(self) -> &'static str {
        match self {
            YawMode::Track => "track",
            YawMode::Coordinated => "coordinated",
        }
    }
}

impl std::fmt::Display for YawMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for YawMode {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                let known: Vec<&str> = Self::ALL.iter().map(|m| m.name()).collect();
                format!("unknown yaw mode {s:?} (known: {})", known.join(", "))
            })
    }
}

impl Default for Axes {
    fn default() -> Self {
        Self::splat(0.0)
    }
}

/// Control-effectiveness estimate: its nominal, the set it is kept in and
/// the excitation-gated least-squares law that learns it (see
/// `composite/effectiveness.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EffectivenessConfig {
    /// Nominal G at `trim_airspeed`; scaled by (V / V_trim)^2 when airspeed is given.
    pub nominal: EffectivenessMatrix,
    pub trim_airspeed: f64,
    pub adaptation_enabled: bool,
    /// Initial covariance of the least-squares estimate, relative: the
    /// nominal weighs as much as `1 / gamma` s of regressors at the
    /// excitation level (10: a tenth of a second).
    pub gamma: f64,
    /// Projection: each diagonal entry keeps its nominal's sign and stays
    /// within [min_scale, max_scale] times its nominal magnitude.
    pub min_scale: f64,
    pub max_scale: f64,
    /// Projection: every row of `D^-1 (G_hat - N)` has a length of at most
    /// `radius`, `D = diag(|N_ii|)`: a ball per axis around the nominal in
    /// units of that axis's own authority (admits off-diagonal terms the
    /// nominal lacks).
    #[serde(default = "default_radius")]
    pub radius: f64,
    /// Projection: the smallest singular value of `D^-1 G_hat` stays at or
    /// above this, so G_hat^-1 always exists.
    #[serde(default = "default_min_singular")]
    pub min_singular: f64,
    /// Forgetting time of the least squares, s: data older than this
    /// weighs e^-1 (applied only on excited steps).
    #[serde(default = "default_forgetting")]
    pub forgetting_time: f64,
    /// Bandwidth of the filters the regression runs on, rad/s.
    #[serde(default = "default_regression_bandwidth")]
    pub regression_bandwidth: f64,
    /// Excitation threshold, rad/s^2: a step updates the estimate only while
    /// the reference's angular acceleration exceeds it (a commanded
    /// manoeuvre, which moves the surfaces independently of the disturbance).
    #[serde(default = "default_excitation")]
    pub excitation: f64,
    /// Dead zone on the prediction error, rad/s^3: errors below it are noise.
    #[serde(default = "default_dead_zone")]
    pub dead_zone: f64,
}

fn default_radius() -> f64 {
    crate::presets::composite_default().effectiveness.radius
}

fn default_min_singular() -> f64 {
    crate::presets::composite_default()
        .effectiveness
        .min_singular
}

fn default_forgetting() -> f64 {
    crate::presets::composite_default()
        .effectiveness
        .forgetting_time
}

fn default_regression_bandwidth() -> f64 {
    crate::presets::composite_default()
        .effectiveness
        .regression_bandwidth
}

fn default_excitation() -> f64 {
    crate::presets::composite_default().effectiveness.excitation
}

fn default_dead_zone() -> f64 {
    crate::presets::composite_default().effectiveness.dead_zone
}

/// The paper's composite controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CompositeConfig {
    pub surfaces: SurfaceLimits,
    pub sensor_range: SensorRange,
    /// Largest accepted time step, s.
    pub max_dt: f64,
    /// Nominal control period, s: the step the gains are derived and
    /// checked for (a step may still be anything up to `max_dt`).
    #[serde(default = "default_control_period")]
    pub control_period: f64,
    #[serde(default)]
    pub yaw_mode: YawMode,
    /// The loop bandwidths the gains below derive from (`enabled`), or
    /// off: the gains are used as given (the `paper` preset).
    #[serde(default = "crate::tuning::CompositeBandwidths::off")]
    pub bandwidths: crate::tuning::CompositeBandwidths,
    pub kinematics: KinematicsConfig,
    pub observer: StateObserverConfig,
    pub rbf: RbfConfig,
    pub fault: FaultObserverConfig,
    pub disturbance: DisturbanceObserverConfig,
    pub auxiliary: AuxiliaryConfig,
    pub tracking: TrackingConfig,
    pub effectiveness: EffectivenessConfig,
}

fn default_control_period() -> f64 {
    0.01
}

impl CompositeConfig {
    /// The gains in effect on a step with (`gyro`) or without gyro rates,
    /// at the airspeed scale `(V / V_trim)^2` (1 when unknown). Without gyro
    /// rates the observer is the only rate source: its own injection gains,
    /// disturbance-observer gain and output filter, and the attitude, rate
    /// and auxiliary loops slowed by `tracking.no_gyro_speed`. With them,
    /// below the trim airspeed, each axis is slowed by
    /// `tracking.airspeed_exponent`.
    pub fn effective(&self, gyro: bool, airspeed_scale: f64) -> Self {
        let mut c = *self;
        if gyro {
            let k = self.tracking.airspeed_exponent.vector();
            if airspeed_scale >= 1.0 || k == Vector3::zeros() {
                return c;
            }
            let s = airspeed_scale.max(MIN_AIRSPEED_SCALE);
            let f = k.map(|k| s.powf(k));
            // A uniform slowing of every loop of the axis: its poles scale
            // by f and the damping the derivation checked is kept.
            c.slow_loops(&f);
            c.observer.c1 = scaled(self.observer.c1, &f);
            c.observer.c2 = scaled(self.observer.c2, &f.map(|f| f * f));
            c.observer.gyro_gain = scaled(self.observer.gyro_gain, &f);
            c.disturbance.k2 = scaled(self.disturbance.k2, &f);
            c.tracking.output_bandwidth = scaled(self.tracking.output_bandwidth, &f);
            // One virtual-control filter for all axes: slowed by the least
            // slowed axis, so it is never slower than any axis's own.
            c.tracking.filter_time_constant = self.tracking.filter_time_constant / f.max();
            return c;
        }
        c.observer.c1 = self.observer.c1_no_gyro;
        c.observer.c2 = self.observer.c2_no_gyro;
        c.disturbance.k2 = self.disturbance.k2_no_gyro;
        c.tracking.output_bandwidth = self.tracking.output_bandwidth_no_gyro;
        c.slow_loops(&self.tracking.no_gyro_speed.vector());
        c
    }

    /// Ke1, Ke2, tau1 and tau2 of each axis times `f`, the cross term (which
    /// goes with Ke1^2) times `f^2`.
    fn slow_loops(&mut self, f: &Vector3<f64>) {
        self.tracking.ke1 = scaled(self.tracking.ke1, f);
        self.tracking.ke2 = scaled(self.tracking.ke2, f);
        self.tracking.cross_coupling = scaled(self.tracking.cross_coupling, &f.map(|f| f * f));
        self.auxiliary.tau1 = scaled(self.auxiliary.tau1, f);
        self.auxiliary.tau2 = scaled(self.auxiliary.tau2, f);
    }
}

/// Each axis of `a` times its factor in `f`.
fn scaled(a: Axes, f: &Vector3<f64>) -> Axes {
    Axes::from(a.vector().component_mul(f))
}

/// Standard backstepping on the raw measurements (the paper's comparison).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BacksteppingConfig {
    pub surfaces: SurfaceLimits,
    pub max_dt: f64,
    /// Nominal control period, s.
    #[serde(default = "default_control_period")]
    pub control_period: f64,
    #[serde(default)]
    pub yaw_mode: YawMode,
    pub ke1: Axes,
    pub ke2: Axes,
    /// Nominal G (not adapted).
    pub effectiveness: EffectivenessMatrix,
    pub trim_airspeed: f64,
    /// Bandwidth of the filter that differentiates the attitude when no gyro
    /// is given, and the reference when its rates are not given, rad/s.
    pub derivative_filter_bandwidth: f64,
}

/// One axis of the PX4-like rate loop, normalised surface units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RateLoopAxis {
    pub p: f64,
    pub i: f64,
    pub imax: f64,
    pub ff: f64,
}

/// PX4-like attitude P + rate PI/FF cascade (fw_att_control / fw_rate_control).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CascadeConfig {
    pub surfaces: SurfaceLimits,
    pub max_dt: f64,
    /// Nominal control period, s.
    #[serde(default = "default_control_period")]
    pub control_period: f64,
    /// What the heading loop (`heading_time_constant > 0`) tracks; the turn
    /// coordination itself always follows the measured bank.
    #[serde(default)]
    pub yaw_mode: YawMode,
    /// FW_R_TC, FW_P_TC, s.
    pub roll_time_constant: f64,
    pub pitch_time_constant: f64,
    /// Body-rate set-point clamps, rad/s.
    pub max_rates: Axes,
    pub roll: RateLoopAxis,
    pub pitch: RateLoopAxis,
    pub yaw: RateLoopAxis,
    pub trim_airspeed: f64,
    /// Bandwidth of the filter that differentiates the attitude when no gyro is given, rad/s.
    pub derivative_filter_bandwidth: f64,
    /// Sign (+1 or -1) of the angular acceleration of each body axis per
    /// positive deflection of its surface (aileron -> p, elevator -> q,
    /// rudder -> r); maps PX4's torque convention onto the airframe's surfaces.
    #[serde(default = "unit_signs")]
    pub control_signs: Axes,
    /// The heading-to-bank loop PX4's navigation controller closes around
    /// the attitude loop, s: in the coordinated yaw mode the roll set-point
    /// gains `atan(V sin(wrap(psi_d - psi)) / (g T))` (PX4's lateral
    /// acceleration `K V sin(e)`, `K = 1/T = 4 pi zeta / NPFG_PERIOD`). 0: no
    /// heading loop (the attitude controller alone, as stored sessions
    /// from before this field flew).
    #[serde(default)]
    pub heading_time_constant: f64,
    /// FW_R_LIM: the roll set-point's bound once the heading loop's bank is
    /// added, rad.
    #[serde(default = "unlimited_bank")]
    pub max_bank: f64,
    /// FW_AIRSPD_STALL and FW_AIRSPD_MAX as fractions of the trim airspeed:
    /// the band the airspeed is held to before it scales the rate loop and
    /// the turn coordination. Fractions, so that a trim airspeed told for
    /// another airframe carries its band along.
    #[serde(default = "unbounded_low")]
    pub min_airspeed_ratio: f64,
    #[serde(default = "unbounded_high")]
    pub max_airspeed_ratio: f64,
}

/// FW_R_LIM's default, 50 deg.
pub const DEFAULT_MAX_BANK: f64 = 50.0 * std::f64::consts::PI / 180.0;
/// PX4's default stall and maximum airspeeds over its trim airspeed
/// (7 and 20 over 15 m/s).
pub const MIN_AIRSPEED_RATIO: f64 = 7.0 / 15.0;
pub const MAX_AIRSPEED_RATIO: f64 = 20.0 / 15.0;

// Sessions stored before these fields existed fly as they did: a roll
// set-point bounded only by the validation's pi/2, no airspeed band.
fn unlimited_bank() -> f64 {
    89.9_f64.to_radians()
}

fn unbounded_low() -> f64 {
    f64::MIN_POSITIVE
}

fn unbounded_high() -> f64 {
    f64::MAX
}

fn unit_signs() -> Axes {
    Axes::splat(1.0)
}
