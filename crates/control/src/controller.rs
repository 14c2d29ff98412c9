//! The `Controller`: one session's controller, of one of four kinds.
//!
//! Each variant carries its own configuration type next to its state, so a
//! controller can never pair a composite state with a cascade configuration.
//! Every step validates its input first and keeps its new state only if
//! every output is finite, so an error leaves the state bit-for-bit
//! unchanged. No randomness, no clock: identical inputs give
//! identical outputs. The whole controller is serde-serialisable for snapshots.

use std::sync::Arc;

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
pub trait Law: Clone {
    type Config: Copy;
    /// Room for what a step may change, to put back if the step fails. It
    /// starts empty (`Default`, nothing written) in the stepping frame and
    /// `save` fills it in place: a state of some kilobytes is copied once,
    /// never moved.
    type Saved: Default;
    fn initial(config: &Self::Config) -> Self;
    fn save(&self, saved: &mut Self::Saved);
    fn restore(&mut self, saved: &Self::Saved);
    /// The state laid out for `config`, after it was read from a checkpoint
    /// or snapshot (which may store more than the configuration uses).
    fn conform(self, _config: &Self::Config) -> Self {
        self
    }
    /// Advances the state by one validated step and returns the output;
    /// the caller commits the state only if the output is finite.
    fn advance(&mut self, config: &Self::Config, input: &StepInput) -> StepOutput;
}

/// `save` and `restore` of a law whose whole state is `Copy`: the state.
macro_rules! saved_whole {
    () => {
        type Saved = Option<Self>;
        fn save(&self, saved: &mut Option<Self>) {
            *saved = Some(*self);
        }
        fn restore(&mut self, saved: &Option<Self>) {
            if let Some(saved) = saved {
                *self = *saved;
            }
        }
    };
}
pub(crate) use saved_whole;

/// One controller of law `L`: its configuration and its state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(
    from = "Stored<L>",
    bound(
        serialize = "L: Serialize, L::Config: Serialize",
        deserialize = "L: Deserialize<'de>, L::Config: Deserialize<'de>"
    )
)]
pub struct Instance<L: Law> {
    /// Never changed after creation, so sessions configured alike can hold
    /// one copy (`Controller::share_config`); serialised as the value.
    config: Arc<L::Config>,
    state: L,
}

/// An `Instance` as read, before its state is laid out for its configuration.
#[derive(Deserialize)]
#[serde(bound(deserialize = "L: Deserialize<'de>, L::Config: Deserialize<'de>"))]
struct Stored<L: Law> {
    config: L::Config,
    state: L,
}

impl<L: Law> From<Stored<L>> for Instance<L> {
    fn from(s: Stored<L>) -> Self {
        Self {
            state: s.state.conform(&s.config),
            config: Arc::new(s.config),
        }
    }
}

impl<L: Law> Instance<L> {
    fn new(config: L::Config) -> Self {
        Self {
            state: L::initial(&config),
            config: Arc::new(config),
        }
    }

    /// `template`'s configuration in place of this one, if they are equal.
    fn share_config(&mut self, template: &Self) -> bool
    where
        L::Config: PartialEq,
    {
        let same = *self.config == *template.config;
        if same {
            self.config = Arc::clone(&template.config);
        }
        same
    }

    fn shares_config_with(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.config, &other.config)
    }

    fn reset(&mut self) {
        self.state = L::initial(&self.config);
    }

    /// Runs the law on the state in place, with a copy to fall back on:
    /// a non-finite output, or a panic inside the law, puts the copy back.
    /// (For the composite, its ~2 KB of estimates and the weights in use;
    /// stepping a copy and writing it back took two copies.)
    fn step(&mut self, input: &StepInput) -> Result<StepOutput> {
        let mut saved = L::Saved::default();
        self.state.save(&mut saved);
        let mut step = Rollback {
            saved: &saved,
            slot: &mut self.state,
            keep: false,
        };
        let out = step.slot.advance(&self.config, input);
        if !out.is_finite() {
            return Err(Error::NonFiniteState);
        }
        step.keep = true;
        Ok(out)
    }
}

