//! Formation steps between proto columns and domain rows.
//!
//! A column is little-endian f64 (or u64) values, one or three per row;
//! the lengths are checked here, the values by the controller, as for any
//! step. Answers are written column by column into buffers sized once.

use nalgebra::{Matrix3, Vector3};

use skyhold_control::StepInput;
use skyhold_proto as proto;

use crate::error::{Error, FieldViolation};
use crate::session::{FormationRow, StepRecord};

const F64: usize = 8;

/// How many numbers a row holds in one column, and whether the column may
/// be left empty for every row.
#[derive(Debug, Clone, Copy)]
struct Column {
    name: &'static str,
    width: usize,
    optional: bool,
}

impl Column {
    const fn required(name: &'static str, width: usize) -> Self {
        Self {
            name,
            width,
            optional: false,
        }
    }

    const fn optional(name: &'static str, width: usize) -> Self {
        Self {
            name,
            width,
            optional: true,
        }
    }

    /// The column's bytes when they have a valid length for `rows` rows;
    /// `None` for an empty optional column.
    fn check<'a>(
        &self,
        bytes: &'a [u8],
        rows: usize,
        violations: &mut Vec<FieldViolation>,
    ) -> Option<&'a [u8]> {
        let expected = rows * self.width * F64;
        if bytes.len() == expected {
            return Some(bytes);
        }
        if bytes.is_empty() && self.optional {
            return None;
        }
        let numbers = if self.width == 1 {
            "one little-endian 8-byte number".to_owned()
        } else {
            format!("{} little-endian 8-byte numbers", self.width)
        };
        let empty = if self.optional { ", or none" } else { "" };
        violations.push(FieldViolation::new(
            format!("step.{}", self.name),
            format!(
                "{} bytes; expected {expected} ({numbers} for each of the formation's {rows} rows){empty}",
                bytes.len()
            ),
        ));
        None
    }
}

fn u64_at(column: &[u8], i: usize) -> u64 {
    let mut le = [0; F64];
    le.copy_from_slice(&column[i * F64..(i + 1) * F64]);
    u64::from_le_bytes(le)
}

fn f64_at(column: &[u8], i: usize) -> f64 {
    f64::from_bits(u64_at(column, i))
}

fn vector_at(column: &[u8], i: usize) -> Vector3<f64> {
    Vector3::new(
        f64_at(column, 3 * i),
        f64_at(column, 3 * i + 1),
        f64_at(column, 3 * i + 2),
    )
}

/// The rows of one formation step of `rows` sessions; a column of the
/// wrong length refuses the step whole, every such column named.
pub fn formation_rows(
    step: &proto::FormationStep,
    rows: usize,
) -> Result<Vec<FormationRow>, Error> {
    let mut violations = Vec::new();
    let v = &mut violations;
    let sequence = Column::required("sequence", 1).check(&step.sequence, rows, v);
    let previous = Column::optional("previous_sequence", 1).check(&step.previous_sequence, rows, v);
    let dt = Column::required("dt", 1).check(&step.dt, rows, v);
    let attitude = Column::required("attitude", 3).check(&step.attitude, rows, v);
    let gyro = Column::optional("gyro", 3).check(&step.gyro, rows, v);
    let airspeed = Column::optional("airspeed", 1).check(&step.airspeed, rows, v);
    let reference = Column::required("reference", 3).check(&step.reference, rows, v);
    let reference_rates =
        Column::optional("reference_rates", 3).check(&step.reference_rates, rows, v);
    let (Some(sequence), Some(dt), Some(attitude), Some(reference), true) =
        (sequence, dt, attitude, reference, violations.is_empty())
    else {
        return Err(Error::InvalidArgument(violations));
    };
    Ok((0..rows)
        .map(|i| FormationRow {
            sequence: u64_at(sequence, i),
            previous_sequence: previous.map_or(0, |c| u64_at(c, i)),
            input: StepInput {
                dt: f64_at(dt, i),
                attitude: vector_at(attitude, i),
                gyro: gyro.map(|c| vector_at(c, i)),
                airspeed: airspeed.map(|c| f64_at(c, i)),
                reference: vector_at(reference, i),
                reference_rates: reference_rates.map(|c| vector_at(c, i)),
            },
        })
        .collect())
}

fn put_u64(column: &mut Vec<u8>, value: u64) {
    column.extend_from_slice(&value.to_le_bytes());
}

fn put_vector(column: &mut Vec<u8>, v: &Vector3<f64>) {
    for x in v.iter() {
        column.extend_from_slice(&x.to_le_bytes());
    }
}

fn put_matrix(column: &mut Vec<u8>, m: &Matrix3<f64>) {
    for i in 0..3 {
        for j in 0..3 {
            column.extend_from_slice(&m[(i, j)].to_le_bytes());
        }
    }
}

fn vector_column(rows: usize) -> Vec<u8> {
    Vec::with_capacity(rows * 3 * F64)
}

