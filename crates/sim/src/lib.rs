//! The reference plant and scenarios: a small fixed-wing UAV's rotational
//! dynamics, its sensors, and the paper's Section 6 scenario, flown in closed
//! loop with any controller. Knows nothing of gRPC.
//!
//! ```text
//! use skyhold_control::{preset, ControllerKind};
//! use skyhold_sim::{self as sim, Airframe, Scenario};
//!
//! let scenario = Scenario::paper();                  // or Scenario::by_name("paper")
//! let airframe = Airframe::aerosonde();              // or Airframe::from_file("my.toml") (AirframeFile)
//! let mut config = preset(ControllerKind::Composite, "default").unwrap();
//! sim::configure_for(&scenario, &airframe, &mut config).unwrap(); // the vehicle as its model
//! let result = sim::run(&scenario, &config, &airframe, 1).unwrap();
//! println!("{:?}", result.summary.max_abs_tracking_error_deg_after_5s);
//! // result.trace.samples: one `Sample` per controller step (truth, measurement,
//! // reference, estimates, commands, saturation, disturbance truth).
//! ```
//!
//! Parts, one per file:
//! - `airframe`: the TOML airframe files of `skyhold_control::AirframeModel`
//!   (embedded default: `airframes/aerosonde.toml`, the Aerosonde of Beard and
//!   McLain's mavsim); its `effectiveness_at(V)` is the true G.
//! - `feasibility`: the surface deflections a scenario's reference needs.
//! - `chatter`: reversals and rates of the surface commands.
//! - `aerodynamics`: the moment model and the flow angles alpha, beta as
//!   functions of the attitude (level-trim small-perturbation reading).
//! - `plant`: rigid-body rotational dynamics with Jxz, Euler kinematics, RK4,
//!   disturbance on the angular accelerations, surfaces saturated by the plant.
//! - `sensors`: attitude noise, drift fault, range clipping, optional rate gyro.
//! - `scenario`: the `paper` scenario, every part switchable;
//!   `scenario_file`: a TOML file of what differs from it (`--scenario FILE`).
//! - `toml_file`: what the airframe and scenario files share (errors by key).
//! - `runner`: the closed loop (controller at 100 Hz with zero-order hold,
//!   plant at 1 kHz); `run` with a `ControllerConfig`, `run_with` with any
//!   `AttitudeController`.
//! - `stop`: why a run ended early.
//! - `metrics`: the per-run `Summary` (see its docs for every field).
//! - `trace`: the recorded samples and their CSV form.
//!
//! The figures of a set of runs are drawn by the `skyhold simulate` command,
//! so this crate needs no plotting library.
//!
//! The plant takes absolute surface deflections (trim included: the Aerosonde
//! needs about -7.2 deg of elevator to hold level trim at 25 m/s), so a
//! controller finds the trim itself, through its disturbance estimate or
//! integrator. The trace's `lumped_disturbance` is the truth for a lumped
//! dynamic-disturbance estimate: `x2' - G_hat sat(u)`, everything the
//! controller's effectiveness model does not explain.

mod aerodynamics;
pub mod airframe;
pub mod chatter;
pub mod feasibility;
mod metrics;
mod plant;
mod runner;
pub mod scenario;
mod scenario_file;
mod sensors;
mod stop;
mod toml_file;
mod trace;

pub use airframe::{AEROSONDE_TOML, Airframe, AirframeFile};
pub use chatter::{CHATTER_REVERSALS_PER_S, Chatter, chatter, reversals};
pub use metrics::{
    EdgeSettle, SETTLE_AVERAGE_S, Summary, SurfaceValues, Truth, effectiveness_error,
};
pub use plant::{Plant, State};
pub use runner::{AttitudeController, RunResult, configure_for, run, run_with};
pub use scenario::Scenario;
pub use stop::Stop;
pub use trace::{Sample, Trace, csv_header, write_csv};
