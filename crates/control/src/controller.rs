//! The `Controller`: one session's controller, of one of four kinds.
//!
//! Each variant carries its own configuration type next to its state, so a
//! controller can never pair a composite state with a cascade configuration.
//! Every step validates its input first, computes on a copy of the state and
//! commits it only if every output is finite, so an error leaves the state
//! bit-for-bit unchanged. No randomness, no clock: identical inputs give
//! identical outputs. The whole controller is serde-serialisable for snapshots.

use serde::{Deserialize, Serialize};

use crate::backstepping::BacksteppingState;
use crate::cascade::CascadeState;
use crate::composite::CompositeState;
use crate::config::*;
use crate::indi::IndiState;
use crate::kind::ControllerKind;
use crate::step::{StepInput, StepOutput};
use crate::validate::validate_input;
use crate::{Error, Result};

/// A control law: its state, how it starts, and one step of it.
// Public only in name: this module is private, so no other crate implements it.
pub trait Law: Copy {
    type Config: Copy;
    fn initial(config: &Self::Config) -> Self;
    /// Advances the state by one validated step and returns the output;
    /// the caller commits the state only if the output is finite.
    fn advance(&mut self, config: &Self::Config, input: &StepInput) -> StepOutput;
}

/// One controller of law `L`: its configuration and its state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Instance<L: Law> {
    config: L::Config,
    state: L,
}

impl<L: Law> Instance<L> {
    fn new(config: L::Config) -> Self {
        Self {
            state: L::initial(&config),
            config,
        }
    }

    fn reset(&mut self) {
        self.state = L::initial(&self.config);
    }

    /// Runs the law on a copy of the state and commits it only if the
    /// output is finite.
    fn step(&mut self, input: &StepInput) -> Result<StepOutput> {
        let mut next = self.state;
        let out = next.advance(&self.config, input);
        if !out.is_finite() {
            return Err(Error::NonFiniteState);
        }
        self.state = next;
        Ok(out)
    }
}

// Variants are stored inline on purpose: a session's controller lives in one
// fixed-size block with no pointer to chase and no allocation.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Controller {
    Composite(Instance<CompositeState>),
    Backstepping(Instance<BacksteppingState>),
    Cascade(Instance<CascadeState>),
    Indi(Instance<IndiState>),
}

impl Controller {
    /// Validates `config` (paths relative to it, e.g. `tracking.ke1.roll`)
    /// and builds the initial state. The one place a configuration is validated.
    pub fn new(config: &ControllerConfig) -> Result<Self> {
        let violations = config.validate();
        if !violations.is_empty() {
            return Err(Error::InvalidArgument(violations));
        }
        Ok(match *config {
            ControllerConfig::Composite(c) => Controller::Composite(Instance::new(c)),
            ControllerConfig::Backstepping(c) => Controller::Backstepping(Instance::new(c)),
            ControllerConfig::Cascade(c) => Controller::Cascade(Instance::new(c)),
            ControllerConfig::Indi(c) => Controller::Indi(Instance::new(c)),
        })
    }

    pub fn kind(&self) -> ControllerKind {
        match self {
            Controller::Composite(_) => ControllerKind::Composite,
            Controller::Backstepping(_) => ControllerKind::Backstepping,
            Controller::Cascade(_) => ControllerKind::Cascade,
            Controller::Indi(_) => ControllerKind::Indi,
        }
    }

    pub fn config(&self) -> ControllerConfig {
        match self {
            Controller::Composite(c) => ControllerConfig::Composite(c.config),
            Controller::Backstepping(c) => ControllerConfig::Backstepping(c.config),
            Controller::Cascade(c) => ControllerConfig::Cascade(c.config),
            Controller::Indi(c) => ControllerConfig::Indi(c.config),
        }
    }

    /// Back to the initial state, same configuration.
    pub fn reset(&mut self) {
        match self {
            Controller::Composite(c) => c.reset(),
            Controller::Backstepping(c) => c.reset(),
            Controller::Cascade(c) => c.reset(),
            Controller::Indi(c) => c.reset(),
        }
    }

    /// Checks a step input (paths `dt`, `attitude.roll`, `gyro.q`, `airspeed`,
    /// `reference.yaw`, `reference_rates.pitch`; `gyro` when a kind that
    /// needs one is stepped without).
    pub fn validate_input(&self, input: &StepInput) -> Result<()> {
        let max_dt = match self {
            Controller::Composite(c) => c.config.max_dt,
            Controller::Backstepping(c) => c.config.max_dt,
            Controller::Cascade(c) => c.config.max_dt,
            Controller::Indi(c) => c.config.max_dt,
        };
        validate_input(input, max_dt, self.kind().requires_gyro())
    }

    /// One control step; on any error the state is unchanged.
    pub fn step(&mut self, input: &StepInput) -> Result<StepOutput> {
        self.validate_input(input)?;
        match self {
            Controller::Composite(c) => c.step(input),
            Controller::Backstepping(c) => c.step(input),
            Controller::Cascade(c) => c.step(input),
            Controller::Indi(c) => c.step(input),
        }
    }
}