fn row_error(row: usize, error: Error) -> proto::FormationRowError {
    proto::FormationRowError {
        row: row as u32,
        error: Some(error.into()),
    }
}

/// The answer to `FormationOpen`: each row's last sequence, or its error.
pub fn formation_opened(outcomes: Vec<Result<u64, Error>>) -> proto::FormationOpened {
    let mut last_sequence = Vec::with_capacity(outcomes.len() * F64);
    let mut errors = Vec::new();
    for (i, outcome) in outcomes.into_iter().enumerate() {
        match outcome {
            Ok(last) => put_u64(&mut last_sequence, last),
            Err(err) => {
                put_u64(&mut last_sequence, 0);
                errors.push(row_error(i, err));
            }
        }
    }
    proto::FormationOpened {
        last_sequence,
        errors,
    }
}

/// The answer to one formation step: every column with one entry per row
/// (NaN or 0 where a row failed), the estimates when `estimates`, the
/// durable sequences when `durable` (the store keeps steps).
pub fn formation_answer(
    outcomes: Vec<Result<StepRecord, Error>>,
    estimates: bool,
    durable: bool,
) -> proto::FormationAnswer {
    let rows = outcomes.len();
    let nan = Vector3::repeat(f64::NAN);
    let mut command = vector_column(rows);
    let mut saturated = Vec::with_capacity(rows * 3);
    let mut step_index = Vec::with_capacity(rows * F64);
    let mut fault_observable = Vec::with_capacity(rows);
    let mut compute_time_ns = Vec::with_capacity(rows * F64);
    let mut durable_sequence = Vec::with_capacity(if durable { rows * F64 } else { 0 });
    let mut est = estimates.then(|| EstimateColumns::new(rows));
    let mut errors = Vec::new();
    for (i, outcome) in outcomes.into_iter().enumerate() {
        match outcome {
            Ok(record) => {
                let out = &record.output;
                put_vector(&mut command, &out.command);
                saturated.extend(out.saturated.map(u8::from));
                put_u64(&mut step_index, record.step_index);
                fault_observable.push(u8::from(out.fault_observable));
                put_u64(&mut compute_time_ns, record.compute_time_ns);
                if durable {
                    put_u64(&mut durable_sequence, record.durable_sequence.unwrap_or(0));
                }
                if let Some(est) = &mut est {
                    est.put(&record);
                }
            }
            Err(err) => {
                put_vector(&mut command, &nan);
                saturated.extend([0; 3]);
                put_u64(&mut step_index, 0);
                fault_observable.push(0);
                put_u64(&mut compute_time_ns, 0);
                if durable {
                    put_u64(&mut durable_sequence, 0);
                }
                if let Some(est) = &mut est {
                    est.put_nan();
                }
                errors.push(row_error(i, err));
            }
        }
    }
    proto::FormationAnswer {
        command,
        saturated,
        step_index,
        fault_observable,
        compute_time_ns,
        durable_sequence,
        estimates: est.map(EstimateColumns::into_proto),
        errors,
    }
}

/// With `--sync-commit`, once every row's step is committed: each stepped
/// row's durable sequence is at least its own.
pub fn formation_committed(answer: &mut proto::FormationAnswer, sequences: &[u64]) {
    // The errors are in row order.
    let mut failed = answer.errors.iter().map(|e| e.row as usize).peekable();
    for (i, chunk) in answer.durable_sequence.chunks_exact_mut(F64).enumerate() {
        if failed.next_if_eq(&i).is_some() {
            continue;
        }
        let durable = u64_at(chunk, 0).max(sequences[i]);
        chunk.copy_from_slice(&durable.to_le_bytes());
    }
}

/// The estimates columns while they are written.
struct EstimateColumns(proto::FormationEstimates);

impl EstimateColumns {
    fn new(rows: usize) -> Self {
        Self(proto::FormationEstimates {
            unsaturated_command: vector_column(rows),
            attitude: vector_column(rows),
            rates: vector_column(rows),
            sensor_fault: vector_column(rows),
            kinematic_disturbance: vector_column(rows),
            dynamic_disturbance: vector_column(rows),
            zeta1: vector_column(rows),
            zeta2: vector_column(rows),
            tracking_error: vector_column(rows),
            reference: vector_column(rows),
            effectiveness: Vec::with_capacity(rows * 9 * F64),
        })
    }

    fn put(&mut self, record: &StepRecord) {
        let out = &record.output;
        let est = &out.estimates;
        let c = &mut self.0;
        put_vector(&mut c.unsaturated_command, &out.unsaturated);
        put_vector(&mut c.attitude, &est.attitude);
        put_vector(&mut c.rates, &est.rates);
        put_vector(&mut c.sensor_fault, &est.sensor_fault);
        put_vector(&mut c.kinematic_disturbance, &est.kinematic_disturbance);
        put_vector(&mut c.dynamic_disturbance, &est.dynamic_disturbance);
        put_vector(&mut c.zeta1, &est.zeta1);
        put_vector(&mut c.zeta2, &est.zeta2);
        put_vector(&mut c.tracking_error, &out.tracking_error);
        put_vector(&mut c.reference, &out.reference);
        put_matrix(&mut c.effectiveness, &est.effectiveness);
    }

