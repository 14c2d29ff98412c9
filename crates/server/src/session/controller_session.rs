//! One controller session: the controller, its sequence bookkeeping and the
//! last response (kept for idempotent retries).

use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use skyhold_control::{Controller, ControllerConfig, ControllerKind, StepInput, StepOutput};

use super::fault_injection;
use super::state::SessionState;
use crate::error::{Error, FieldViolation, Precondition, Result};

/// The outcome of one accepted step, as answered to the client (and answered
/// again, unchanged, to a retry of the same sequence number).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    pub sequence: u64,
    /// Steps taken since creation or the last reset, this one included.
    pub step_index: u64,
    pub output: StepOutput,
    /// Time the controller spent on this step, ns (the one value that is not
    /// reproducible between runs).
    pub compute_time_ns: u64,
    /// The highest sequence of the session the state store has committed,
    /// as of this answer; `None` without a state store. Not part of the
    /// step: the store fills it in for each answer, a retry's too.
    #[serde(skip)]
    pub durable_sequence: Option<u64>,
}

/// What a client may read about a session without stepping it.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionSummary {
    pub id: String,
    pub kind: ControllerKind,
    pub preset: String,
    pub config: ControllerConfig,
    pub step_count: u64,
    pub last_sequence: u64,
    /// The name that created it; `None` with authentication off.
    pub owner: Option<Arc<str>>,
    pub state: SessionState,
}

#[derive(Debug, Clone)]
pub struct Session {
    id: String,
    preset: String,
    controller: Controller,
    step_count: u64,
    last: Option<StepRecord>,
    last_used: Instant,
    owner: Option<Arc<str>>,
    state: SessionState,
}

/// The serialised form of a session, for a durable store or for moving a
/// session between replicas. `version` changes whenever the layout does.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SessionSnapshot {
    pub version: u32,
    pub id: String,
    pub preset: String,
    pub controller: Controller,
    pub step_count: u64,
    pub last: Option<StepRecord>,
    #[serde(default)]
    pub owner: Option<String>,
    #[serde(default)]
    pub state: SessionState,
}

impl SessionSnapshot {
    pub const VERSION: u32 = 1;

    /// What GetSession would say of the session this snapshot holds.
    pub fn summary(&self) -> SessionSummary {
        SessionSummary {
            id: self.id.clone(),
            kind: self.controller.kind(),
            preset: self.preset.clone(),
            config: self.controller.config(),
            step_count: self.step_count,
            last_sequence: self.last.map_or(0, |r| r.sequence),
            owner: self.owner.as_deref().map(Into::into),
            state: self.state.clone(),
        }
    }
}

impl Session {
    /// A session around a controller in its initial state, belonging to
    /// `owner` (`None`: to no one, with authentication off).
    pub fn new(
        id: String,
        preset: String,
        mut controller: Controller,
        owner: Option<Arc<str>>,
    ) -> Self {
        super::configure::share_config(&mut controller);
        Self {
            id,
            preset,
            controller,
            step_count: 0,
            last: None,
            last_used: Instant::now(),
            owner,
            state: SessionState::Ready,
        }
    }

    /// The store names a session once it has found a free id for it.
    pub(super) fn set_id(&mut self, id: String) {
        self.id = id;
    }

    pub fn id(&self) -> &str {
        &self.id
    }

    pub fn kind(&self) -> ControllerKind {
        self.controller.kind()
    }

    pub fn config(&self) -> ControllerConfig {
        self.controller.config()
    }

    pub fn owner(&self) -> Option<&str> {
        self.owner.as_deref()
    }

    pub fn state(&self) -> &SessionState {
        &self.state
    }

    /// Marks the session failed: it refuses to step until it is reset.
    pub fn fail(&mut self, reason: String) {
        self.state = SessionState::Failed { reason };
    }

    pub fn step_count(&self) -> u64 {
        self.step_count
    }

    /// The last accepted sequence number, 0 before the first step.
    pub fn last_sequence(&self) -> u64 {
        self.last.map_or(0, |r| r.sequence)
    }

    pub fn idle_for(&self, now: Instant) -> Duration {
        now.saturating_duration_since(self.last_used)
    }

    /// Marks the session as used now (it is not idle for the TTL).
    pub fn touch(&mut self) {
        self.last_used = Instant::now();
    }

    pub fn summary(&self) -> SessionSummary {
        SessionSummary {
            id: self.id.clone(),
            kind: self.kind(),
            preset: self.preset.clone(),
            config: self.config(),
            step_count: self.step_count,
            last_sequence: self.last_sequence(),
            owner: self.owner.clone(),
            state: self.state.clone(),
        }
    }

