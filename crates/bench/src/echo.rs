//! The transport floor: an `EchoService` that answers every step with a
//! canned `StepResponse` of the size the control service answers, with no
//! control work. The templates are real responses taken from the control
//! server in the same run, one per response view, so the bytes on the wire
//! match whichever view a batch asks for. A formation is answered with
//! columns of one record repeated: its columns have fixed widths, so the
//! bytes are as many as the control service's.

use std::pin::Pin;
use std::sync::Arc;

use futures_util::{Stream, StreamExt};
use tonic::{Request, Response, Status, Streaming};

use skyhold_proto::bench::v1::echo_service_server::EchoService;
use skyhold_proto::bench::v1::{
    EchoBatchRequest, EchoBatchResponse, EchoBatchStreamRequest, EchoBatchStreamResponse,
    EchoFormationRequest, EchoFormationResponse, EchoRequest, EchoResponse, EchoStreamRequest,
    EchoStreamResponse,
};
use skyhold_proto::{
    FormationOpened, StepFormationResponse, step_formation_request, step_formation_response,
};
use skyhold_proto::{
    ResponseView, StepBatchRequest, StepBatchResponse, StepBatchResult, StepBatchStreamResponse,
    StepRequest, StepResponse, StepStreamResponse, step_batch_result, step_stream_response,
};
use skyhold_server::service::convert::{formation_answer, formation_rows, step_input};
use skyhold_server::session::StepRecord;

/// The control server's answer to the same step in each view, and a step
/// record for the formation's rows.
#[derive(Debug, Clone)]
pub struct Templates {
    pub full: StepResponse,
    pub commands: StepResponse,
    pub formation: StepRecord,
}

/// A composite controller's record of `step`, durable when the control
/// server keeps steps (its answers then carry a durable column).
pub fn formation_record(step: &StepRequest, durable: bool) -> StepRecord {
    use skyhold_control::{Controller, ControllerKind, preset};
    let config = preset(ControllerKind::Composite, "default").expect("the default preset");
    let mut controller = Controller::new(&config).expect("the default preset is valid");
    let input = step_input(step).expect("a bench step converts");
    StepRecord {
        sequence: step.sequence,
        step_index: step.sequence,
        output: controller.step(&input).expect("a bench step is valid"),
        compute_time_ns: 1234,
        durable_sequence: durable.then_some(step.sequence),
    }
}

/// Answers each step with the template of the view asked for, renamed to
/// the step's session and sequence.
#[derive(Debug, Clone)]
pub struct Echo {
    templates: Arc<Templates>,
}

impl Echo {
    pub fn new(templates: Templates) -> Self {
        Self {
            templates: Arc::new(templates),
        }
    }

    /// The canned answer to one step: the same work a real answer needs apart
    /// from the controller (one owned session id, one message built).
    pub fn answer(&self, step: &StepRequest, view: ResponseView) -> StepResponse {
        let template = match view {
            ResponseView::Commands => &self.templates.commands,
            ResponseView::Full | ResponseView::Unspecified => &self.templates.full,
        };
        let mut response = template.clone();
        response.session_id.clone_from(&step.session_id);
        response.sequence = step.sequence;
        response.step_index = step.sequence;
        response
    }

    fn answer_batch(&self, batch: &StepBatchRequest) -> Result<StepBatchResponse, Status> {
        let view = ResponseView::try_from(batch.view)
            .map_err(|_| Status::invalid_argument(format!("view: unknown value {}", batch.view)))?;
        Ok(StepBatchResponse {
            results: batch
                .steps
                .iter()
                .map(|step| StepBatchResult {
                    result: Some(step_batch_result::Result::Step(self.answer(step, view))),
                })
                .collect(),
        })
    }

    /// One formation message: the open remembered, a step's columns decoded
    /// as the control service does and answered with `rows` copies of the
    /// template record. Without estimates only, as the bench runs it.
    fn answer_formation(
        &self,
        rows: &mut Option<usize>,
        item: Result<EchoFormationRequest, Status>,
    ) -> Result<EchoFormationResponse, Status> {
        use step_formation_request::Message as In;
        use step_formation_response::Message as Out;
        let message = item?
            .step
            .and_then(|s| s.message)
            .ok_or_else(|| missing("step.message"))?;
        let answer = match (message, *rows) {
            (In::Open(open), None) => {
                if open.estimates {
                    return Err(Status::invalid_argument(
                        "open.estimates: the echo floor answers formations without estimates",
                    ));
                }
                *rows = Some(open.session_ids.len());
                Out::Opened(FormationOpened {
                    last_sequence: vec![0; 8 * open.session_ids.len()],
                    errors: Vec::new(),
                })
            }
            (In::Step(step), Some(n)) => {
                let decoded = formation_rows(&step, n).map_err(Status::from)?;
                let template = self.templates.formation;
                let outcomes = decoded
                    .iter()
                    .map(|row| {
                        Ok(StepRecord {
                            sequence: row.sequence,
                            step_index: row.sequence,
                            ..template
                        })
                    })
                    .collect();
                Out::Step(formation_answer(
                    outcomes,
                    false,
                    template.durable_sequence.is_some(),
                ))
            }
            (In::Open(_), Some(_)) | (In::Step(_), None) => {
                return Err(Status::invalid_argument(
                    "open: a formation stream opens once, with its first message",
                ));
            }
        };
        Ok(EchoFormationResponse {
            step: Some(StepFormationResponse {
                message: Some(answer),
            }),
        })
    }
}

