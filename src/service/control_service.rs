//! `skyhold.v1.ControlService`: each RPC converts its request, calls the
//! session store and converts the answer back. No control logic lives here.

use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::sync::Arc;

use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};
use tracing::{Instrument, debug_span, info_span};

use super::convert::{self, effective_config, kind_from_proto, prefix_fields};
use crate::control::{StepInput, preset};
use crate::proto::control_service_server::ControlService as ControlServiceRpc;
use crate::proto::{self, step_batch_result, step_stream_response};
use crate::session::{SessionStore, StepRecord, id_violation};
use crate::{Error, FieldViolation};

/// Responses a stream may hold while its client is slow to read them. A full
/// buffer stops reading requests, so a stream never queues unbounded work.
const STREAM_BUFFER: usize = 64;

/// Most steps in one batch: enough for a large swarm, small enough that one
/// request cannot hold the session locks for long.
pub const MAX_BATCH_STEPS: usize = 10_000;

#[derive(Clone)]
pub struct ControlService {
    store: Arc<SessionStore>,
}

impl ControlService {
    pub fn new(store: Arc<SessionStore>) -> Self {
        Self { store }
    }

    fn step_one(&self, req: &proto::StepRequest) -> Result<StepRecord, Error> {
        let input = StepInput::try_from(req)?;
        self.store.step(&req.session_id, req.sequence, &input)
    }

    fn step_stream_item(&self, item: proto::StepStreamRequest) -> proto::StepStreamResponse {
        use step_stream_response::Result as Item;
        let result = match item.step {
            None => Item::Error(Error::invalid("step", "required").into()),
            Some(req) => {
                let _span = debug_span!("step", session_id = %req.session_id).entered();
                match self.step_one(&req) {
                    Ok(record) => Item::Step(convert::step_response(req.session_id, &record)),
                    Err(err) => Item::Error(err.into()),
                }
            }
        };
        proto::StepStreamResponse {
            result: Some(result),
        }
    }

    /// Steps every session of a batch, in request order, and answers each in
    /// the batch's view. A session named twice is stepped once: its later
    /// occurrences are answered with an INVALID_ARGUMENT error and change
    /// nothing. A batch that is too large or names an unknown view is
    /// refused whole, before any session is stepped.
    fn step_batch(
        &self,
        batch: proto::StepBatchRequest,
    ) -> Result<proto::StepBatchResponse, Error> {
        use step_batch_result::Result as Item;
        let mut violations = Vec::new();
        if batch.steps.len() > MAX_BATCH_STEPS {
            violations.push(FieldViolation::new(
                "steps",
                format!(
                    "{} steps; a batch holds at most {MAX_BATCH_STEPS}",
                    batch.steps.len()
                ),
            ));
        }
        let view = match convert::response_view(batch.view) {
            Ok(view) => view,
            Err(violation) => {
                violations.push(violation);
                proto::ResponseView::Full
            }
        };
        if !violations.is_empty() {
            return Err(Error::InvalidArgument(violations));
        }
        let first_of = {
            let mut first: HashMap<&str, usize> = HashMap::with_capacity(batch.steps.len());
            batch
                .steps
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    if s.session_id.is_empty() {
                        return None;
                    }
                    match first.entry(&s.session_id) {
                        Entry::Occupied(e) => Some(*e.get()),
                        Entry::Vacant(e) => {
                            e.insert(i);
                            None
                        }
                    }
                })
                .collect::<Vec<_>>()
        };
        let results = batch
            .steps
            .into_iter()
            .zip(first_of)
            .enumerate()
            .map(|(i, (req, first))| {
                let outcome = match first {
                    Some(j) => Err(Error::invalid(
                        "session_id",
                        format!("the session is already stepped by steps[{j}] of this batch"),
                    )),
                    None => self.step_one(&req),
                };
                let result = match outcome {
                    Ok(record) => Item::Step(convert::render_step(req.session_id, &record, view)),
                    Err(err) => Item::Error(prefix_fields(err, &format!("steps[{i}]")).into()),
                };
                proto::StepBatchResult {
                    result: Some(result),
                }
            })
            .collect();
        Ok(proto::StepBatchResponse { results })
    }
}

/// Reads requests and answers each in order through a bounded channel, on a
/// task of its own so the stream keeps going while the handler has returned.
/// An `Err` answer ends the stream with that status.
fn spawn_lockstep<Req, Resp>(
    mut inbound: Streaming<Req>,
    span: tracing::Span,
    mut answer: impl FnMut(Req) -> Result<Resp, Status> + Send + 'static,
) -> ReceiverStream<Result<Resp, Status>>
where
    Req: Send + 'static,
    Resp: Send + 'static,
{
    let (tx, rx) = mpsc::channel(STREAM_BUFFER);
    tokio::spawn(
        async move {
            loop {
                match inbound.message().await {
                    Ok(Some(req)) => {
                        let answer = answer(req);
                        let last = answer.is_err();
                        if tx.send(answer).await.is_err() || last {
                            break;
                        }
                    }
                    Ok(None) => break,
                    Err(status) => {
                        tracing::debug!(%status, "stream ended by the client");
                        break;
                    }
                }
            }
        }
        .instrument(span),
    );
    ReceiverStream::new(rx)
}