    /// Back to the initial state with the same configuration, and ready
    /// again if it had failed. The sequence starts over too: the next step
    /// may use any sequence number >= 1.
    pub fn reset(&mut self) {
        self.controller.reset();
        self.step_count = 0;
        self.last = None;
        self.state = SessionState::Ready;
        self.touch();
    }

    /// Steps the controller once, under the sequence rules: `sequence` must
    /// be at least 1 and above the last accepted one; the last one again
    /// answers the cached record without stepping (and without looking at
    /// `input`, which may then be anything, even an error); a lower one is
    /// `FailedPrecondition`. `previous` is the last sequence the client saw
    /// accepted (0: not said): a session behind it lost steps in a restart
    /// or failover, and refuses with type BEHIND so that the client re-sends
    /// them first. On any error the session is left as it was. A failed
    /// session steps no more (`FailedPrecondition`, type FAILED).
    pub fn step(
        &mut self,
        sequence: u64,
        previous: u64,
        input: Result<StepInput>,
    ) -> Result<StepRecord> {
        // One clock read serves both the idle time and the compute time.
        let started = Instant::now();
        self.last_used = started;
        if let SessionState::Failed { reason } = &self.state {
            return Err(Error::FailedPrecondition {
                precondition: Precondition::Failed,
                subject: "session_id".into(),
                description: format!("the session failed ({reason}); reset or delete it"),
            });
        }
        if sequence == 0 {
            // Every mistake at once: the input's own, as the next attempt would find them.
            let mut violations = vec![FieldViolation::new("sequence", "must be at least 1")];
            let checked = input.and_then(|i| Ok(self.controller.validate_input(&i)?));
            if let Err(Error::InvalidArgument(more)) = checked {
                violations.extend(more);
            }
            return Err(Error::InvalidArgument(violations));
        }
        if let Some(last) = self.last
            && sequence == last.sequence
        {
            return Ok(last);
        }
        if previous > self.last_sequence() {
            return Err(Error::FailedPrecondition {
                precondition: Precondition::Behind,
                subject: "previous_sequence".into(),
                description: format!(
                    "the session's last accepted sequence is {}, behind {previous}: re-send the steps after {} first",
                    self.last_sequence(),
                    self.last_sequence()
                ),
            });
        }
        if let Some(last) = self.last
            && sequence < last.sequence
        {
            return Err(Error::FailedPrecondition {
                precondition: Precondition::Sequence,
                subject: "sequence".into(),
                description: format!(
                    "{sequence} is below the last accepted sequence {}",
                    last.sequence
                ),
            });
        }
        let input = input?;
        fault_injection::inject(&self.id, sequence);
        let output = self.controller.step(&input)?;
        let compute_time_ns = u64::try_from(started.elapsed().as_nanos()).unwrap_or(u64::MAX);
        self.step_count += 1;
        let record = StepRecord {
            sequence,
            step_index: self.step_count,
            output,
            compute_time_ns,
            durable_sequence: None,
        };
        self.last = Some(record);
        Ok(record)
    }

    pub fn snapshot(&self) -> SessionSnapshot {
        SessionSnapshot {
            version: SessionSnapshot::VERSION,
            id: self.id.clone(),
            preset: self.preset.clone(),
            controller: self.controller.clone(),
            step_count: self.step_count,
            last: self.last,
            owner: self.owner.as_deref().map(str::to_owned),
            state: self.state.clone(),
        }
    }

