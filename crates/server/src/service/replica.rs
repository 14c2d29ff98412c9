//! `x-skyhold-replica` on every response: which replica of a replica set
//! answered, so that a client behind a router (deploy/nginx/) can tell where
//! its session lives and a test can check that a routing key stays on one
//! replica.
//!
//! One tower layer outside every service rather than code in each handler:
//! the header goes into the response's headers, which gRPC sends first on a
//! success or a stream and alone (with the status) on an error, so unary
//! calls, streams and refusals by the other layers all carry it. The one
//! response it cannot mark is tonic's own `--request-timeout` answer, made
//! outside every layer.

use std::future::Future;
use std::pin::Pin;
use std::task::{Context, Poll};

use http::HeaderValue;
use http::header::HeaderName;
use pin_project_lite::pin_project;
use tower::{Layer, Service};

/// The response header naming the replica (`--replica-name`).
pub const REPLICA_HEADER: &str = "x-skyhold-replica";

#[derive(Clone)]
pub struct ReplicaLayer {
    value: HeaderValue,
}

impl ReplicaLayer {
    /// Fails when `name` cannot be a header value (the options check this
    /// first, with the setting's name; this is the last word).
    pub fn new(name: &str) -> Result<Self, http::header::InvalidHeaderValue> {
        Ok(Self {
            value: HeaderValue::from_str(name)?,
        })
    }
}

impl<S> Layer<S> for ReplicaLayer {
    type Service = Replica<S>;

    fn layer(&self, inner: S) -> Self::Service {
        Replica {
            inner,
            value: self.value.clone(),
        }
    }
}

#[derive(Clone)]
pub struct Replica<S> {
    inner: S,
    value: HeaderValue,
}

impl<S, ReqBody, ResBody> Service<http::Request<ReqBody>> for Replica<S>
where
    S: Service<http::Request<ReqBody>, Response = http::Response<ResBody>>,
{
    type Response = http::Response<ResBody>;
    type Error = S::Error;
    type Future = Marked<S::Future>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, request: http::Request<ReqBody>) -> Self::Future {
        Marked {
            inner: self.inner.call(request),
            value: Some(self.value.clone()),
        }
    }
}

pin_project! {
    /// The inner response future; its response gets the header.
    pub struct Marked<F> {
        #[pin]
        inner: F,
        value: Option<HeaderValue>,
    }
}

impl<F, ResBody, E> Future for Marked<F>
where
    F: Future<Output = Result<http::Response<ResBody>, E>>,
{
    type Output = F::Output;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let this = self.project();
        let mut response = std::task::ready!(this.inner.poll(cx))?;
        if let Some(value) = this.value.take() {
            response
                .headers_mut()
                .insert(HeaderName::from_static(REPLICA_HEADER), value);
        }
        Poll::Ready(Ok(response))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_the_replica_on_every_response_and_refuses_a_name_no_header_can_hold() {
        let service = tower::service_fn(|_: http::Request<()>| async {
            Ok::<_, std::convert::Infallible>(http::Response::new(()))
        });
        let mut marked = ReplicaLayer::new("replica-2").unwrap().layer(service);
        let response = futures_util::FutureExt::now_or_never(marked.call(http::Request::new(())))
            .expect("ready")
            .unwrap();
        assert_eq!(response.headers()[REPLICA_HEADER], "replica-2");
        assert!(ReplicaLayer::new("two\nlines").is_err());
    }
}
