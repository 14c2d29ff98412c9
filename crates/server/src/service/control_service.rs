//! `skyhold.v1.ControlService`: each RPC converts its request, calls the
//! session layer and converts the answer back. No rule about sessions lives
//! here (see `session`).

use std::sync::Arc;

use skyhold_proto::control_service_server::ControlService as ControlServiceRpc;
use skyhold_proto::{self as proto, step_batch_result, step_stream_response};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};
use tracing::{Instrument, Span, debug_span};

use super::auth::caller_of;
use super::convert::{self, kind_from_proto, overlay, step_input};
use super::status::stream_read_error;
use super::telemetry::record_session_id;
use crate::error::Error;
use crate::session::{
    AnswerSize, BatchStep, Caller, Formation, NewSession, SessionStore, StepRecord,
};

/// Responses a stream may hold while its client is slow to read them. A full
/// buffer stops reading requests, so a stream never queues unbounded work.
const STREAM_BUFFER: usize = 64;

#[derive(Clone)]
pub struct ControlService {
    store: Arc<SessionStore>,
    /// `--max-message-size`: the largest answer the transport will send.
    max_message_size: usize,
}

impl ControlService {
    pub fn new(store: Arc<SessionStore>, max_message_size: usize) -> Self {
        Self {
            store,
            max_message_size,
        }
    }

    fn step_one(&self, caller: &Caller, req: &proto::StepRequest) -> Result<StepRecord, Error> {
        self.store.step(
            caller,
            &req.session_id,
            req.sequence,
            req.previous_sequence,
            step_input(req),
        )
    }

    /// With `--sync-commit`, what an answer waits for: every step taken so
    /// far committed.
    fn sync_commit(&self) -> Option<impl Future<Output = ()> + Send + 'static + use<>> {
        self.store.sync_commit().then(|| self.store.settle())
    }

    fn step_stream_item(
        &self,
        caller: &Caller,
        item: proto::StepStreamRequest,
    ) -> proto::StepStreamResponse {
        use step_stream_response::Result as Item;
        let result = match item.step {
            None => Item::Error(Error::invalid("step", "required").into()),
            Some(req) => {
                let _span = debug_span!("step", session_id = %req.session_id).entered();
                match self.step_one(caller, &req) {
                    Ok(record) => Item::Step(convert::step_response(req.session_id, &record)),
                    Err(err) => Item::Error(err.into()),
                }
            }
        };
        proto::StepStreamResponse {
            result: Some(result),
        }
    }

    /// Converts a batch, has the session layer step it and answers every
    /// step in the batch's view; `streamed` when the answer goes inside a
    /// `StepBatchStreamResponse`.
    fn step_batch(
        &self,
        caller: &Caller,
        batch: proto::StepBatchRequest,
        streamed: bool,
    ) -> Result<proto::StepBatchResponse, Error> {
        use step_batch_result::Result as Item;
        let (view, violations) = match convert::response_view(batch.view) {
            Ok(view) => (view, Vec::new()),
            Err(violation) => (proto::ResponseView::Full, vec![violation]),
        };
        let steps = batch
            .steps
            .iter()
            .map(|req| BatchStep {
                session_id: &req.session_id,
                sequence: req.sequence,
                previous_sequence: req.previous_sequence,
                input: step_input(req),
            })
            .collect();
        let answer = AnswerSize {
            bound: convert::batch_answer_bound(&batch.steps, view, streamed),
            limit: self.max_message_size,
        };
        let outcomes = self.store.step_batch(caller, steps, violations, answer)?;
        let results = batch
            .steps
            .into_iter()
            .zip(outcomes)
            .map(|(req, outcome)| proto::StepBatchResult {
                result: Some(match outcome {
                    Ok(record) => Item::Step(convert::render_step(req.session_id, &record, view)),
                    Err(err) => Item::Error(err.into()),
                }),
            })
            .collect();
        let mut response = proto::StepBatchResponse { results };
        convert::fit_batch_answer(&mut response, self.max_message_size, streamed);
        Ok(response)
    }
}

/// A `StepFormation` stream's formation, once its first message opened it.
struct OpenFormation {
    formation: Formation,
    estimates: bool,
}