    /// A session from a snapshot of this version whose configuration is
    /// valid (a snapshot may come from anywhere); its idle time starts now.
    pub fn restore(snapshot: SessionSnapshot) -> Result<Self> {
        if snapshot.version != SessionSnapshot::VERSION {
            return Err(Error::invalid(
                "version",
                format!(
                    "snapshot version {} is not supported (this build reads {})",
                    snapshot.version,
                    SessionSnapshot::VERSION
                ),
            ));
        }
        Controller::new(&snapshot.controller.config())
            .map_err(|e| Error::from(e).prefixed("config"))?;
        let mut controller = snapshot.controller;
        super::configure::share_config(&mut controller);
        Ok(Self {
            id: snapshot.id,
            preset: snapshot.preset,
            controller,
            step_count: snapshot.step_count,
            last: snapshot.last,
            last_used: Instant::now(),
            owner: snapshot.owner.map(Arc::from),
            state: snapshot.state,
        })
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use nalgebra::Vector3;

    use super::*;
    use skyhold_control::preset;

    fn input(k: u32) -> StepInput {
        let t = f64::from(k) * 0.01;
        StepInput {
            dt: 0.01,
            attitude: Vector3::new(0.1 * t.sin(), 0.05 * t.cos(), 0.02 * t),
            gyro: Some(Vector3::new(0.1 * t.cos(), -0.05 * t.sin(), 0.02)),
            airspeed: Some(25.0),
            reference: Vector3::new(0.2, 0.1, 0.05),
            reference_rates: None,
        }
    }

    fn fresh(kind: ControllerKind) -> Session {
        let config = preset(kind, "default").unwrap();
        Session::new(
            "s1".into(),
            "default".into(),
            Controller::new(&config).unwrap(),
            None,
        )
    }

    fn composite() -> Session {
        fresh(ControllerKind::Composite)
    }

    /// A session of `kind` after `steps` steps numbered from 1.
    pub(crate) fn stepped(kind: ControllerKind, steps: u32) -> Session {
        let mut session = fresh(kind);
        for k in 1..=steps {
            session.step(u64::from(k), 0, Ok(input(k))).unwrap();
        }
        session
    }

    #[test]
    fn a_session_behind_the_client_refuses_until_the_missing_steps_come() {
        let mut s = stepped(ControllerKind::Composite, 3);
        let behind = s.step(6, 5, Ok(input(6))).unwrap_err();
        assert!(matches!(
            behind,
            Error::FailedPrecondition {
                precondition: Precondition::Behind,
                ..
            }
        ));
        assert_eq!(s.last_sequence(), 3);
        s.step(4, 3, Ok(input(4))).unwrap();
        s.step(5, 4, Ok(input(5))).unwrap();
        assert_eq!(s.step(6, 5, Ok(input(6))).unwrap().step_index, 6);
        // A retry of the last step is answered whatever `previous` says.
        assert_eq!(s.step(6, 9, Ok(input(6))).unwrap().sequence, 6);
    }

    #[test]
    fn snapshot_round_trips_through_json_bit_for_bit() {
        let mut original = composite();
        for k in 1..=50 {
            original.step(u64::from(k), 0, Ok(input(k))).unwrap();
        }
        let json = serde_json::to_string(&original.snapshot()).unwrap();
        let mut restored = Session::restore(serde_json::from_str(&json).unwrap()).unwrap();
        assert_eq!(restored.step_count(), 50);
        assert_eq!(restored.last_sequence(), 50);
        for k in 51..=60 {
            let a = original.step(u64::from(k), 0, Ok(input(k))).unwrap();
            let b = restored.step(u64::from(k), 0, Ok(input(k))).unwrap();
            assert_eq!(a.output, b.output);
            assert_eq!(a.step_index, b.step_index);
        }
    }

    #[test]
    fn a_snapshot_whose_grid_is_out_of_range_is_refused_on_its_field() {
        let mut original = composite();
        original.step(1, 0, Ok(input(1))).unwrap();
        for centres in [0, 10, 1_000_000] {
            let mut json = serde_json::to_value(original.snapshot()).unwrap();
            let grid = json
                .pointer_mut("/controller/Composite/config/rbf/attitude_centres")
                .expect("the snapshot names the grid");
            *grid = centres.into();
            // Read (and laid out) before the configuration is checked:
            // no panic, then the field named.
            let snapshot: SessionSnapshot = serde_json::from_value(json).unwrap();
            let Err(Error::InvalidArgument(violations)) = Session::restore(snapshot) else {
                panic!("{centres} centres restored");
            };
            assert!(
                violations
                    .iter()
                    .any(|v| v.field == "config.rbf.attitude_centres"),
                "{centres}: {violations:?}"
            );
        }
    }

    #[test]
    fn snapshot_of_another_version_is_refused() {
        let mut snapshot = composite().snapshot();
        snapshot.version = SessionSnapshot::VERSION + 1;
        assert!(matches!(
            Session::restore(snapshot),
            Err(Error::InvalidArgument(_))
        ));
    }

    #[test]
    fn sequence_rules() {
        let mut s = composite();
        assert!(matches!(
            s.step(0, 0, Ok(input(1))),
            Err(Error::InvalidArgument(_))
        ));
        let first = s.step(5, 0, Ok(input(1))).unwrap();
        let retry = s.step(5, 0, Ok(input(2))).unwrap();
        assert_eq!(first, retry);
        // A retry is answered from the cache whatever its input says.
        let unreadable = Err(Error::invalid("attitude", "required"));
        assert_eq!(s.step(5, 0, unreadable).unwrap(), first);
        assert_eq!(s.step_count(), 1);
        assert!(matches!(
            s.step(4, 0, Ok(input(2))),
            Err(Error::FailedPrecondition { .. })
        ));
        assert_eq!(s.step(9, 0, Ok(input(2))).unwrap().step_index, 2);
        s.reset();
        assert_eq!((s.step_count(), s.last_sequence()), (0, 0));
        assert_eq!(s.step(1, 0, Ok(input(1))).unwrap().output, first.output);
    }
}