/// The state before a step, written back when dropped unless the step is
/// kept: on an error return and while unwinding from a panic alike, so a
/// session that panicked keeps (and checkpoints) its last good state.
struct Rollback<'a, L: Law> {
    saved: &'a L::Saved,
    slot: &'a mut L,
    keep: bool,
}

impl<L: Law> Drop for Rollback<'_, L> {
    fn drop(&mut self) {
        if !self.keep {
            self.slot.restore(self.saved);
        }
    }
}

// Variants are stored inline on purpose: a session's controller is one
// block, with two pointers out of it: its configuration, shared by the
// sessions configured alike, and the composite's RBF weights, allocated
// with the session at the size its configuration uses.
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
            Controller::Composite(c) => ControllerConfig::Composite(*c.config),
            Controller::Backstepping(c) => ControllerConfig::Backstepping(*c.config),
            Controller::Cascade(c) => ControllerConfig::Cascade(*c.config),
            Controller::Indi(c) => ControllerConfig::Indi(*c.config),
        }
    }

    /// Holds `template`'s configuration instead of its own when the two are
    /// equal (`false`, and nothing changes, when they are not): a swarm
    /// created from one preset then keeps one copy of it (1.3 KB for the
    /// composite) rather than one per session. Equality is `PartialEq`'s,
    /// which takes 0.0 for -0.0: a caller that promises bit-identical
    /// sessions compares the encodings first.
    pub fn share_config(&mut self, template: &Controller) -> bool {
        match (self, template) {
            (Controller::Composite(c), Controller::Composite(t)) => c.share_config(t),
            (Controller::Backstepping(c), Controller::Backstepping(t)) => c.share_config(t),
            (Controller::Cascade(c), Controller::Cascade(t)) => c.share_config(t),
            (Controller::Indi(c), Controller::Indi(t)) => c.share_config(t),
            _ => false,
        }
    }

    /// Whether the two hold one copy of their configuration.
    pub fn shares_config_with(&self, other: &Controller) -> bool {
        match (self, other) {
            (Controller::Composite(c), Controller::Composite(o)) => c.shares_config_with(o),
            (Controller::Backstepping(c), Controller::Backstepping(o)) => c.shares_config_with(o),
            (Controller::Cascade(c), Controller::Cascade(o)) => c.shares_config_with(o),
            (Controller::Indi(c), Controller::Indi(o)) => c.shares_config_with(o),
            _ => false,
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

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;
    use crate::{ControllerKind, preset};

    /// A law that counts its steps, answers `answer` (non-finite when
    /// dt > 0.25 s) and panics when dt > 0.5 s, after changing its state.
    #[derive(Debug, Clone, Copy, PartialEq)]
    struct Counting {
        steps: u64,
    }

    impl Law for Counting {
        type Config = StepOutput;
        saved_whole!();
        fn initial(_: &StepOutput) -> Self {
            Counting { steps: 0 }
        }
        fn advance(&mut self, answer: &StepOutput, input: &StepInput) -> StepOutput {
            self.steps += 1;
            assert!(input.dt <= 0.5, "the law panics");
            let mut out = *answer;
            if input.dt > 0.25 {
                out.command.x = f64::NAN;
            }
            out
        }
    }

    fn input(dt: f64) -> StepInput {
        StepInput {
            dt,
            attitude: Vector3::zeros(),
            gyro: Some(Vector3::zeros()),
            airspeed: None,
            reference: Vector3::zeros(),
            reference_rates: None,
        }
    }

    #[test]
    fn a_failed_or_panicking_step_leaves_the_state_as_it_was() {
        let mut composite =
            Controller::new(&preset(ControllerKind::Composite, "default").unwrap()).unwrap();
        let answer = composite.step(&input(0.01)).unwrap();
        let mut law = Instance::<Counting>::new(answer);
        law.step(&input(0.01)).unwrap();
        assert_eq!(law.state.steps, 1);
        assert!(matches!(law.step(&input(0.3)), Err(Error::NonFiniteState)));
        assert_eq!(law.state.steps, 1);
        let panicked =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| law.step(&input(0.6))));
        assert!(panicked.is_err());
        assert_eq!(law.state.steps, 1);
        law.step(&input(0.01)).unwrap();
        assert_eq!(law.state.steps, 2);
    }

    /// A roll and yaw oscillation towards a bank step, gyro given.
    fn flown(k: usize) -> StepInput {
        let t = k as f64 * 0.01;
        StepInput {
            attitude: Vector3::new(0.3 * t.sin(), 0.05, 0.1 * t.cos()),
            gyro: Some(Vector3::new(0.3 * t.cos(), 0.0, -0.1 * t.sin())),
            reference: Vector3::new(0.35, 0.0, 0.0),
            ..input(0.01)
        }
    }

    fn composite(preset_name: &str) -> Controller {
        Controller::new(&preset(ControllerKind::Composite, preset_name).unwrap()).unwrap()
    }

    #[test]
    fn the_composite_puts_back_its_estimates_and_weights_as_saved() {
        for name in ["default", "paper"] {
            let Controller::Composite(mut c) = composite(name) else {
                panic!("a composite preset");
            };
            for k in 0..200 {
                c.step(&flown(k)).unwrap();
            }
            let before = c.state.clone();
            let mut saved = Default::default();
            c.state.save(&mut saved);
            for k in 200..210 {
                c.step(&flown(k)).unwrap();
            }
            assert_ne!(c.state, before, "{name}: the steps changed nothing");
            c.state.restore(&saved);
            assert_eq!(c.state, before, "{name}");
        }
    }

    #[test]
    fn sessions_configured_alike_share_one_configuration_and_step_alike() {
        let (mut a, mut b) = (composite("default"), composite("default"));
        assert!(!b.shares_config_with(&a));
        assert!(b.share_config(&a));
        assert!(b.shares_config_with(&a));
        for k in 0..100 {
            assert_eq!(a.step(&flown(k)).unwrap(), b.step(&flown(k)).unwrap());
        }
        b.reset();
        assert!(b.shares_config_with(&a), "a reset keeps the configuration");
        // Read back from a snapshot, it holds its own copy until shared again.
        let mut read: Controller =
            serde_json::from_str(&serde_json::to_string(&a).unwrap()).unwrap();
        assert_eq!(read, a);
        assert!(!read.shares_config_with(&a));
        assert!(read.share_config(&a));

        let mut other = composite("paper");
        assert!(!other.share_config(&a), "another configuration");
        assert!(!other.shares_config_with(&a));
        let mut cascade =
            Controller::new(&preset(ControllerKind::Cascade, "default").unwrap()).unwrap();
        assert!(!cascade.share_config(&a), "another kind");
        let config = cascade.config();
        assert!(Controller::new(&config).unwrap().share_config(&cascade));
    }

    /// What a composite session's controller is made of (docs/benchmarks.md,
    /// "Session memory" quotes what this prints): the configuration and the
    /// RBF weights are held out of line, the weights at the configured size.
    #[test]
    fn a_composite_holds_its_configuration_and_weights_out_of_line() {
        use std::mem::size_of;
        let Controller::Composite(c) = composite("default") else {
            panic!("a composite preset");
        };
        let weights = std::mem::size_of_val(c.state.networks_weights());
        let controller = size_of::<Controller>();
        let state = size_of::<CompositeState>();
        let config = size_of::<CompositeConfig>();
        println!(
            "controller {controller} B (state {state} B), configuration {config} B shared, \
             default weights {weights} B, last answer (StepOutput) {} B",
            size_of::<StepOutput>()
        );
        assert_eq!(weights, 3 * 7 * 7 * 8, "one layer of 7 x 7 on three axes");
        assert!(
            controller < state + config,
            "the configuration is not inline"
        );
    }
}