#[tonic::async_trait]
impl ControlServiceRpc for ControlService {
    async fn create_session(
        &self,
        request: Request<proto::CreateSessionRequest>,
    ) -> Result<Response<proto::CreateSessionResponse>, Status> {
        let req = request.into_inner();
        let span = info_span!("CreateSession", session_id = %req.session_id);
        let _entered = span.enter();
        let mut violations: Vec<FieldViolation> = Vec::new();
        if !req.session_id.is_empty() {
            violations.extend(id_violation("session_id", &req.session_id));
        }
        let preset_name = if req.preset.is_empty() {
            "default".to_owned()
        } else {
            req.preset
        };
        let config = match kind_from_proto(req.kind) {
            Err(v) => {
                violations.push(v);
                None
            }
            Ok(kind) => match preset(kind, &preset_name) {
                Err(Error::InvalidArgument(v)) => {
                    violations.extend(v);
                    None
                }
                Err(other) => return Err(other.into()),
                Ok(base) => match effective_config(kind, base, req.config.as_ref()) {
                    Ok(config) => Some(config),
                    Err(v) => {
                        violations.extend(v);
                        None
                    }
                },
            },
        };
        let config = match config {
            Some(config) if violations.is_empty() => config,
            _ => return Err(Error::InvalidArgument(violations).into()),
        };
        let summary = self.store.create(req.session_id, preset_name, &config)?;
        tracing::info!(session_id = %summary.id, kind = ?summary.kind, "session created");
        Ok(Response::new(proto::CreateSessionResponse {
            session: Some(convert::session_info(summary)),
        }))
    }

    async fn get_session(
        &self,
        request: Request<proto::GetSessionRequest>,
    ) -> Result<Response<proto::GetSessionResponse>, Status> {
        let req = request.into_inner();
        let _span = debug_span!("GetSession", session_id = %req.session_id).entered();
        let summary = self.store.get(&req.session_id)?;
        Ok(Response::new(proto::GetSessionResponse {
            session: Some(convert::session_info(summary)),
        }))
    }

    async fn list_sessions(
        &self,
        request: Request<proto::ListSessionsRequest>,
    ) -> Result<Response<proto::ListSessionsResponse>, Status> {
        let req = request.into_inner();
        let _span = debug_span!("ListSessions", page_token = %req.page_token).entered();
        let page = self.store.list(req.page_size as usize, &req.page_token)?;
        Ok(Response::new(proto::ListSessionsResponse {
            sessions: page
                .sessions
                .into_iter()
                .map(convert::session_info)
                .collect(),
            next_page_token: page.next_page_token,
            total_sessions: page.total as u64,
        }))
    }

    async fn reset_session(
        &self,
        request: Request<proto::ResetSessionRequest>,
    ) -> Result<Response<proto::ResetSessionResponse>, Status> {
        let req = request.into_inner();
        let _span = info_span!("ResetSession", session_id = %req.session_id).entered();
        let summary = self.store.reset(&req.session_id)?;
        Ok(Response::new(proto::ResetSessionResponse {
            session: Some(convert::session_info(summary)),
        }))
    }

    async fn delete_session(
        &self,
        request: Request<proto::DeleteSessionRequest>,
    ) -> Result<Response<proto::DeleteSessionResponse>, Status> {
        let req = request.into_inner();
        let _span = info_span!("DeleteSession", session_id = %req.session_id).entered();
        self.store.delete(&req.session_id)?;
        tracing::info!("session deleted");
        Ok(Response::new(proto::DeleteSessionResponse {}))
    }

    async fn step(
        &self,
        request: Request<proto::StepRequest>,
    ) -> Result<Response<proto::StepResponse>, Status> {
        let req = request.into_inner();
        let _span = debug_span!("Step", session_id = %req.session_id).entered();
        let record = self.step_one(&req)?;
        Ok(Response::new(convert::step_response(
            req.session_id,
            &record,
        )))
    }

    type StepStreamStream = ReceiverStream<Result<proto::StepStreamResponse, Status>>;

    async fn step_stream(
        &self,
        request: Request<Streaming<proto::StepStreamRequest>>,
    ) -> Result<Response<Self::StepStreamStream>, Status> {
        let service = self.clone();
        let span = info_span!("StepStream");
        let stream = spawn_lockstep(request.into_inner(), span, move |item| {
            Ok(service.step_stream_item(item))
        });
        Ok(Response::new(stream))
    }

    async fn step_batch(
        &self,
        request: Request<proto::StepBatchRequest>,
    ) -> Result<Response<proto::StepBatchResponse>, Status> {
        let batch = request.into_inner();
        let _span = debug_span!("StepBatch", steps = batch.steps.len()).entered();
        Ok(Response::new(self.step_batch(batch)?))
    }

    type StepBatchStreamStream = ReceiverStream<Result<proto::StepBatchStreamResponse, Status>>;

    async fn step_batch_stream(
        &self,
        request: Request<Streaming<proto::StepBatchStreamRequest>>,
    ) -> Result<Response<Self::StepBatchStreamStream>, Status> {
        let service = self.clone();
        let span = info_span!("StepBatchStream");
        let stream = spawn_lockstep(
            request.into_inner(),
            span,
            move |item: proto::StepBatchStreamRequest| {
                let batch = item.batch.unwrap_or_default();
                Ok(proto::StepBatchStreamResponse {
                    batch: Some(
                        service
                            .step_batch(batch)
                            .map_err(|e| Status::from(prefix_fields(e, "batch")))?,
                    ),
                })
            },
        );
        Ok(Response::new(stream))
    }
}
