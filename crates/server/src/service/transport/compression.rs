//! Which answers are compressed: those to a client that compressed its
//! request.
//!
//! Every service accepts and can send gzip, and tonic sends it to any client
//! whose `grpc-accept-encoding` lists it. grpcio (Python, C++) and grpc-java
//! list gzip on every call whether or not the caller asked, so the server
//! would gzip every step answer to them: binary doubles barely shrink, and
//! deflate took half of the server's CPU in the Python formation bench. A
//! client that sends gzip has chosen it; one that does not gets plain
//! answers.

use http::header::HeaderName;

const ENCODING: HeaderName = HeaderName::from_static("grpc-encoding");
const ACCEPT_ENCODING: HeaderName = HeaderName::from_static("grpc-accept-encoding");

/// Forgets what the client accepts unless its request is compressed, so the
/// answer is compressed exactly when the request was.
pub fn compress_answers_as_asked<B>(mut request: http::Request<B>) -> http::Request<B> {
    let compressed = request
        .headers()
        .get(&ENCODING)
        .is_some_and(|encoding| encoding.as_bytes() != b"identity");
    if !compressed {
        request.headers_mut().remove(&ACCEPT_ENCODING);
    }
    request
}
