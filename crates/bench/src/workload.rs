//! The steps the bench sends: a plausible flight per session, so that the
//! controllers do their normal work and the messages have their normal size
//! (proto3 leaves zero fields out, so all-zero inputs would be smaller).

use skyhold_proto::{
    Attitude, BodyRates, FormationStep, ResponseView, StepBatchRequest, StepRequest,
};

/// Nominal step period in closed loop, s (a 1 kHz loop).
pub const CLOSED_LOOP_DT: f64 = 0.001;

/// Steps in the shared trajectory table (one period of the references at 1 kHz
/// is far longer; the table only has to vary the inputs from step to step).
const TABLE_LEN: usize = 4096;

/// One precomputed set of inputs.
#[derive(Debug, Clone, Copy)]
struct Row {
    attitude: Attitude,
    reference: Attitude,
    gyro: BodyRates,
    airspeed: f64,
}

fn row(t: f64) -> Row {
    let reference = Attitude {
        roll: 0.2 * (0.5 * t).sin(),
        pitch: 0.1 * (0.3 * t).sin(),
        yaw: 0.05 * (0.2 * t).sin(),
    };
    let wobble = 0.01 * (7.0 * t).sin();
    let attitude = Attitude {
        roll: reference.roll + wobble,
        pitch: reference.pitch - 0.5 * wobble,
        yaw: reference.yaw + 0.25 * wobble,
    };
    let rate = 0.07 * (7.0 * t).cos();
    let gyro = BodyRates {
        p: 0.1 * (0.5 * t).cos() + rate,
        q: 0.03 * (0.3 * t).cos() - rate,
        r: 0.5 * rate,
    };
    Row {
        attitude,
        reference,
        gyro,
        airspeed: 22.0 + (0.1 * t).sin(),
    }
}

/// The step sequence of one session: gentle references and a measurement
/// that follows them with a small oscillation, as a tracking loop would.
/// The inputs come from a table shared by all sessions (each starts at its
/// own offset), so building a request costs the client a copy, not a dozen
/// sines: the load generator should spend its CPU on gRPC.
#[derive(Debug, Clone)]
pub struct SessionFeed {
    id: String,
    sequence: u64,
    dt: f64,
    offset: usize,
    table: std::sync::Arc<[Row]>,
}

fn table(dt: f64) -> std::sync::Arc<[Row]> {
    (0..TABLE_LEN).map(|k| row(k as f64 * dt)).collect()
}

impl SessionFeed {
    /// `index` staggers the sessions' offsets so they do not all fly the same path.
    pub fn new(id: String, dt: f64, index: usize) -> Self {
        Self::with_table(id, dt, index, table(dt))
    }

    fn with_table(id: String, dt: f64, index: usize, table: std::sync::Arc<[Row]>) -> Self {
        Self {
            id,
            sequence: 0,
            dt,
            offset: index.wrapping_mul(373) % TABLE_LEN,
            table,
        }
    }

    /// Feeds for `ids`, sharing one table.
    pub fn many(ids: &[String], dt: f64) -> Vec<SessionFeed> {
        let table = table(dt);
        ids.iter()
            .enumerate()
            .map(|(i, id)| Self::with_table(id.clone(), dt, i, table.clone()))
            .collect()
    }

    pub fn id(&self) -> &str {
        &self.id
    }

    /// The last sequence number handed out (0 before the first step).
    pub fn sequence(&self) -> u64 {
        self.sequence
    }

    /// The next step's inputs, with the next sequence number.
    fn next_row(&mut self) -> Row {
        self.sequence += 1;
        self.table[(self.offset + self.sequence as usize) % TABLE_LEN]
    }

    /// The next step, with the next sequence number.
    pub fn next_step(&mut self) -> StepRequest {
        let row = self.next_row();
        StepRequest {
            session_id: self.id.clone(),
            sequence: self.sequence,
            dt: self.dt,
            attitude: Some(row.attitude),
            gyro: Some(row.gyro),
            airspeed: Some(row.airspeed),
            reference: Some(row.reference),
            reference_rates: None,
            previous_sequence: self.sequence - 1,
        }
    }
}

/// A group of sessions stepped together in one batch message.
#[derive(Debug, Clone)]
pub struct BatchFeed {
    sessions: Vec<SessionFeed>,
    view: ResponseView,
}

impl BatchFeed {
    /// Batches asking for the full responses.
    pub fn new(sessions: Vec<SessionFeed>) -> Self {
        Self {
            sessions,
            view: ResponseView::Full,
        }
    }

    /// The same batches asking for the responses in `view`.
    pub fn with_view(self, view: ResponseView) -> Self {
        Self { view, ..self }
    }

    pub fn len(&self) -> usize {
        self.sessions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.sessions.is_empty()
    }

