"""The synchronous client: sessions, unary and batch stepping, safe retries."""

from __future__ import annotations

import threading
import weakref
from collections.abc import Callable, Iterable, Iterator, Sequence
from types import TracebackType
from typing import TypeVar

import grpc

from skyhold import convert
from skyhold.channel import TlsLike, metadata, sync_channel
from skyhold.convert import AirframeLike, ConfigLike, Vector
from skyhold.errors import AlreadyExists, NotFound, SkyholdError, from_rpc_error
from skyhold.formation import Formation
from skyhold.replay import ReplayLog, is_behind
from skyhold.result import BatchResult, SessionInfo, StepResult, batch_results
from skyhold.retry import NO_RETRY, RetryPolicy, call_with_retry, created_by_lost_attempt
from skyhold.routing import batch_route, replica_of, routed, session_route
from skyhold.stream import BatchStream, SessionStream, StepStream
from skyhold.v1 import control_service_pb2 as pb
from skyhold.v1 import control_service_pb2_grpc as pb_grpc

_Request = TypeVar("_Request")
_Response = TypeVar("_Response")


class Client:
    """A connection to a skyhold server.

    Args:
        address: "HOST:PORT" (or any gRPC target).
        token: sent as `authorization: Bearer <token>` on every call.
        tls: None for plaintext, True for the system roots, a
            `grpc.ChannelCredentials` (e.g. `grpc.ssl_channel_credentials(...)`),
            or the path of a PEM bundle of root certificates.
        timeout: deadline of each unary call attempt, s.
        retry: how UNAVAILABLE and DEADLINE_EXCEEDED are retried.
        options: extra gRPC channel options.
        channel: an existing channel to use instead (not closed by `close`).

    Behind a router over a replica set (docs/deployment.md), every call
    carries its routing key (`skyhold.routing`); `last_replica` is the
    replica that answered the last unary call, and a `SkyholdError` names
    the one that refused.
    """

    def __init__(
        self,
        address: str,
        *,
        token: str | None = None,
        tls: TlsLike = None,
        timeout: float = 5.0,
        retry: RetryPolicy = RetryPolicy(),
        options: Sequence[tuple[str, object]] | None = None,
        channel: grpc.Channel | None = None,
    ) -> None:
        if not timeout > 0:
            raise ValueError("timeout must be positive")
        self.address = address
        self.timeout = float(timeout)
        self.retry = retry
        self.metadata = metadata(token)
        self._owns_channel = channel is None
        self.channel = channel if channel is not None else sync_channel(address, tls, options)
        self.stub = pb_grpc.ControlServiceStub(self.channel)
        self.last_replica: str | None = None
        # The sessions this client steps, so that every answer (unary, batch
        # or stream) can tell its session how far it is durable.
        self._sessions: weakref.WeakValueDictionary[str, Session] = weakref.WeakValueDictionary()

    def close(self) -> None:
        if self._owns_channel:
            self.channel.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Client({self.address!r})"

    def _unary(
        self,
        method: grpc.UnaryUnaryMultiCallable[_Request, _Response],
        request: _Request,
        *,
        route: str | None = None,
        retry: RetryPolicy | None = None,
        on_retry: Callable[[SkyholdError], None] | None = None,
    ) -> _Response:
        metadata = routed(self.metadata, route)

        def attempt() -> _Response:
            try:
                response, call = method.with_call(request, timeout=self.timeout, metadata=metadata)
            except grpc.RpcError as error:
                raise from_rpc_error(error) from None
            self.last_replica = replica_of(call.initial_metadata())
            return response

        return call_with_retry(retry or self.retry, attempt, on_retry=on_retry)

    # Sessions ----------------------------------------------------------------

    def create_session(
        self,
        kind: str = "composite",
        *,
        preset: str = "default",
        session_id: str | None = None,
        config: ConfigLike = None,
        airframe: AirframeLike = None,
    ) -> Session:
        """Creates a session; use it as a context manager to delete it on exit.

        `airframe` describes the vehicle (`skyhold.load_airframe("my.toml")`):
        the preset takes its surface limits, trim airspeed and control
        effectiveness, and its gains are derived for it. `config` overrides
        the preset: a nested dict of proto field names
        (`{"tracking": {"ke1": {"roll": 5.0}}}`) or a proto message. Only a
        create with a `session_id` is retried (a server-chosen id could
        create two sessions), and only one is routed: behind a router, pick
        the id, or the session may be created on a replica its later calls
        do not reach.
        """
        request = convert.create_session_request(kind, preset, session_id, config, airframe)
        retried: list[SkyholdError] = []
        try:
            response = self._unary(
                self.stub.CreateSession,
                request,
                route=session_route(session_id),
                retry=None if session_id else NO_RETRY,
                on_retry=retried.append,
            )
        except AlreadyExists:
            # The first attempt may have created it before its answer was lost.
            if not retried:
                raise
            lookup = pb.GetSessionRequest(session_id=request.session_id)
            found = self._unary(self.stub.GetSession, lookup, route=session_route(session_id)).session
            if not created_by_lost_attempt(found, request):
                raise
            return Session(self, SessionInfo.from_proto(found))
        return Session(self, SessionInfo.from_proto(response.session))

    def get_session(self, session_id: str) -> Session:
        """Attaches to an existing session; its steps continue after the
        server's last accepted sequence number. Deleted on exit when used as
        a context manager."""
        return Session(self, self.session_info(session_id))

    def session_info(self, session_id: str) -> SessionInfo:
        response = self._unary(
            self.stub.GetSession, pb.GetSessionRequest(session_id=session_id), route=session_route(session_id)
        )
        return SessionInfo.from_proto(response.session)

    def list_sessions(self, *, page_size: int = 100) -> Iterator[SessionInfo]:
        """Every session on the server, in id order, fetched a page at a time
        (behind a router: on the replica that an empty route reaches)."""
        token = ""
        while True:
            response = self._unary(
                self.stub.ListSessions, pb.ListSessionsRequest(page_size=page_size, page_token=token)
            )
            for info in response.sessions:
                yield SessionInfo.from_proto(info)
            token = response.next_page_token
            if not token:
                return

    def reset_session(self, session_id: str) -> SessionInfo:
        response = self._unary(
            self.stub.ResetSession, pb.ResetSessionRequest(session_id=session_id), route=session_route(session_id)
        )
        return SessionInfo.from_proto(response.session)

    def delete_session(self, session_id: str) -> None:
        retried: list[SkyholdError] = []
        try:
            self._unary(
                self.stub.DeleteSession,
                pb.DeleteSessionRequest(session_id=session_id),
                route=session_route(session_id),
                on_retry=retried.append,
            )
        except NotFound:
            # A retried delete finds the session gone if the first attempt took.
            if not retried:
                raise

    # Stepping ----------------------------------------------------------------

    def send_step(self, request: pb.StepRequest) -> StepResult:
        """Sends one prepared `StepRequest` (retried with its sequence number)."""
        result = StepResult.from_proto(self._unary(self.stub.Step, request, route=session_route(request.session_id)))
        self._settle(result.raw)
        return result

    def _settle(self, response: pb.StepResponse) -> None:
        session = self._sessions.get(response.session_id)
        if session is not None:
            session._settle(response)

    def step_batch(
        self, requests: Iterable[pb.StepRequest], *, return_errors: bool = False, route: str | None = None
    ) -> list[BatchResult]:
        """Steps many sessions in one message; requests come from `Session.request`.

        Returns one result per request, in order. A failed item raises its
        typed exception (with `.index`) unless `return_errors`, which puts the
        exception in its place instead; the other items have stepped either way.
        `route` is the batch's routing key behind a router (the formation id
        its sessions were created under; default: the first session's id).
        """
        request = pb.StepBatchRequest(steps=list(requests))
        response = self._unary(self.stub.StepBatch, request, route=batch_route(request.steps, route))
        for item in response.results:
            if item.WhichOneof("result") == "step":
                self._settle(item.step)
        return batch_results(response, len(request.steps), return_errors)

    def stream(
        self, *, step_timeout: float | None = None, stream_timeout: float = 3600.0, route: str | None = None
    ) -> StepStream:
        """A lockstep stream for steps of any sessions (`StepStream.step`),
        routed by `route` (default: the session of its first step)."""
        return StepStream(self, step_timeout=step_timeout, stream_timeout=stream_timeout, route=route)

    def batch_stream(
        self, *, step_timeout: float | None = None, stream_timeout: float = 3600.0, route: str | None = None
    ) -> BatchStream:
        """A lockstep stream of batches (`BatchStream.step_batch`), routed by
        `route` (default: the first session of its first batch)."""
        return BatchStream(self, step_timeout=step_timeout, stream_timeout=stream_timeout, route=route)

    def formation(
        self,
        sessions: Iterable[str | Session],
        *,
        estimates: bool = False,
        step_timeout: float | None = None,
        stream_timeout: float = 3600.0,
        route: str | None = None,
    ) -> Formation:
        """A formation of `sessions` (ids or `Session`s), stepped together from
        numpy arrays (`Formation.step`) on one `StepFormation` stream, routed
        by `route` (default: the first session's id). `estimates` adds the
        estimates columns to every answer. The formation keeps its own
        sequence numbers: while it is in use, step its sessions through it."""
        ids = [s.session_id if isinstance(s, Session) else s for s in sessions]
        return Formation(
            self, ids, estimates=estimates, step_timeout=step_timeout, stream_timeout=stream_timeout, route=route
        )