fn missing(field: &str) -> Status {
    Status::invalid_argument(format!("{field}: required"))
}

type Responses<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send + 'static>>;

#[tonic::async_trait]
impl EchoService for Echo {
    async fn echo(&self, request: Request<EchoRequest>) -> Result<Response<EchoResponse>, Status> {
        let step = request.into_inner().step.ok_or_else(|| missing("step"))?;
        Ok(Response::new(EchoResponse {
            step: Some(self.answer(&step, ResponseView::Full)),
        }))
    }

    type EchoStreamStream = Responses<EchoStreamResponse>;

    /// Answers in the stream's own task (no extra hop), the cheapest a
    /// lockstep stream can be served.
    async fn echo_stream(
        &self,
        request: Request<Streaming<EchoStreamRequest>>,
    ) -> Result<Response<Self::EchoStreamStream>, Status> {
        let echo = self.clone();
        let responses = request.into_inner().map(move |item| {
            let step = item?
                .step
                .and_then(|s| s.step)
                .ok_or_else(|| missing("step.step"))?;
            let answer = step_stream_response::Result::Step(echo.answer(&step, ResponseView::Full));
            Ok(EchoStreamResponse {
                step: Some(StepStreamResponse {
                    result: Some(answer),
                }),
            })
        });
        Ok(Response::new(Box::pin(responses)))
    }

    async fn echo_batch(
        &self,
        request: Request<EchoBatchRequest>,
    ) -> Result<Response<EchoBatchResponse>, Status> {
        let batch = request.into_inner().batch.ok_or_else(|| missing("batch"))?;
        Ok(Response::new(EchoBatchResponse {
            batch: Some(self.answer_batch(&batch)?),
        }))
    }

    type EchoBatchStreamStream = Responses<EchoBatchStreamResponse>;

    async fn echo_batch_stream(
        &self,
        request: Request<Streaming<EchoBatchStreamRequest>>,
    ) -> Result<Response<Self::EchoBatchStreamStream>, Status> {
        let echo = self.clone();
        let responses = request.into_inner().map(move |item| {
            let batch = item?
                .batch
                .and_then(|b| b.batch)
                .ok_or_else(|| missing("batch.batch"))?;
            let answer = StepBatchStreamResponse {
                batch: Some(echo.answer_batch(&batch)?),
            };
            Ok(EchoBatchStreamResponse {
                batch: Some(answer),
            })
        });
        Ok(Response::new(Box::pin(responses)))
    }

    type EchoFormationStream = Responses<EchoFormationResponse>;

    async fn echo_formation(
        &self,
        request: Request<Streaming<EchoFormationRequest>>,
    ) -> Result<Response<Self::EchoFormationStream>, Status> {
        let echo = self.clone();
        let mut rows = None;
        let responses = request
            .into_inner()
            .map(move |item| echo.answer_formation(&mut rows, item));
        Ok(Response::new(Box::pin(responses)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::workload::SessionFeed;
    use prost::Message;
    use skyhold_proto::Estimates;

    fn templates() -> Templates {
        let commands = StepResponse {
            session_id: "bench-9".into(),
            sequence: 7,
            step_index: 7,
            compute_time_ns: 1234,
            fault_observable: true,
            ..Default::default()
        };
        let step = SessionFeed::new("bench-9".into(), 0.001, 0).next_step();
        Templates {
            full: StepResponse {
                estimates: Some(Estimates::default()),
                ..commands.clone()
            },
            commands,
            formation: formation_record(&step, true),
        }
    }

    #[test]
    fn the_answer_has_the_template_size_for_the_same_session_id() {
        let mut feed = SessionFeed::new("bench-0".into(), 0.001, 0);
        let step = feed.next_step();
        let templates = templates();
        let echo = Echo::new(templates.clone());
        for (view, template) in [
            (ResponseView::Full, &templates.full),
            (ResponseView::Commands, &templates.commands),
        ] {
            let answer = echo.answer(&step, view);
            assert_eq!(answer.session_id, "bench-0");
            assert_eq!((answer.sequence, answer.step_index), (1, 1));
            assert_eq!(answer.estimates.is_some(), view == ResponseView::Full);
            assert_eq!(answer.encoded_len(), template.encoded_len());
        }
    }

    #[test]
    fn a_batch_is_answered_in_its_view() {
        let mut feed = SessionFeed::new("bench-0".into(), 0.001, 0);
        let echo = Echo::new(templates());
        let mut has_estimates = |view: i32| {
            let batch = StepBatchRequest {
                steps: vec![feed.next_step()],
                view,
            };
            echo.answer_batch(&batch)
                .map(|b| match &b.results[0].result {
                    Some(step_batch_result::Result::Step(s)) => s.estimates.is_some(),
                    other => panic!("expected a step, got {other:?}"),
                })
        };
        assert!(has_estimates(ResponseView::Unspecified as i32).unwrap());
        assert!(has_estimates(ResponseView::Full as i32).unwrap());
        assert!(!has_estimates(ResponseView::Commands as i32).unwrap());
        assert!(has_estimates(9).is_err());
    }
}