    /// One step of every session of the group.
    pub fn next_batch(&mut self) -> StepBatchRequest {
        StepBatchRequest {
            steps: self
                .sessions
                .iter_mut()
                .map(SessionFeed::next_step)
                .collect(),
            view: self.view as i32,
        }
    }
}

/// A formation: the same sessions' steps, written as columns the way a
/// client holding arrays would (no per-session message built).
#[derive(Debug, Clone)]
pub struct FormationFeed {
    sessions: Vec<SessionFeed>,
}

impl FormationFeed {
    pub fn new(sessions: Vec<SessionFeed>) -> Self {
        Self { sessions }
    }

    pub fn ids(&self) -> Vec<String> {
        self.sessions.iter().map(|s| s.id.clone()).collect()
    }

    pub fn len(&self) -> usize {
        self.sessions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.sessions.is_empty()
    }

    /// One step of every session, column by column.
    pub fn next_step(&mut self) -> FormationStep {
        let n = self.sessions.len();
        let mut step = FormationStep {
            sequence: Vec::with_capacity(8 * n),
            previous_sequence: Vec::with_capacity(8 * n),
            dt: Vec::with_capacity(8 * n),
            attitude: Vec::with_capacity(24 * n),
            gyro: Vec::with_capacity(24 * n),
            airspeed: Vec::with_capacity(8 * n),
            reference: Vec::with_capacity(24 * n),
            reference_rates: Vec::new(),
        };
        let put = |column: &mut Vec<u8>, values: [f64; 3]| {
            for v in values {
                column.extend_from_slice(&v.to_le_bytes());
            }
        };
        for session in &mut self.sessions {
            let row = session.next_row();
            step.sequence
                .extend_from_slice(&session.sequence.to_le_bytes());
            step.previous_sequence
                .extend_from_slice(&(session.sequence - 1).to_le_bytes());
            step.dt.extend_from_slice(&session.dt.to_le_bytes());
            let a = row.attitude;
            put(&mut step.attitude, [a.roll, a.pitch, a.yaw]);
            let g = row.gyro;
            put(&mut step.gyro, [g.p, g.q, g.r]);
            step.airspeed.extend_from_slice(&row.airspeed.to_le_bytes());
            let r = row.reference;
            put(&mut step.reference, [r.roll, r.pitch, r.yaw]);
        }
        step
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sequences_start_at_one_and_increase() {
        let mut feed = SessionFeed::new("s".into(), 0.001, 3);
        let first = feed.next_step();
        let second = feed.next_step();
        assert_eq!((first.sequence, second.sequence), (1, 2));
        assert_eq!(feed.sequence(), 2);
        assert_eq!(second.session_id, "s");
        assert!(first.attitude.unwrap().roll != 0.0 && first.gyro.unwrap().q != 0.0);
    }

    #[test]
    fn feeds_of_different_sessions_differ() {
        let ids: Vec<String> = (0..2).map(|i| format!("s{i}")).collect();
        let mut feeds = SessionFeed::many(&ids, 0.001);
        assert_ne!(feeds[0].next_step().attitude, feeds[1].next_step().attitude);
    }

    #[test]
    fn a_batch_steps_every_session_once() {
        let ids: Vec<String> = (0..3).map(|i| format!("s{i}")).collect();
        let mut batch = BatchFeed::new(SessionFeed::many(&ids, 0.01));
        let request = batch.next_batch();
        let ids: Vec<_> = request
            .steps
            .iter()
            .map(|s| s.session_id.as_str())
            .collect();
        assert_eq!(ids, ["s0", "s1", "s2"]);
        assert!(request.steps.iter().all(|s| s.sequence == 1));
        assert_eq!(request.view, ResponseView::Full as i32);
    }

    #[test]
    fn a_formation_step_holds_the_batch_steps_in_columns() {
        let ids: Vec<String> = (0..3).map(|i| format!("s{i}")).collect();
        let batch = BatchFeed::new(SessionFeed::many(&ids, 0.01)).next_batch();
        let step = FormationFeed::new(SessionFeed::many(&ids, 0.01)).next_step();
        let f64s = |column: &[u8]| -> Vec<f64> {
            column
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                .collect()
        };
        let attitude: Vec<f64> = batch
            .steps
            .iter()
            .flat_map(|s| {
                let a = s.attitude.unwrap();
                [a.roll, a.pitch, a.yaw]
            })
            .collect();
        assert_eq!(f64s(&step.attitude), attitude);
        assert_eq!(f64s(&step.dt), [0.01; 3]);
        assert_eq!(step.sequence, [1u64; 3].map(u64::to_le_bytes).concat());
    }

    #[test]
    fn a_batch_carries_its_view() {
        let ids = ["s0".to_string()];
        let mut batch =
            BatchFeed::new(SessionFeed::many(&ids, 0.01)).with_view(ResponseView::Commands);
        assert_eq!(batch.next_batch().view, ResponseView::Commands as i32);
    }
}