impl ControlService {
    /// Answers one message of a `StepFormation` stream; a step's answer
    /// comes with its rows' sequence numbers (for `--sync-commit`). An
    /// `Err` ends the stream.
    fn formation_item(
        &self,
        caller: &Caller,
        open: &mut Option<OpenFormation>,
        item: proto::StepFormationRequest,
    ) -> Result<(proto::StepFormationResponse, Vec<u64>), Error> {
        use proto::step_formation_request::Message as In;
        use proto::step_formation_response::Message as Out;
        let reply = |message| proto::StepFormationResponse {
            message: Some(message),
        };
        match (item.message, open.as_ref()) {
            (Some(In::Open(request)), None) => {
                let durable = self.store.keeps_steps();
                let answer = AnswerSize {
                    bound: convert::formation_answer_bound(
                        request.session_ids.len(),
                        request.estimates,
                        durable,
                    ),
                    limit: self.max_message_size,
                };
                let formation = Formation::open(request.session_ids, "open.session_ids", answer)?;
                let opened =
                    convert::formation_opened(self.store.open_formation(caller, &formation));
                *open = Some(OpenFormation {
                    formation,
                    estimates: request.estimates,
                });
                Ok((reply(Out::Opened(opened)), Vec::new()))
            }
            (Some(In::Open(_)), Some(_)) => Err(Error::invalid(
                "open",
                "the formation is already open: a stream opens one formation, with its first message",
            )),
            (Some(In::Step(_)) | None, None) => Err(Error::invalid(
                "open",
                "required: the first message of a formation stream opens it",
            )),
            (None, Some(_)) => Err(Error::invalid("step", "required")),
            (Some(In::Step(step)), Some(open)) => {
                let rows = convert::formation_rows(&step, open.formation.len())?;
                let sequences = rows.iter().map(|row| row.sequence).collect();
                let outcomes = self.store.step_formation(caller, &open.formation, rows);
                let mut answer =
                    convert::formation_answer(outcomes, open.estimates, self.store.keeps_steps());
                convert::fit_formation_answer(&mut answer, self.max_message_size);
                Ok((reply(Out::Step(answer)), sequences))
            }
        }
    }
}

/// An answer given once its step is committed says so.
fn committed(response: &mut proto::StepResponse) {
    response.durable_sequence = Some(
        response
            .durable_sequence
            .unwrap_or(0)
            .max(response.sequence),
    );
}

/// Every step answer of a batch, once committed, says so.
fn batch_committed(response: &mut proto::StepBatchResponse) {
    for result in &mut response.results {
        if let Some(step_batch_result::Result::Step(step)) = &mut result.result {
            committed(step);
        }
    }
}

/// Where a stream comes from, for its log lines.
fn peer_of<T>(request: &Request<T>) -> String {
    request
        .remote_addr()
        .map_or_else(|| "unknown".into(), |a| a.to_string())
}

