//! One client type over the control service and the echo floor, so that each
//! load shape is written once and both targets get exactly the same driver.

use std::net::SocketAddr;
use std::time::Duration;

use futures_util::StreamExt;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::transport::{Channel, Endpoint};
use tonic::{Status, Streaming};

use skyhold_proto::bench::v1::echo_service_client::EchoServiceClient;
use skyhold_proto::bench::v1::{
    EchoBatchRequest, EchoBatchStreamRequest, EchoBatchStreamResponse, EchoFormationRequest,
    EchoFormationResponse, EchoRequest, EchoStreamRequest, EchoStreamResponse,
};
use skyhold_proto::control_service_client::ControlServiceClient;
use skyhold_proto::{
    FormationAnswer, FormationOpen, FormationStep, StepBatchRequest, StepBatchResponse,
    StepBatchStreamRequest, StepBatchStreamResponse, StepFormationRequest, StepFormationResponse,
    StepRequest, StepResponse, StepStreamRequest, StepStreamResponse, step_formation_request,
    step_formation_response,
};

/// Largest message either side accepts: a batch of 10,000 responses is ~4 MB.
pub const MAX_MESSAGE_BYTES: usize = 64 * 1024 * 1024;

/// Requests buffered per stream before the sender waits; lockstep drivers
/// never have more than their sessions in flight.
const STREAM_BUFFER: usize = 1024;

/// Opens `count` HTTP/2 connections to `addr` (TCP_NODELAY, as both ends of
/// a latency-bound loop need).
pub async fn connect(
    addr: SocketAddr,
    count: usize,
) -> Result<Vec<Channel>, tonic::transport::Error> {
    let mut channels = Vec::with_capacity(count);
    for _ in 0..count.max(1) {
        let endpoint = Endpoint::from_shared(format!("http://{addr}"))
            .expect("a socket address is a valid URI")
            .tcp_nodelay(true)
            .connect_timeout(Duration::from_secs(5));
        channels.push(endpoint.connect().await?);
    }
    Ok(channels)
}

/// Which service a driver talks to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Service {
    Control,
    Echo,
}

/// A client of either service on one connection.
#[derive(Debug, Clone)]
pub enum Target {
    Control(ControlServiceClient<Channel>),
    Echo(EchoServiceClient<Channel>),
}

impl Target {
    pub fn new(service: Service, channel: Channel) -> Self {
        match service {
            Service::Control => Target::Control(
                ControlServiceClient::new(channel)
                    .max_decoding_message_size(MAX_MESSAGE_BYTES)
                    .max_encoding_message_size(MAX_MESSAGE_BYTES),
            ),
            Service::Echo => Target::Echo(
                EchoServiceClient::new(channel)
                    .max_decoding_message_size(MAX_MESSAGE_BYTES)
                    .max_encoding_message_size(MAX_MESSAGE_BYTES),
            ),
        }
    }

    /// One unary step.
    pub async fn step(&mut self, step: StepRequest) -> Result<StepResponse, Status> {
        match self {
            Target::Control(client) => Ok(client.step(step).await?.into_inner()),
            Target::Echo(client) => client
                .echo(EchoRequest { step: Some(step) })
                .await?
                .into_inner()
                .step
                .ok_or_else(|| Status::internal("echo response without step")),
        }
    }

    /// One unary batch.
    pub async fn batch(&mut self, batch: StepBatchRequest) -> Result<StepBatchResponse, Status> {
        match self {
            Target::Control(client) => Ok(client.step_batch(batch).await?.into_inner()),
            Target::Echo(client) => client
                .echo_batch(EchoBatchRequest { batch: Some(batch) })
                .await?
                .into_inner()
                .batch
                .ok_or_else(|| Status::internal("echo response without batch")),
        }
    }

    /// Opens a lockstep step stream.
    pub async fn step_stream(&mut self) -> Result<StepStream, Status> {
        let (tx, rx) = mpsc::channel::<StepStreamRequest>(STREAM_BUFFER);
        let responses = match self {
            Target::Control(client) => StepResponses::Control(
                client
                    .step_stream(ReceiverStream::new(rx))
                    .await?
                    .into_inner(),
            ),
            Target::Echo(client) => {
                let requests =
                    ReceiverStream::new(rx).map(|step| EchoStreamRequest { step: Some(step) });
                StepResponses::Echo(client.echo_stream(requests).await?.into_inner())
            }
        };
        Ok(StepStream {
            requests: tx,
            responses,
        })
    }

    /// Opens a lockstep stream of batches.
    pub async fn batch_stream(&mut self) -> Result<BatchStream, Status> {
        let (tx, rx) = mpsc::channel::<StepBatchStreamRequest>(STREAM_BUFFER);
        let responses = match self {
            Target::Control(client) => BatchResponses::Control(
                client
                    .step_batch_stream(ReceiverStream::new(rx))
                    .await?
                    .into_inner(),
            ),
            Target::Echo(client) => {
                let requests = ReceiverStream::new(rx)
                    .map(|batch| EchoBatchStreamRequest { batch: Some(batch) });
                BatchResponses::Echo(client.echo_batch_stream(requests).await?.into_inner())
            }
        };
        Ok(BatchStream {
            requests: tx,
            responses,
        })
    }

