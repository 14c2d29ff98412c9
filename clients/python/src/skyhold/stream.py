"""Lockstep bidirectional streams: one request out, its response back, in order.

A stream is routed by one key for its whole life (`skyhold.routing`): the
caller's `route`, else the session of its first step, so a reopened stream
goes back to the replica that holds its sessions.

A stream that fails with UNAVAILABLE or DEADLINE_EXCEEDED (or whose step waits
longer than `step_timeout`) is reopened and the pending request resent with
its sequence number unchanged, so the server answers it from its cache if it
had already stepped. Retries follow the client's `RetryPolicy`.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Generic, Protocol, TypeVar, cast

import grpc

from skyhold.convert import Vector, fill_step_request
from skyhold.errors import Cancelled, DeadlineExceeded, SkyholdError, Unavailable, from_stream_error
from skyhold.replay import is_behind
from skyhold.result import BatchResult, StepResult, batch_results, stream_result
from skyhold.retry import call_with_retry
from skyhold.routing import batch_route, check_route, replica_of, routed, session_route
from skyhold.v1 import control_service_pb2 as pb

if TYPE_CHECKING:
    from skyhold.client import Client, Session

_Request = TypeVar("_Request")
_Response = TypeVar("_Response")
_Answer = TypeVar("_Answer", covariant=True)
_monotonic = time.monotonic


class _StreamCall(Protocol[_Answer]):
    """What the lockstep uses of grpcio's stream call. grpc-stubs types the
    call as an iterator of answers only, but it is a `grpc.Future` as well,
    and `close` waits on its done callback."""

    def __next__(self) -> _Answer: ...

    def cancel(self) -> bool: ...

    def add_done_callback(self, fn: Callable[[object], None]) -> None: ...

    def initial_metadata(self) -> Iterable[tuple[str, object]] | None: ...


class _Lockstep(Generic[_Request, _Response]):
    """One bidirectional call driven in lockstep, reopened on transient failure."""

    def __init__(
        self,
        client: Client,
        method: grpc.StreamStreamMultiCallable[_Request, _Response],
        step_timeout: float | None,
        stream_timeout: float,
        route: str | None,
        opening: tuple[_Request, Callable[[_Response], None]] | None = None,
    ) -> None:
        self._client = client
        # A message every call starts with (a formation's open), and what
        # reads its answer; sent again on every reconnect.
        self._opening = opening
        self.route = check_route(route)
        # The replica of the call open now, read from its headers once.
        self.replica: str | None = None
        self._replica_read = False
        self._method = method
        self.step_timeout = float(step_timeout if step_timeout is not None else client.timeout)
        if not self.step_timeout > 0 or not stream_timeout > 0:
            raise ValueError("step_timeout and stream_timeout must be positive")
        self._stream_timeout = float(stream_timeout)
        self._call: _StreamCall[_Response] | None = None
        # None ends the request iterator that gRPC reads from.
        self._requests: queue.SimpleQueue[_Request | None] | None = None
        self._waiting_since: float | None = None
        # The call the watchdog cancelled, so that its failure reads as a timeout
        # even when the cancel lands just after an answer.
        self._timed_out_call: object = None
        self._closed = threading.Event()
        self._exchange_lock = threading.Lock()
        self._watchdog: threading.Thread | None = None
        self.reconnects = 0

    def _open(self) -> None:
        self._requests = queue.SimpleQueue()
        requests = iter(self._requests.get, None)
        metadata = routed(self._client.metadata, self.route)
        call = self._method(requests, timeout=self._stream_timeout, metadata=metadata)
        self._call = cast("_StreamCall[_Response]", call)
        self._replica_read = False
        if self._watchdog is None:
            self._watchdog = threading.Thread(target=self._watch, name="skyhold-stream-watchdog", daemon=True)
            self._watchdog.start()

    def _watch(self) -> None:
        # One cheap thread per stream rather than a timer per step: a step
        # that waits too long gets its call cancelled, and is then retried.
        interval = min(0.1, self.step_timeout / 4)
        while not self._closed.wait(interval):
            started = self._waiting_since
            call = self._call
            if started is not None and call is not None and time.monotonic() - started > self.step_timeout:
                self._timed_out_call = call
                call.cancel()

    def _drop(self) -> None:
        if self._requests is not None:
            self._requests.put(None)  # frees the thread gRPC uses to read requests
        if self._call is not None:
            self._call.cancel()
        self._call = None
        self._requests = None

    def route_by(self, route: str | None) -> None:
        """Routes the stream by `route` unless it has a route already."""
        if self.route is None:
            self.route = route

    def exchange(self, message: _Request) -> _Response:
        with self._exchange_lock:
            if self._closed.is_set():
                raise ValueError("the stream is closed")
            # The first attempt runs inline (no closure, no retry state): this
            # is every step but the rare one that meets a broken stream.
            try:
                return self._attempt(message)
            except SkyholdError as error:
                failure = error
            return self._retry(message, failure)

    def _retry(self, message: _Request, failure: SkyholdError) -> _Response:
        """Goes on after a failed first attempt, as `call_with_retry` would
        have: the same policy, and every further attempt is a reconnect."""

        def attempt() -> _Response:
            self.reconnects += 1
            return self._attempt(message)

        return call_with_retry(self._client.retry, attempt, failed=failure)

    def connect(self) -> None:
        """Opens the call now (with its opening message), under the retry policy."""
        with self._exchange_lock:
            if self._call is None:
                call_with_retry(self._client.retry, self._connect)

    def _connect(self) -> None:
        if self._call is None:
            self._open()
            if self._opening is not None:
                message, read = self._opening
                read(self._roundtrip(message))

    def _attempt(self, message: _Request) -> _Response:
        self._connect()
        return self._roundtrip(message)

    def _roundtrip(self, message: _Request) -> _Response:
        call, requests = self._call, self._requests
        assert call is not None and requests is not None
        self._waiting_since = _monotonic()
        requests.put(message)
        try:
            answer = next(call)
            if not self._replica_read:
                # The headers came before the first answer: no wait.
                self.replica = replica_of(call.initial_metadata())
                self._replica_read = True
            return answer
        except StopIteration:
            self._drop()
            raise Unavailable("the server ended the stream") from None
        except grpc.RpcError as error:
            timed_out = self._timed_out_call is call
            self._drop()
            if timed_out:
                raise DeadlineExceeded(f"no answer within step_timeout={self.step_timeout} s") from None
            if self._closed.is_set():
                raise Cancelled("the stream was closed") from None
            raise from_stream_error(error) from None
        finally:
            self._waiting_since = None

    def close(self) -> None:
        """Half-closes the stream and waits (up to step_timeout) for the server to end it."""
        if self._closed.is_set():
            return
        with self._exchange_lock:
            self._closed.set()
            call, requests = self._call, self._requests
            self._call, self._requests = None, None
            if call is None:
                return
            done = threading.Event()
            call.add_done_callback(lambda _: done.set())
            assert requests is not None
            requests.put(None)
            if not done.wait(self.step_timeout):
                call.cancel()


def _step(
    lockstep: _Lockstep[pb.StepStreamRequest, pb.StepStreamResponse],
    session: Session,
    dt: float,
    attitude: Vector,
    reference: Vector,
    gyro: Vector | None,
    airspeed: float | None,
    reference_rates: Vector | None,
) -> StepResult:
    # The request is built inside its stream message rather than built and
    # copied in: `Session.request` followed by `send` costs twice as much.
    lockstep.route_by(session_route(session.session_id))
    message = pb.StepStreamRequest()
    session_id, sequence = session.session_id, session.take_sequence()
    fill_step_request(message.step, session_id, sequence, dt, attitude, reference, gyro, airspeed, reference_rates)
    session._sent(message.step)

    def send(request: pb.StepRequest) -> StepResult:
        answer = lockstep.exchange(pb.StepStreamRequest(step=request))
        result = stream_result(request.session_id, request.sequence, answer)
        session._settle(result.raw)
        return result

    def answer() -> StepResult:
        return stream_result(session_id, sequence, lockstep.exchange(message))

    try:
        try:
            result = answer()
        except SkyholdError as error:
            # A step the stream answered UNAVAILABLE (another replica still
            # holds the session) is sent again on the same stream, under the
            # client's retry policy, as a unary step would be.
            if not lockstep._client.retry.retryable(error):
                raise
            result = call_with_retry(lockstep._client.retry, answer, failed=error)
    except SkyholdError as error:
        if not is_behind(error):
            raise
        return session._step_replaying(message.step, send)
    session._settle(result.raw)
    return result


class StepStream:
    """A lockstep `StepStream` that may carry steps of any sessions, routed
    by `route` (default: the session of its first step)."""

    def __init__(
        self,
        client: Client,
        *,
        step_timeout: float | None = None,
        stream_timeout: float = 3600.0,
        route: str | None = None,
    ) -> None:
        self._lockstep = _Lockstep(client, client.stub.StepStream, step_timeout, stream_timeout, route)

    def __enter__(self) -> StepStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def reconnects(self) -> int:
        """How many times a step was resent on a reopened stream."""
        return self._lockstep.reconnects

    @property
    def replica(self) -> str | None:
        """The replica answering this stream (its `x-skyhold-replica`)."""
        return self._lockstep.replica

    def send(self, request: pb.StepRequest) -> StepResult:
        """Sends one prepared request (see `Session.request`) and waits for its answer."""
        self._lockstep.route_by(session_route(request.session_id))
        response = self._lockstep.exchange(pb.StepStreamRequest(step=request))
        result = stream_result(request.session_id, request.sequence, response)
        self._lockstep._client._settle(result.raw)
        return result

    def step(
        self,
        session: Session,
        dt: float,
        attitude: Vector,
        reference: Vector,
        *,
        gyro: Vector | None = None,
        airspeed: float | None = None,
        reference_rates: Vector | None = None,
    ) -> StepResult:
        """Steps `session` once over this stream (arguments as `Session.step`)."""
        return _step(self._lockstep, session, dt, attitude, reference, gyro, airspeed, reference_rates)

    def close(self) -> None:
        self._lockstep.close()


class SessionStream:
    """A lockstep stream bound to one session, with `Session.step`'s signature."""

    def __init__(self, session: Session, *, step_timeout: float | None = None, stream_timeout: float = 3600.0) -> None:
        self.session = session
        self._stream = StepStream(
            session.client,
            step_timeout=step_timeout,
            stream_timeout=stream_timeout,
            route=session_route(session.session_id),
        )
        self._lockstep = self._stream._lockstep

    def __enter__(self) -> SessionStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def reconnects(self) -> int:
        return self._stream.reconnects

    @property
    def replica(self) -> str | None:
        """The replica answering this stream (its `x-skyhold-replica`)."""
        return self._stream.replica

    def send(self, request: pb.StepRequest) -> StepResult:
        return self._stream.send(request)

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
        """Steps once; same arguments, result and errors as `Session.step`."""
        return _step(self._lockstep, self.session, dt, attitude, reference, gyro, airspeed, reference_rates)

    def close(self) -> None:
        self._stream.close()


class BatchStream:
    """A lockstep `StepBatchStream`: one batch out, its results back; routed
    by `route` (default: the first session of its first batch)."""

    def __init__(
        self,
        client: Client,
        *,
        step_timeout: float | None = None,
        stream_timeout: float = 3600.0,
        route: str | None = None,
    ) -> None:
        self._lockstep = _Lockstep(client, client.stub.StepBatchStream, step_timeout, stream_timeout, route)

    def __enter__(self) -> BatchStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def replica(self) -> str | None:
        """The replica answering this stream (its `x-skyhold-replica`)."""
        return self._lockstep.replica

    def step_batch(self, requests: Iterable[pb.StepRequest], *, return_errors: bool = False) -> list[BatchResult]:
        """As `Client.step_batch`, over this stream."""
        batch = pb.StepBatchRequest(steps=list(requests))
        self._lockstep.route_by(batch_route(batch.steps, None))
        response = self._lockstep.exchange(pb.StepBatchStreamRequest(batch=batch))
        for item in response.batch.results:
            if item.WhichOneof("result") == "step":
                self._lockstep._client._settle(item.step)
        return batch_results(response.batch, len(batch.steps), return_errors)

    def close(self) -> None:
        self._lockstep.close()
