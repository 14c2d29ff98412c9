//! Creating and deleting the bench's sessions on the control server, a few
//! calls at a time so that 100,000 sessions take seconds, not minutes.

use futures_util::StreamExt;
use futures_util::stream;
use tonic::transport::Channel;

use super::BenchError;
use super::client::MAX_MESSAGE_BYTES;
use super::workload::SessionFeed;
use skyhold_control::ControllerKind;
use skyhold_proto::control_service_client::ControlServiceClient;
use skyhold_proto::{
    CreateSessionRequest, DeleteSessionRequest, ResponseView, StepBatchRequest, step_batch_result,
};
use skyhold_server::service::convert::kind_to_proto;

/// Calls in flight while creating or deleting sessions.
const CONCURRENCY: usize = 32;

fn client(channel: &Channel) -> ControlServiceClient<Channel> {
    ControlServiceClient::new(channel.clone())
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES)
}

/// Creates a session of `kind` from `preset` for each id. Each answer is
/// checked and dropped as it comes: answers kept until the end (a
/// `SessionInfo` with the whole configuration and its headers, some KB
/// each) would be freed among the sessions' own allocations, and the memory
/// bench would count the holes as the server's.
pub async fn create(
    channel: &Channel,
    ids: &[String],
    kind: ControllerKind,
    preset: &str,
) -> Result<(), BenchError> {
    let kind = kind_to_proto(kind);
    let mut created = stream::iter(ids.iter().cloned())
        .map(|session_id| {
            let mut client = client(channel);
            let request = CreateSessionRequest {
                session_id,
                kind: kind as i32,
                preset: preset.to_string(),
                config: None,
                airframe: None,
            };
            async move { client.create_session(request).await }
        })
        .buffer_unordered(CONCURRENCY);
    while let Some(result) = created.next().await {
        result
            .map_err(|status| format!("CreateSession: {}: {}", status.code(), status.message()))?;
    }
    Ok(())
}

/// Deletes each session; ones already gone are fine.
pub async fn delete(channel: &Channel, ids: &[String]) {
    stream::iter(ids.iter().cloned())
        .map(|session_id| {
            let mut client = client(channel);
            async move {
                client
                    .delete_session(DeleteSessionRequest { session_id })
                    .await
            }
        })
        .buffer_unordered(CONCURRENCY)
        .for_each(|_| async {})
        .await;
}

/// Steps every session once, in batches of `batch_size`, so each holds the
/// state of a session in use (its cached last response included).
pub async fn step_once(
    channel: &Channel,
    ids: &[String],
    dt: f64,
    batch_size: usize,
) -> Result<(), BenchError> {
    let mut client = client(channel);
    for chunk in ids.chunks(batch_size.max(1)) {
        let steps = SessionFeed::many(chunk, dt)
            .iter_mut()
            .map(SessionFeed::next_step)
            .collect();
        let response = client
            .step_batch(StepBatchRequest {
                steps,
                view: ResponseView::Full as i32,
            })
            .await?
            .into_inner();
        for result in response.results {
            if let Some(step_batch_result::Result::Error(e)) = result.result {
                return Err(format!("StepBatch: step error {}: {}", e.code, e.message).into());
            }
        }
    }
    Ok(())
}
