//! How large the answer to a batch can get, from its request alone.
//!
//! A step's answer is at most its widest `StepResponse` in the batch's view
//! (every number non-zero and every integer at its largest, so that no
//! field is left out and every varint is ten bytes), or, for an error, the
//! short form a batch falls back to when its answer must shrink
//! (`status::shortened`). The bound is the sum over the steps, so a batch
//! whose bound fits is always answered whole: steps taken are never lost
//! to an answer too large to send.

use nalgebra::{Matrix3, Vector3};
use prost::Message;
use prost::encoding::encoded_len_varint;

use skyhold_control::{Estimates, StepOutput};
use skyhold_proto as proto;

use super::step::render_step;
use crate::service::status::{SHORT_ERROR_BYTES, shortened};
use crate::session::StepRecord;

/// A record whose response in any view is the largest one can be.
fn widest_record() -> StepRecord {
    let v = Vector3::repeat(1.0);
    StepRecord {
        sequence: u64::MAX,
        step_index: u64::MAX,
        output: StepOutput {
            command: v,
            unsaturated: v,
            saturated: [true; 3],
            estimates: Estimates {
                attitude: v,
                rates: v,
                sensor_fault: v,
                kinematic_disturbance: v,
                dynamic_disturbance: v,
                zeta1: v,
                zeta2: v,
                effectiveness: Matrix3::repeat(1.0),
            },
            fault_observable: true,
            tracking_error: v,
            reference: v,
        },
        compute_time_ns: u64::MAX,
        durable_sequence: Some(u64::MAX),
    }
}

/// Bytes of a length-delimited field of `len` bytes (tag and length).
fn field(len: usize) -> usize {
    1 + encoded_len_varint(len as u64) + len
}

/// The most bytes the answer to `steps` in `view` can take; `streamed`
/// counts the `StepBatchStreamResponse` around it.
pub fn batch_answer_bound(
    steps: &[proto::StepRequest],
    view: proto::ResponseView,
    streamed: bool,
) -> usize {
    let widest = render_step(String::new(), &widest_record(), view).encoded_len();
    let error = widest_short_error();
    let answer: usize = steps
        .iter()
        .map(|step| {
            let id = match step.session_id.len() {
                0 => 0,
                n => field(n),
            };
            // One `StepBatchResult` (its oneof case), as one `results` entry.
            field(field(widest + id).max(field(error)))
        })
        .sum();
    if streamed { field(answer) } else { answer }
}

/// The short form of the widest error an answer can carry.
fn widest_short_error() -> usize {
    shortened(&proto::StepError {
        code: i32::MAX,
        message: "x".repeat(SHORT_ERROR_BYTES * 2),
        field_violations: Vec::new(),
        retry_delay: Some(prost_types::Duration {
            seconds: i64::MAX,
            nanos: 999_999_999,
        }),
    })
    .encoded_len()
}

/// Shrinks an answer that exceeds `limit` by putting its largest errors in
/// their short form (an error changed no session, so nothing is lost). A
/// batch admitted by `batch_answer_bound` always fits afterwards.
pub fn fit_batch_answer(answer: &mut proto::StepBatchResponse, limit: usize, streamed: bool) {
    use proto::step_batch_result::Result as Item;
    // Without errors the answer is within its bound, which fits.
    if !answer
        .results
        .iter()
        .any(|r| matches!(r.result, Some(Item::Error(_))))
    {
        return;
    }
    let len = answer.encoded_len();
    let size = if streamed { field(len) } else { len };
    let errors = answer
        .results
        .iter_mut()
        .filter_map(|r| match &mut r.result {
            Some(Item::Error(e)) => Some(e),
            _ => None,
        });
    shorten_errors(errors, size.saturating_sub(limit));
}

/// The most bytes the `StepFormationResponse` answering one step of a
/// formation of `rows` sessions can take: every column whole, the
/// estimates when asked, the durable sequences when kept, and an error
/// (in its short form) for every row.
pub fn formation_answer_bound(rows: usize, estimates: bool, durable: bool) -> usize {
    let vectors = field(rows * 24);
    let mut answer = vectors // command
        + field(rows * 3) // saturated
        + field(rows * 8) // step_index
        + field(rows) // fault_observable
        + field(rows * 8); // compute_time_ns
    if durable {
        answer += field(rows * 8);
    }
    if estimates {
        answer += field(10 * vectors + field(rows * 72));
    }
    // FormationRowError: the row (a varint of at most 5 bytes) and the error.
    let row_error = field(1 + 5 + field(widest_short_error()));
    answer += rows * row_error;
    field(answer)
}

