//! One span, one log line and the RPC metrics per call, as a tower layer
//! around every service.
//!
//! Each RPC runs in a span `rpc` with its `method` (the path), the
//! `session_id` its handler records (`record_session_id`) and, once it
//! ends, its `code`; the line `rpc finished` carries the duration. Step and
//! health-check RPCs, which come at the control rate or the probe rate, log
//! at debug, the others at info, failures of the server itself at warn.
//!
//! The code is read where gRPC puts it: in the response headers of an
//! error, in the trailers of a success. A response dropped before its
//! trailers (the client went away, or the request timed out) counts as
//! CANCELLED, as its client sees it.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Instant;

use http_body::{Body, Frame, SizeHint};
use pin_project_lite::pin_project;
use tonic::{Code, Status};
use tower::{Layer, Service};
use tracing::Span;
use tracing::field::Empty;

use super::methods::{Method, Methods};
use crate::metrics::Metrics;
use crate::session::MAX_ID_LEN;

/// RPCs that come at the control rate or the probe rate: logged at debug.
const QUIET: [&str; 3] = [
    "/skyhold.v1.ControlService/Step",
    "/skyhold.v1.ControlService/StepBatch",
    "/grpc.health.v1.Health/Check",
];

/// The canonical name of a gRPC status code, as the gRPC spec and these
/// docs write it, and as the `code` label shows it.
pub fn code_name(code: Code) -> &'static str {
    match code {
        Code::Ok => "OK",
        Code::Cancelled => "CANCELLED",
        Code::Unknown => "UNKNOWN",
        Code::InvalidArgument => "INVALID_ARGUMENT",
        Code::DeadlineExceeded => "DEADLINE_EXCEEDED",
        Code::NotFound => "NOT_FOUND",
        Code::AlreadyExists => "ALREADY_EXISTS",
        Code::PermissionDenied => "PERMISSION_DENIED",
        Code::ResourceExhausted => "RESOURCE_EXHAUSTED",
        Code::FailedPrecondition => "FAILED_PRECONDITION",
        Code::Aborted => "ABORTED",
        Code::OutOfRange => "OUT_OF_RANGE",
        Code::Unimplemented => "UNIMPLEMENTED",
        Code::Internal => "INTERNAL",
        Code::Unavailable => "UNAVAILABLE",
        Code::DataLoss => "DATA_LOSS",
        Code::Unauthenticated => "UNAUTHENTICATED",
    }
}

/// Names the session of the RPC being handled (call it from a handler).
/// The id is the client's and not yet checked: one past the longest valid
/// id is cut (`echo`), so that no request makes a log line as long as its
/// message.
pub fn record_session_id(id: &str) {
    if id.len() <= MAX_ID_LEN {
        Span::current().record("session_id", id);
    } else {
        Span::current().record("session_id", skyhold_control::echo(id).as_str());
    }
}

#[derive(Clone)]
pub struct TelemetryLayer {
    methods: Arc<Methods>,
    metrics: Option<Arc<Metrics>>,
}

impl TelemetryLayer {
    pub fn new(methods: Arc<Methods>, metrics: Option<Arc<Metrics>>) -> Self {
        Self { methods, metrics }
    }
}

impl<S> Layer<S> for TelemetryLayer {
    type Service = Telemetry<S>;

    fn layer(&self, inner: S) -> Self::Service {
        Telemetry {
            inner,
            layer: self.clone(),
        }
    }
}

#[derive(Clone)]
pub struct Telemetry<S> {
    inner: S,
    layer: TelemetryLayer,
}

/// One RPC from its request to the end of its response; finishing it (at
/// the latest when dropped) records it once.
struct Call {
    span: Span,
    method: Option<Arc<Method>>,
    quiet: bool,
    started: Instant,
    metrics: Option<Arc<Metrics>>,
    finished: bool,
}

impl Call {
    fn start(path: &str, methods: &Methods, metrics: Option<Arc<Metrics>>) -> Self {
        let method = methods.find(path).cloned();
        let quiet = QUIET.contains(&path);
        let span = if quiet {
            tracing::debug_span!("rpc", method = path, session_id = Empty, code = Empty)
        } else {
            tracing::info_span!("rpc", method = path, session_id = Empty, code = Empty)
        };
        if let (Some(metrics), Some(m)) = (&metrics, &method) {
            metrics.rpc_started(m.service, m.name, m.streaming);
        }
        Self {
            span,
            method,
            quiet,
            started: Instant::now(),
            metrics,
            finished: false,
        }
    }