class Session:
    """One controller session on the server. Use it as a context manager to
    delete it on exit. Sequence numbers are assigned here, one per request.

    Nothing is lost across a server restart or failover: each request
    carries the last sequence the server accepted (`previous_sequence`), and
    the session keeps every request sent after the last one the server says
    is durable (`durable_sequence`). A server that comes back behind refuses
    the next step (FAILED_PRECONDITION on `previous_sequence`); `step` and
    the streams then re-send the kept requests after the server's
    `last_sequence` and go on, so the session's state arrives bit-identical.
    A batch item refused that way is for the caller to follow with
    `replay()` and a new request."""

    def __init__(self, client: Client, info: SessionInfo) -> None:
        self.client = client
        self.info = info
        self.session_id = info.session_id
        self.kind = info.kind
        self._lock = threading.Lock()
        self._last_sequence = info.last_sequence
        self._replay = ReplayLog(info.last_sequence)
        client._sessions[self.session_id] = self

    def __repr__(self) -> str:
        return f"Session({self.session_id!r}, kind={self.kind!r})"

    def __enter__(self) -> Session:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        try:
            self.delete()
        except NotFound:
            pass
        except SkyholdError:
            if exc_type is None:
                raise

    @property
    def next_sequence(self) -> int:
        """The sequence number the next request will carry."""
        return self._last_sequence + 1

    def _follow(self, info: SessionInfo) -> SessionInfo:
        self.info = info
        with self._lock:
            self._last_sequence = max(self._last_sequence, info.last_sequence)
        return info

    def _sent(self, request: pb.StepRequest) -> None:
        self._replay.sent(request)

    def _settle(self, response: pb.StepResponse) -> None:
        self._replay.settled(response)

    @property
    def unsettled(self) -> int:
        """Requests kept for a replay: sent, and not yet durable on the server."""
        return len(self._replay)

    def replay(self, send: Callable[[pb.StepRequest], StepResult] | None = None) -> int:
        """Re-sends the kept requests the server has not got (those after its
        `last_sequence`), in order, each as a normal step; returns how many.
        Raises `FailedPrecondition` when the server is behind what it had said
        was durable (its state was lost: nothing can be replayed)."""
        resend = self._replay.after(self.session_id, self.get().last_sequence)
        for request in resend:
            (send or self.client.send_step)(request)
        return len(resend)

    def _step_replaying(self, request: pb.StepRequest, send: Callable[[pb.StepRequest], StepResult]) -> StepResult:
        """Sends `request`; if the server turns out behind, replays and sends it again."""
        try:
            return send(request)
        except SkyholdError as error:
            if not is_behind(error):
                raise
        self.replay(send)
        request.previous_sequence = 0
        return send(request)

    def get(self) -> SessionInfo:
        """Fetches the session's current description."""
        return self._follow(self.client.session_info(self.session_id))

    def reset(self) -> SessionInfo:
        """Back to the initial state with the same configuration; sequence
        numbers keep increasing."""
        info = self.client.reset_session(self.session_id)
        self._replay.reset()
        return self._follow(info)

    def delete(self) -> None:
        self.client.delete_session(self.session_id)

    def request(
        self,
        dt: float,
        attitude: Vector,
        reference: Vector,
        *,
        gyro: Vector | None = None,
        airspeed: float | None = None,
        reference_rates: Vector | None = None,
    ) -> pb.StepRequest:
        """A `StepRequest` carrying this session's next sequence number (for
        `Client.step_batch` or to send yourself). Each call takes a new number."""
        request = pb.StepRequest()
        convert.fill_step_request(
            request, self.session_id, self.take_sequence(), dt, attitude, reference, gyro, airspeed, reference_rates
        )
        self._sent(request)
        return request

    def take_sequence(self) -> int:
        """Takes the next sequence number, for a request built in place (as
        the streams build theirs inside their own message). Each call takes a
        new number; one never sent leaves a gap, which the server accepts."""
        with self._lock:
            self._last_sequence += 1
            return self._last_sequence

    def step(
        self,
        dt: float,
        attitude: Vector,
        reference: Vector,
        *,
        gyro: Vector | None = None,
        airspeed: float | None = None,
        reference_rates: Vector | None = None,
    ) -> StepResult:
        """Steps once: `dt` in s, attitude and reference (roll, pitch, yaw) in
        rad, gyro (p, q, r) in rad/s, airspeed in m/s, reference_rates in rad/s.
        A retry after UNAVAILABLE or DEADLINE_EXCEEDED resends the same
        sequence number, so the controller never steps twice."""
        request = self.request(
            dt, attitude, reference, gyro=gyro, airspeed=airspeed, reference_rates=reference_rates
        )
        return self._step_replaying(request, self.client.send_step)

    def stream(self, *, step_timeout: float | None = None, stream_timeout: float = 3600.0) -> SessionStream:
        """A lockstep bidirectional stream bound to this session; use it as a
        context manager. `step_timeout` (default: the client's timeout) bounds
        each step's wait; `stream_timeout` is the stream's gRPC deadline (the
        stream reopens transparently when it passes)."""
        return SessionStream(self, step_timeout=step_timeout, stream_timeout=stream_timeout)
