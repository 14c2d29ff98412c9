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
    let error = shortened(&proto::StepError {
        code: i32::MAX,
        message: "x".repeat(SHORT_ERROR_BYTES * 2),
        field_violations: Vec::new(),
        retry_delay: Some(prost_types::Duration {
            seconds: i64::MAX,
            nanos: 999_999_999,
        }),
    })
    .encoded_len();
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

/// Shrinks an answer that exceeds `limit` by putting its largest errors in
/// their short form (an error changed no session, so nothing is lost). A
/// batch admitted by `batch_answer_bound` always fits afterwards.
pub fn fit_batch_answer(answer: &mut proto::StepBatchResponse, limit: usize, streamed: bool) {
    use proto::step_batch_result::Result as Item;
    let is_error = |r: &proto::StepBatchResult| matches!(r.result, Some(Item::Error(_)));
    // Without errors the answer is within its bound, which fits.
    if !answer.results.iter().any(is_error) {
        return;
    }
    let size = |a: &proto::StepBatchResponse| {
        let len = a.encoded_len();
        if streamed { field(len) } else { len }
    };
    if size(answer) <= limit {
        return;
    }
    let mut errors: Vec<(usize, usize)> = answer
        .results
        .iter()
        .enumerate()
        .filter_map(|(i, r)| match &r.result {
            Some(Item::Error(e)) => Some((e.encoded_len(), i)),
            _ => None,
        })
        .collect();
    errors.sort_unstable_by(|a, b| b.cmp(a));
    let mut excess = size(answer) - limit;
    for (len, i) in errors {
        if let Some(Item::Error(e)) = &mut answer.results[i].result {
            *e = shortened(e);
            excess = excess.saturating_sub(len.saturating_sub(e.encoded_len()));
        }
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
}