/// As `fit_batch_answer`, for a formation's answer.
pub fn fit_formation_answer(answer: &mut proto::FormationAnswer, limit: usize) {
    if answer.errors.is_empty() {
        return;
    }
    let size = field(answer.encoded_len());
    let errors = answer.errors.iter_mut().filter_map(|e| e.error.as_mut());
    shorten_errors(errors, size.saturating_sub(limit));
}

/// Puts the largest of `errors` in their short form until `excess` bytes are saved.
fn shorten_errors<'a>(errors: impl Iterator<Item = &'a mut proto::StepError>, excess: usize) {
    if excess == 0 {
        return;
    }
    let mut errors: Vec<(usize, &mut proto::StepError)> =
        errors.map(|e| (e.encoded_len(), e)).collect();
    errors.sort_unstable_by_key(|e| std::cmp::Reverse(e.0));
    let mut excess = excess;
    for (len, e) in errors {
        *e = shortened(e);
        excess = excess.saturating_sub(len.saturating_sub(e.encoded_len()));
        if excess == 0 {
            break;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(id: &str) -> proto::StepRequest {
        proto::StepRequest {
            session_id: id.into(),
            ..Default::default()
        }
    }

    #[test]
    fn the_bound_covers_the_widest_answers_and_errors() {
        for view in [proto::ResponseView::Full, proto::ResponseView::Commands] {
            for id in ["", "a", &"x".repeat(128)] {
                let steps = vec![request(id); 3];
                let widest = proto::StepBatchResponse {
                    results: (0..3)
                        .map(|_| proto::StepBatchResult {
                            result: Some(proto::step_batch_result::Result::Step(render_step(
                                id.into(),
                                &widest_record(),
                                view,
                            ))),
                        })
                        .collect(),
                };
                assert!(widest.encoded_len() <= batch_answer_bound(&steps, view, false));
                let streamed = proto::StepBatchStreamResponse {
                    batch: Some(widest),
                };
                assert!(streamed.encoded_len() <= batch_answer_bound(&steps, view, true));
            }
        }
    }

    #[test]
    fn an_answer_too_large_keeps_its_steps_and_shortens_its_errors() {
        use proto::step_batch_result::Result as Item;
        let big_error = proto::StepError {
            code: 3,
            message: "m".repeat(900),
            field_violations: vec![
                proto::FieldViolation {
                    field: "f".repeat(100),
                    description: "d".repeat(100),
                };
                4
            ],
            retry_delay: None,
        };
        let steps: Vec<_> = (0..20).map(|i| request(&format!("s{i}"))).collect();
        let mut answer = proto::StepBatchResponse {
            results: (0..20)
                .map(|i| proto::StepBatchResult {
                    result: Some(if i % 2 == 0 {
                        Item::Error(big_error.clone())
                    } else {
                        Item::Step(render_step(
                            format!("s{i}"),
                            &widest_record(),
                            proto::ResponseView::Full,
                        ))
                    }),
                })
                .collect(),
        };
        let limit = batch_answer_bound(&steps, proto::ResponseView::Full, false);
        assert!(answer.encoded_len() > limit);
        fit_batch_answer(&mut answer, limit, false);
        assert!(answer.encoded_len() <= limit);
        let steps_kept = answer
            .results
            .iter()
            .filter(|r| matches!(r.result, Some(Item::Step(_))))
            .count();
        assert_eq!(steps_kept, 10);
    }

    #[test]
    fn the_formation_bound_covers_whole_columns_and_an_error_per_row() {
        use crate::error::Error;
        use crate::service::convert::formation_answer;
        let big = || Err(Error::invalid("f".repeat(300), "d".repeat(2000)));
        for rows in [1, 7, 300] {
            for estimates in [false, true] {
                for durable in [false, true] {
                    let bound = formation_answer_bound(rows, estimates, durable);
                    let stepped = formation_answer(
                        (0..rows).map(|_| Ok(widest_record())).collect(),
                        estimates,
                        durable,
                    );
                    let wrapped = |answer: proto::FormationAnswer| proto::StepFormationResponse {
                        message: Some(proto::step_formation_response::Message::Step(answer)),
                    };
                    assert!(wrapped(stepped).encoded_len() <= bound);
                    let mut failed =
                        formation_answer((0..rows).map(|_| big()).collect(), estimates, durable);
                    fit_formation_answer(&mut failed, bound);
                    assert!(
                        wrapped(failed).encoded_len() <= bound,
                        "{rows} {estimates} {durable}"
                    );
                }
            }
        }
    }
}