    fn put_nan(&mut self) {
        let nan = Vector3::repeat(f64::NAN);
        let c = &mut self.0;
        for column in [
            &mut c.unsaturated_command,
            &mut c.attitude,
            &mut c.rates,
            &mut c.sensor_fault,
            &mut c.kinematic_disturbance,
            &mut c.dynamic_disturbance,
            &mut c.zeta1,
            &mut c.zeta2,
            &mut c.tracking_error,
            &mut c.reference,
        ] {
            put_vector(column, &nan);
        }
        put_matrix(&mut c.effectiveness, &Matrix3::repeat(f64::NAN));
    }

    fn into_proto(self) -> proto::FormationEstimates {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A step of `rows` rows with every column whole, each number its index.
    fn whole(rows: usize) -> proto::FormationStep {
        let numbers = |width: usize| -> Vec<u8> {
            (0..rows * width)
                .flat_map(|i| (i as f64 + 0.5).to_le_bytes())
                .collect()
        };
        proto::FormationStep {
            sequence: (1..=rows as u64).flat_map(u64::to_le_bytes).collect(),
            previous_sequence: Vec::new(),
            dt: numbers(1),
            attitude: numbers(3),
            gyro: numbers(3),
            airspeed: numbers(1),
            reference: numbers(3),
            reference_rates: Vec::new(),
        }
    }

    fn columns(step: &mut proto::FormationStep) -> [(&'static str, bool, &mut Vec<u8>); 8] {
        [
            ("sequence", false, &mut step.sequence),
            ("previous_sequence", true, &mut step.previous_sequence),
            ("dt", false, &mut step.dt),
            ("attitude", false, &mut step.attitude),
            ("gyro", true, &mut step.gyro),
            ("airspeed", true, &mut step.airspeed),
            ("reference", false, &mut step.reference),
            ("reference_rates", true, &mut step.reference_rates),
        ]
    }

    #[test]
    fn rows_read_each_column_in_row_order() {
        let rows = formation_rows(&whole(3), 3).unwrap();
        assert_eq!(rows.len(), 3);
        assert_eq!(rows[2].sequence, 3);
        assert_eq!(rows[2].previous_sequence, 0);
        assert_eq!(rows[1].input.dt, 1.5);
        assert_eq!(rows[1].input.attitude, Vector3::new(3.5, 4.5, 5.5));
        assert_eq!(rows[2].input.gyro, Some(Vector3::new(6.5, 7.5, 8.5)));
        assert_eq!(rows[0].input.reference_rates, None);
    }

    #[test]
    fn a_column_of_any_wrong_length_is_named_and_an_empty_optional_one_is_absent() {
        for rows in [1, 4] {
            for target in 0..8 {
                for len in [0, 1, 7, 8, 23, 24, 25, 8 * rows - 1, 24 * rows + 8] {
                    let mut step = whole(rows);
                    let (name, optional, expected) = {
                        let mut all = columns(&mut step);
                        let (name, optional, column) = &mut all[target];
                        let width = if column.is_empty() {
                            if matches!(*name, "previous_sequence") {
                                1
                            } else {
                                3
                            }
                        } else {
                            column.len() / (8 * rows)
                        };
                        column.resize(len, 0);
                        (*name, *optional, 8 * width * rows)
                    };
                    let fine = len == expected || (len == 0 && optional);
                    match formation_rows(&step, rows) {
                        Ok(decoded) => {
                            assert!(fine, "{name} of {len} bytes for {rows} rows was taken");
                            assert_eq!(decoded.len(), rows);
                        }
                        Err(Error::InvalidArgument(violations)) => {
                            assert!(!fine, "{name} of {len} bytes for {rows} rows was refused");
                            let fields: Vec<_> =
                                violations.iter().map(|v| v.field.as_str()).collect();
                            assert_eq!(fields, [format!("step.{name}")]);
                        }
                        Err(other) => panic!("{other:?}"),
                    }
                }
            }
        }
    }

    #[test]
    fn a_committed_answer_is_durable_to_each_stepped_rows_sequence() {
        let mut answer = proto::FormationAnswer {
            durable_sequence: [5u64, 0, 9]
                .into_iter()
                .flat_map(u64::to_le_bytes)
                .collect(),
            errors: vec![proto::FormationRowError {
                row: 1,
                error: None,
            }],
            ..Default::default()
        };
        formation_committed(&mut answer, &[7, 8, 3]);
        let durable: Vec<u64> = answer
            .durable_sequence
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(durable, [7, 0, 9]);
    }
}
