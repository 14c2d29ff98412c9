//! skyhold's control core: the paper's composite attitude controller
//! (RBF-NN state observer, sensor-fault and disturbance observers, auxiliary
//! anti-windup system, command-filtered backstepping), two baselines and
//! incremental nonlinear dynamic inversion (INDI).
//!
//! Pure math on fixed-size nalgebra types: no I/O, no gRPC, no clock, no
//! allocation per step. Identical inputs give bit-identical outputs.
//!
//! ```text
//! let config = preset(ControllerKind::Composite, "default")?;
//! let mut controller = Controller::new(&config)?;
//! let output = controller.step(&StepInput { dt: 0.01, attitude, gyro: Some(rates), .. })?;
//! apply(output.command);           // aileron, elevator, rudder, rad
//! ```
//!
//! `examples/fly.rs` flies a few steps; `docs/architecture.md` maps each of
//! the paper's equations to the file that implements it.

mod airframe_model;
mod angles;
mod backstepping;
mod cascade;
mod command_filter;
mod composite;
mod config;
mod controller;
mod error;
mod indi;
mod indi_config;
mod kind;
mod low_pass;
mod model;
mod presets;
mod saturation;
mod step;
mod symmetric;
mod tuning;
mod validate;
pub use validate::dt_violation;
mod vehicle;
mod violations;
mod yaw_reference;

pub use airframe_model::{
    AirframeModel, Atmosphere, Geometry, Inertia, MomentCoefficients, NaturalDynamics, Trim,
};
pub use angles::{euler_kinematics, euler_kinematics_inverse, wrap_angle};
pub use composite::effectiveness_admissible;
pub use config::*;
pub use controller::Controller;
pub use error::{Error, FieldViolation, MAX_ECHO_CHARS, Result, echo, join_path, number};
pub use kind::{ControllerKind, UnknownKind};
pub use model::airspeed_scale;
pub use presets::{
    AEROSONDE_TRIM_AIRSPEED, DEFAULT_PRESET, aerosonde_effectiveness, preset, preset_names,
};
pub use step::{Estimates, StepInput, StepOutput};
pub use tuning::{
    AxisLoop, CompositeBandwidths, MAX_STEP_GAIN, MIN_AIRSPEED_SCALE, NOISE_SHARE,
    NOISE_SHARE_PERIOD, ObserverBandwidth, RATE_OVER_ATTITUDE, REVERSAL_THRESHOLD,
    derive_composite, derive_indi, noise_share,
};
pub use violations::Violations;
pub use yaw_reference::{GRAVITY, YawReference, coordinated_turn_rate};