    /// Opens a formation stream of `ids` (without estimates, the commands
    /// columns alone) and reads the open's answer.
    pub async fn formation_stream(&mut self, ids: &[String]) -> Result<FormationStream, Status> {
        let (tx, rx) = mpsc::channel::<StepFormationRequest>(STREAM_BUFFER);
        let responses = match self {
            Target::Control(client) => FormationResponses::Control(
                client
                    .step_formation(ReceiverStream::new(rx))
                    .await?
                    .into_inner(),
            ),
            Target::Echo(client) => {
                let requests =
                    ReceiverStream::new(rx).map(|step| EchoFormationRequest { step: Some(step) });
                FormationResponses::Echo(client.echo_formation(requests).await?.into_inner())
            }
        };
        let mut stream = FormationStream {
            requests: tx,
            responses,
        };
        let open = step_formation_request::Message::Open(FormationOpen {
            session_ids: ids.to_vec(),
            estimates: false,
        });
        match stream.exchange(open).await? {
            step_formation_response::Message::Opened(opened)
                if opened.errors.is_empty() && opened.last_sequence.len() == 8 * ids.len() =>
            {
                Ok(stream)
            }
            other => Err(Status::internal(format!(
                "formation open answered {other:?}"
            ))),
        }
    }
}

/// An open formation stream.
pub struct FormationStream {
    requests: mpsc::Sender<StepFormationRequest>,
    responses: FormationResponses,
}

enum FormationResponses {
    Control(Streaming<StepFormationResponse>),
    Echo(Streaming<EchoFormationResponse>),
}

impl FormationStream {
    async fn exchange(
        &mut self,
        message: step_formation_request::Message,
    ) -> Result<step_formation_response::Message, Status> {
        self.requests
            .send(StepFormationRequest {
                message: Some(message),
            })
            .await
            .map_err(|_| Status::unavailable("formation stream closed"))?;
        let response = match &mut self.responses {
            FormationResponses::Control(stream) => stream.message().await?,
            FormationResponses::Echo(stream) => stream.message().await?.and_then(|m| m.step),
        };
        response
            .and_then(|m| m.message)
            .ok_or_else(|| Status::unavailable("formation stream ended early"))
    }

    /// Sends one step of every row and waits for its answer.
    pub async fn round_trip(&mut self, step: FormationStep) -> Result<FormationAnswer, Status> {
        match self
            .exchange(step_formation_request::Message::Step(step))
            .await?
        {
            step_formation_response::Message::Step(answer) => Ok(answer),
            other => Err(Status::internal(format!(
                "a formation step answered {other:?}"
            ))),
        }
    }
}

/// The two halves of an open step stream.
pub struct StepStream {
    pub requests: mpsc::Sender<StepStreamRequest>,
    pub responses: StepResponses,
}

/// The response half of a step stream, with the echo wrapper taken off.
pub enum StepResponses {
    Control(Streaming<StepStreamResponse>),
    Echo(Streaming<EchoStreamResponse>),
}

impl StepResponses {
    /// The next response; `None` when the server closed the stream.
    pub async fn next(&mut self) -> Result<Option<StepStreamResponse>, Status> {
        match self {
            StepResponses::Control(stream) => stream.message().await,
            StepResponses::Echo(stream) => Ok(stream.message().await?.and_then(|m| m.step)),
        }
    }
}

impl StepStream {
    /// Queues one step on the stream.
    pub async fn send(&self, step: StepRequest) -> Result<(), Status> {
        self.requests
            .send(StepStreamRequest { step: Some(step) })
            .await
            .map_err(|_| Status::unavailable("step stream closed"))
    }
}

/// The two halves of an open batch stream.
pub struct BatchStream {
    requests: mpsc::Sender<StepBatchStreamRequest>,
    responses: BatchResponses,
}

enum BatchResponses {
    Control(Streaming<StepBatchStreamResponse>),
    Echo(Streaming<EchoBatchStreamResponse>),
}

impl BatchStream {
    /// Sends one batch and waits for its response.
    pub async fn round_trip(
        &mut self,
        batch: StepBatchRequest,
    ) -> Result<StepBatchResponse, Status> {
        self.requests
            .send(StepBatchStreamRequest { batch: Some(batch) })
            .await
            .map_err(|_| Status::unavailable("batch stream closed"))?;
        let response = match &mut self.responses {
            BatchResponses::Control(stream) => stream.message().await?,
            BatchResponses::Echo(stream) => stream.message().await?.and_then(|m| m.batch),
        };
        response
            .and_then(|m| m.batch)
            .ok_or_else(|| Status::unavailable("batch stream ended early"))
    }
}