    fn finish(&mut self, code: Code) {
        if std::mem::replace(&mut self.finished, true) {
            return;
        }
        let elapsed = self.started.elapsed();
        let name = code_name(code);
        if let Some(metrics) = &self.metrics {
            let (service, method, streaming) = self
                .method
                .as_ref()
                .map_or(("unknown", "unknown", false), |m| {
                    (m.service, m.name, m.streaming)
                });
            metrics.rpc_finished(service, method, streaming, name, elapsed);
        }
        self.span.record("code", name);
        let ms = elapsed.as_secs_f64() * 1e3;
        let _entered = self.span.enter();
        match code {
            // The span of a quiet RPC may be off: the line names the call itself.
            Code::Internal | Code::Unknown | Code::DataLoss => tracing::warn!(
                method = self.method.as_ref().map_or("unknown", |m| m.path.as_str()),
                code = name,
                duration_ms = ms,
                "rpc failed"
            ),
            _ if self.quiet => tracing::debug!(duration_ms = ms, "rpc finished"),
            _ => tracing::info!(duration_ms = ms, "rpc finished"),
        }
    }
}

impl Drop for Call {
    fn drop(&mut self) {
        self.finish(Code::Cancelled);
    }
}

impl<S, ReqBody, ResBody> Service<http::Request<ReqBody>> for Telemetry<S>
where
    S: Service<http::Request<ReqBody>, Response = http::Response<ResBody>>,
{
    type Response = http::Response<TelemetryBody<ResBody>>;
    type Error = S::Error;
    type Future = TelemetryFuture<S::Future>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, request: http::Request<ReqBody>) -> Self::Future {
        let call = Call::start(
            request.uri().path(),
            &self.layer.methods,
            self.layer.metrics.clone(),
        );
        let inner = {
            let _entered = call.span.enter();
            self.inner.call(request)
        };
        TelemetryFuture {
            inner,
            call: Some(call),
        }
    }
}

pin_project! {
    pub struct TelemetryFuture<F> {
        #[pin]
        inner: F,
        call: Option<Call>,
    }
}

impl<F, ResBody, E> Future for TelemetryFuture<F>
where
    F: Future<Output = Result<http::Response<ResBody>, E>>,
{
    type Output = Result<http::Response<TelemetryBody<ResBody>>, E>;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let this = self.project();
        let polled = match this.call.as_ref() {
            Some(call) => {
                let _entered = call.span.enter();
                this.inner.poll(cx)
            }
            None => this.inner.poll(cx),
        };
        let result = match polled {
            Poll::Pending => return Poll::Pending,
            Poll::Ready(result) => result,
        };
        let mut call = this.call.take();
        Poll::Ready(match result {
            Ok(response) => {
                // An error answers in the headers alone ("trailers-only").
                if let (Some(status), Some(call)) =
                    (Status::from_header_map(response.headers()), call.as_mut())
                {
                    call.finish(status.code());
                }
                Ok(response.map(|inner| TelemetryBody { inner, call }))
            }
            Err(err) => {
                if let Some(call) = call.as_mut() {
                    call.finish(Code::Unknown);
                }
                Err(err)
            }
        })
    }
}

pin_project! {
    /// The response body, watched for the trailers that carry the code.
    pub struct TelemetryBody<B> {
        #[pin]
        inner: B,
        call: Option<Call>,
    }
}

impl<B: Body> Body for TelemetryBody<B> {
    type Data = B::Data;
    type Error = B::Error;

    fn poll_frame(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Self::Data>, Self::Error>>> {
        let this = self.project();
        let polled = this.inner.poll_frame(cx);
        if let Some(call) = this.call.as_mut() {
            match &polled {
                Poll::Ready(Some(Ok(frame))) => {
                    if let Some(trailers) = frame.trailers_ref() {
                        call.finish(
                            Status::from_header_map(trailers).map_or(Code::Ok, |s| s.code()),
                        );
                    }
                }
                Poll::Ready(Some(Err(_))) => call.finish(Code::Internal),
                Poll::Ready(None) => call.finish(Code::Unknown),
                Poll::Pending => {}
            }
        }
        polled
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quiet_rpcs_are_served() {
        let methods = Methods::served();
        for path in QUIET {
            assert!(methods.find(path).is_some(), "{path}");
        }
    }

    #[test]
    fn code_names_are_the_canonical_ones() {
        assert_eq!(code_name(Code::Ok), "OK");
        assert_eq!(code_name(Code::ResourceExhausted), "RESOURCE_EXHAUSTED");
        assert_eq!(code_name(Code::from(16)), "UNAUTHENTICATED");
    }
}
