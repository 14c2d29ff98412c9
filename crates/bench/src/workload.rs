//! The steps the bench sends: a plausible flight per session, so that the
//! controllers do their normal work and the messages have their normal size
//! (proto3 leaves zero fields out, so all-zero inputs would be smaller).

use skyhold_proto::{Attitude, BodyRates, ResponseView, StepBatchRequest, StepRequest};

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

    /// The next step, with the next sequence number.
    pub fn next_step(&mut self) -> StepRequest {
        self.sequence += 1;
        let row = self.table[(self.offset + self.sequence as usize) % TABLE_LEN];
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
    fn a_batch_carries_its_view() {
        let ids = ["s0".to_string()];
        let mut batch =
            BatchFeed::new(SessionFeed::many(&ids, 0.01)).with_view(ResponseView::Commands);
        assert_eq!(batch.next_batch().view, ResponseView::Commands as i32);
    }
}