/// Reads requests and answers each in order through a bounded channel, on a
/// task of its own so the stream keeps going while the handler has returned.
/// An `Err` answer ends the stream with that status. A request that cannot
/// be read (too large, undecodable) ends the stream with the status it
/// deserves after every earlier request has been answered, and a warning
/// names the peer and the stream.
fn spawn_lockstep<Req, Resp, Answer>(
    mut inbound: Streaming<Req>,
    span: tracing::Span,
    peer: String,
    mut answer: impl FnMut(Req) -> Answer + Send + 'static,
) -> ReceiverStream<Result<Resp, Status>>
where
    Req: Send + 'static,
    Resp: Send + 'static,
    Answer: Future<Output = Result<Resp, Status>> + Send,
{
    let (tx, rx) = mpsc::channel(STREAM_BUFFER);
    tokio::spawn(
        async move {
            let mut answered = 0u64;
            loop {
                match inbound.message().await {
                    Ok(Some(req)) => {
                        let answer = answer(req).await;
                        let last = answer.is_err();
                        if tx.send(answer).await.is_err() || last {
                            break;
                        }
                        answered += 1;
                    }
                    Ok(None) => break,
                    Err(status) => {
                        let (status, clients_fault) = stream_read_error(status, answered);
                        if clients_fault {
                            tracing::warn!(%peer, code = ?status.code(), answered, "{}: ending the stream", status.message());
                        } else {
                            tracing::debug!(%peer, %status, answered, "stream broken by the transport");
                        }
                        tx.send(Err(status)).await.ok();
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
        let caller = caller_of(&request);
        let req = request.into_inner();
        record_session_id(&req.session_id);
        // Without a kind there is no configuration to check: it is named alone.
        let kind = kind_from_proto(req.kind).map_err(|v| Error::InvalidArgument(vec![v]))?;
        let airframe = req
            .airframe
            .as_ref()
            .map(convert::airframe_from_proto)
            .transpose()
            .map_err(Error::InvalidArgument)?;
        let new = NewSession {
            id: req.session_id,
            kind,
            preset: req.preset,
            airframe,
        };
        // A configuration or airframe the store has not seen derives its
        // gains (milliseconds of CPU), and a replica set claims the session in
        // Redis: off the runtime's workers, so the streams they serve go on.
        let store = self.store.clone();
        let overrides = req.config;
        let span = tracing::Span::current();
        let summary = tokio::task::spawn_blocking(move || {
            span.in_scope(|| store.create(&caller, new, |c| overlay(c, overrides.as_ref())))
        })
        .await
        .map_err(|e| Error::Internal(format!("creating the session failed: {e}")))??;
        self.store.settle().await;
        record_session_id(&summary.id);
        tracing::info!(session_id = %summary.id, kind = %summary.kind, "session created");
        Ok(Response::new(proto::CreateSessionResponse {
            session: Some(convert::session_info(summary)),
        }))
    }

    async fn get_session(
        &self,
        request: Request<proto::GetSessionRequest>,
    ) -> Result<Response<proto::GetSessionResponse>, Status> {
        let caller = caller_of(&request);
        let req = request.into_inner();
        record_session_id(&req.session_id);
        let summary = self.store.get(&caller, &req.session_id)?;
        Ok(Response::new(proto::GetSessionResponse {
            session: Some(convert::session_info(summary)),
        }))
    }

    async fn list_sessions(
        &self,
        request: Request<proto::ListSessionsRequest>,
    ) -> Result<Response<proto::ListSessionsResponse>, Status> {
        let caller = caller_of(&request);
        let req = request.into_inner();
        let page = self
            .store
            .list(&caller, req.page_size as usize, &req.page_token)?;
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
        let caller = caller_of(&request);
        let req = request.into_inner();
        record_session_id(&req.session_id);
        let summary = self.store.reset(&caller, &req.session_id)?;
        self.store.settle().await;
        Ok(Response::new(proto::ResetSessionResponse {
            session: Some(convert::session_info(summary)),
        }))
    }

    async fn delete_session(
        &self,
        request: Request<proto::DeleteSessionRequest>,
    ) -> Result<Response<proto::DeleteSessionResponse>, Status> {
        let caller = caller_of(&request);
        let req = request.into_inner();
        record_session_id(&req.session_id);
        self.store.delete(&caller, &req.session_id)?;
        self.store.settle().await;
        tracing::info!("session deleted");
        Ok(Response::new(proto::DeleteSessionResponse {}))
    }

    async fn step(
        &self,
        request: Request<proto::StepRequest>,
    ) -> Result<Response<proto::StepResponse>, Status> {
        let caller = caller_of(&request);
        let req = request.into_inner();
        record_session_id(&req.session_id);
        let record = self.step_one(&caller, &req)?;
        let mut response = convert::step_response(req.session_id, &record);
        if let Some(commit) = self.sync_commit() {
            commit.await;
            committed(&mut response);
        }
        Ok(Response::new(response))
    }

    type StepStreamStream = ReceiverStream<Result<proto::StepStreamResponse, Status>>;

    async fn step_stream(
        &self,
        request: Request<Streaming<proto::StepStreamRequest>>,
    ) -> Result<Response<Self::StepStreamStream>, Status> {
        let service = self.clone();
        let caller = caller_of(&request);
        let peer = peer_of(&request);
        let stream = spawn_lockstep(request.into_inner(), Span::current(), peer, move |item| {
            let mut response = service.step_stream_item(&caller, item);
            let commit = service.sync_commit();
            async move {
                if let Some(commit) = commit {
                    commit.await;
                    if let Some(step_stream_response::Result::Step(step)) = &mut response.result {
                        committed(step);
                    }
                }
                Ok(response)
            }
        });
        Ok(Response::new(stream))
    }

    async fn step_batch(
        &self,
        request: Request<proto::StepBatchRequest>,
    ) -> Result<Response<proto::StepBatchResponse>, Status> {
        let caller = caller_of(&request);
        let batch = request.into_inner();
        let mut response = self.step_batch(&caller, batch, false)?;
        if let Some(commit) = self.sync_commit() {
            commit.await;
            batch_committed(&mut response);
        }
        Ok(Response::new(response))
    }

    type StepBatchStreamStream = ReceiverStream<Result<proto::StepBatchStreamResponse, Status>>;

    async fn step_batch_stream(
        &self,
        request: Request<Streaming<proto::StepBatchStreamRequest>>,
    ) -> Result<Response<Self::StepBatchStreamStream>, Status> {
        let service = self.clone();
        let caller = caller_of(&request);
        let peer = peer_of(&request);
        let stream = spawn_lockstep(
            request.into_inner(),
            Span::current(),
            peer,
            move |item: proto::StepBatchStreamRequest| {
                let batch = item.batch.unwrap_or_default();
                let answer = service
                    .step_batch(&caller, batch, true)
                    .map_err(|e| Status::from(e.prefixed("batch")));
                let commit = service.sync_commit();
                async move {
                    let mut batch = answer?;
                    if let Some(commit) = commit {
                        commit.await;
                        batch_committed(&mut batch);
                    }
                    Ok(proto::StepBatchStreamResponse { batch: Some(batch) })
                }
            },
        );
        Ok(Response::new(stream))
    }

    type StepFormationStream = ReceiverStream<Result<proto::StepFormationResponse, Status>>;

    async fn step_formation(
        &self,
        request: Request<Streaming<proto::StepFormationRequest>>,
    ) -> Result<Response<Self::StepFormationStream>, Status> {
        let service = self.clone();
        let caller = caller_of(&request);
        let peer = peer_of(&request);
        let mut open = None;
        let stream = spawn_lockstep(
            request.into_inner(),
            Span::current(),
            peer,
            move |item: proto::StepFormationRequest| {
                let answer = service.formation_item(&caller, &mut open, item);
                let commit = service.sync_commit();
                async move {
                    let (mut response, sequences) = answer?;
                    if let (
                        Some(commit),
                        Some(proto::step_formation_response::Message::Step(step)),
                    ) = (commit, &mut response.message)
                    {
                        commit.await;
                        convert::formation_committed(step, &sequences);
                    }
                    Ok(response)
                }
            },
        );
        Ok(Response::new(stream))
    }

    async fn snapshot_session(
        &self,
        request: Request<proto::SnapshotSessionRequest>,
    ) -> Result<Response<proto::SnapshotSessionResponse>, Status> {
        let caller = caller_of(&request);
        let req = request.into_inner();
        record_session_id(&req.session_id);
        let (summary, snapshot) = self.store.snapshot(&caller, &req.session_id)?;
        Ok(Response::new(proto::SnapshotSessionResponse {
            snapshot: Some(convert::snapshot_to_proto(summary, &snapshot)),
        }))
    }

    async fn restore_session(
        &self,
        request: Request<proto::RestoreSessionRequest>,
    ) -> Result<Response<proto::RestoreSessionResponse>, Status> {
        let caller = caller_of(&request);
        let req = request.into_inner();
        record_session_id(&req.session_id);
        let snapshot = convert::snapshot_from_proto(req.snapshot)?;
        let summary = self
            .store
            .restore(&caller, &req.session_id, snapshot, req.replace)?;
        self.store.settle().await;
        record_session_id(&summary.id);
        tracing::info!(session_id = %summary.id, kind = %summary.kind, "session restored from a snapshot");
        Ok(Response::new(proto::RestoreSessionResponse {
            session: Some(convert::session_info(summary)),
        }))
    }
}
