//! The `Controller`: one session's controller, of one of three kinds.
//!
//! Every step validates its input first, computes on a copy of the state and
//! commits it only if every output is finite, so an error leaves the state
//! bit-for-bit unchanged. No randomness, no clock: identical inputs give
//! identical outputs. The whole state is serde-serialisable for snapshots.

use serde::{Deserialize, Serialize};

use super::backstepping::BacksteppingState;
use super::cascade::CascadeState;
use super::composite::CompositeState;
use super::config::*;
use super::validate::validate_input;
use super::{StepInput, StepOutput};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Composite {
    config: ControllerConfig,
    state: CompositeState,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Backstepping {
    config: ControllerConfig,
    state: BacksteppingState,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cascade {
    config: ControllerConfig,
    state: CascadeState,
}

// Variants are stored inline on purpose: a session's controller lives in one
// fixed-size block (about 5 KB) with no pointer to chase and no allocation.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Controller {
    Composite(Composite),
    Backstepping(Backstepping),
    Cascade(Cascade),
}

fn output_is_finite(o: &StepOutput) -> bool {
    let e = &o.estimates;
    o.command
        .iter()
        .chain(o.unsaturated.iter())
        .chain(o.tracking_error.iter())
        .all(|v| v.is_finite())
        && [
            e.attitude,
            e.rates,
            e.sensor_fault,
            e.kinematic_disturbance,
            e.dynamic_disturbance,
            e.zeta1,
            e.zeta2,
        ]
        .iter()
        .all(|v| v.iter().all(|x| x.is_finite()))
        && e.effectiveness.iter().all(|v| v.is_finite())
}

/// Runs `advance` on a copy of `state` and commits it only if the output is finite.
fn commit<S: Copy, C>(
    state: &mut S,
    cfg: &C,
    input: &StepInput,
    advance: fn(&mut S, &C, &StepInput) -> StepOutput,
) -> crate::Result<StepOutput> {
    let mut next = *state;
    let out = advance(&mut next, cfg, input);
    if !output_is_finite(&out) {
        return Err(crate::Error::FailedPrecondition {
            field: "state".into(),
            description: "the step produced a non-finite value (inputs far outside the model's range?); state left unchanged".into(),
        });
    }
    *state = next;
    Ok(out)
}

impl Controller {
    /// Validates `config` (paths relative to it, e.g. `tracking.ke1.roll`) and builds the initial state.
    pub fn new(config: &ControllerConfig) -> crate::Result<Self> {
        let violations = config.validate();
        if !violations.is_empty() {
            return Err(crate::Error::InvalidArgument(violations));
        }
        let config = config.clone();
        Ok(match &config {
            ControllerConfig::Composite(c) => {
                let state = CompositeState::new(c);
                Controller::Composite(Composite { config, state })
            }
            ControllerConfig::Backstepping(_) => Controller::Backstepping(Backstepping {
                config,
                state: BacksteppingState::default(),
            }),
            ControllerConfig::Cascade(_) => Controller::Cascade(Cascade {
                config,
                state: CascadeState::default(),
            }),
        })
    }

    pub fn kind(&self) -> ControllerKind {
        self.config().kind()
    }

    pub fn config(&self) -> &ControllerConfig {
        match self {
            Controller::Composite(c) => &c.config,
            Controller::Backstepping(c) => &c.config,
            Controller::Cascade(c) => &c.config,
        }
    }

    /// Back to the initial state, same configuration.
    pub fn reset(&mut self) {
        match self {
            Controller::Composite(c) => {
                if let ControllerConfig::Composite(cfg) = &c.config {
                    c.state = CompositeState::new(cfg);
                }
            }
            Controller::Backstepping(c) => c.state = BacksteppingState::default(),
            Controller::Cascade(c) => c.state = CascadeState::default(),
        }
    }

    /// Checks a step input (paths `dt`, `attitude.roll`, `gyro.q`, `airspeed`,
    /// `reference.yaw`, `reference_rates.pitch`).
    pub fn validate_input(&self, input: &StepInput) -> crate::Result<()> {
        validate_input(input, self.config().max_dt())
    }

    /// One control step; on any error the state is unchanged.
    pub fn step(&mut self, input: &StepInput) -> crate::Result<StepOutput> {
        self.validate_input(input)?;
        // The config variant always matches the controller variant (set in `new`).
        match self {
            Controller::Composite(Composite {
                config: ControllerConfig::Composite(cfg),
                state,
            }) => commit(state, cfg, input, CompositeState::advance),
            Controller::Backstepping(Backstepping {
                config: ControllerConfig::Backstepping(cfg),
                state,
            }) => commit(state, cfg, input, BacksteppingState::advance),
            Controller::Cascade(Cascade {
                config: ControllerConfig::Cascade(cfg),
                state,
            }) => commit(state, cfg, input, CascadeState::advance),
            _ => unreachable!("a controller is always built with a configuration of its own kind"),
        }
    }
}
