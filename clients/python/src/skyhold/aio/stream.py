"""The asyncio lockstep streams, with the reopen-and-resend behaviour of
`skyhold.stream`. A step's wait is bounded by a timeout around its own
exchange, where the synchronous streams need a watchdog thread.
"""

from __future__ import annotations

import asyncio
import sys
from collections.abc import Awaitable, Iterable
from typing import TYPE_CHECKING, Generic, TypeVar, cast

import grpc

from skyhold.convert import Vector, fill_step_request
from skyhold.errors import DeadlineExceeded, SkyholdError, Unavailable, from_stream_error
from skyhold.replay import is_behind
from skyhold.result import BatchResult, StepResult, batch_results, stream_result
from skyhold.retry import call_with_retry_async
from skyhold.routing import batch_route, check_route, replica_of, routed, session_route
from skyhold.v1 import control_service_pb2 as pb

if TYPE_CHECKING:
    from skyhold.aio.client import AsyncClient, AsyncSession

_T = TypeVar("_T")
_Request = TypeVar("_Request")
_Response = TypeVar("_Response")


async def _bounded(awaitable: Awaitable[_T], seconds: float) -> _T:
    if sys.version_info >= (3, 11):
        async with asyncio.timeout(seconds):
            return await awaitable
    return await asyncio.wait_for(awaitable, seconds)


class _AsyncLockstep(Generic[_Request, _Response]):
    """The asyncio form of `skyhold.stream`'s lockstep call."""

    def __init__(
        self,
        client: AsyncClient,
        method: grpc.aio.StreamStreamMultiCallable[_Request, _Response],
        step_timeout: float | None,
        stream_timeout: float,
        route: str | None,
    ) -> None:
        self._client = client
        self.route = check_route(route)
        # The replica of the call open now, read from its headers once.
        self.replica: str | None = None
        self._replica_read = False
        self._method = method
        self.step_timeout = float(step_timeout if step_timeout is not None else client.timeout)
        if not self.step_timeout > 0 or not stream_timeout > 0:
            raise ValueError("step_timeout and stream_timeout must be positive")
        self._stream_timeout = float(stream_timeout)
        self._call: grpc.aio.StreamStreamCall[_Request, _Response] | None = None
        self._lock = asyncio.Lock()
        self._closed = False
        self.reconnects = 0

    def _drop(self) -> None:
        if self._call is not None:
            self._call.cancel()
        self._call = None

    def route_by(self, route: str | None) -> None:
        """Routes the stream by `route` unless it has a route already."""
        if self.route is None:
            self.route = route

    async def exchange(self, message: _Request) -> _Response:
        async with self._lock:
            if self._closed:
                raise ValueError("the stream is closed")
            first = True

            async def attempt() -> _Response:
                nonlocal first
                if not first:
                    self.reconnects += 1
                first = False
                if self._call is None:
                    metadata = routed(self._client.metadata, self.route)
                    self._call = self._method(timeout=self._stream_timeout, metadata=metadata)
                    self._replica_read = False
                call = self._call
                try:
                    response = await _bounded(self._exchange_once(call, message), self.step_timeout)
                except (asyncio.TimeoutError, TimeoutError):
                    self._drop()
                    raise DeadlineExceeded(f"no answer within step_timeout={self.step_timeout} s") from None
                except grpc.RpcError as error:
                    self._drop()
                    raise from_stream_error(error) from None
                except asyncio.InvalidStateError:
                    self._drop()
                    raise Unavailable("the stream had already ended") from None
                if response is grpc.aio.EOF:
                    self._drop()
                    raise Unavailable("the server ended the stream")
                if not self._replica_read:
                    # The headers came before the first answer: no wait.
                    self.replica = replica_of(await call.initial_metadata())
                    self._replica_read = True
                # grpc-stubs types a read as `object` (EOF's type) or the answer.
                return cast(_Response, response)

            return await call_with_retry_async(self._client.retry, attempt)

    @staticmethod
    async def _exchange_once(call: grpc.aio.StreamStreamCall[_Request, _Response], message: _Request) -> object:
        await call.write(message)
        return await call.read()

    async def close(self) -> None:
        async with self._lock:
            if self._closed:
                return
            self._closed = True
            call, self._call = self._call, None
            if call is None:
                return
            try:
                await _bounded(call.done_writing(), self.step_timeout)
                while await _bounded(call.read(), self.step_timeout) is not grpc.aio.EOF:
                    pass
            except (asyncio.TimeoutError, TimeoutError, grpc.RpcError, asyncio.InvalidStateError):
                call.cancel()


class AsyncStepStream:
    """The asyncio form of `StepStream` (`async with`)."""

    def __init__(
        self,
        client: AsyncClient,
        *,
        step_timeout: float | None = None,
        stream_timeout: float = 3600.0,
        route: str | None = None,
    ) -> None:
        self._lockstep = _AsyncLockstep(client, client.stub.StepStream, step_timeout, stream_timeout, route)

    async def __aenter__(self) -> AsyncStepStream:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    @property
    def reconnects(self) -> int:
        return self._lockstep.reconnects

    @property
    def replica(self) -> str | None:
        """As `StepStream.replica`."""
        return self._lockstep.replica

    async def send(self, request: pb.StepRequest) -> StepResult:
        self._lockstep.route_by(session_route(request.session_id))
        response = await self._lockstep.exchange(pb.StepStreamRequest(step=request))
        result = stream_result(request.session_id, request.sequence, response)
        self._lockstep._client._settle(result.raw)
        return result

    async def step(
        self,
        session: AsyncSession,
        dt: float,
        attitude: Vector,
        reference: Vector,
        *,
        gyro: Vector | None = None,
        airspeed: float | None = None,
        reference_rates: Vector | None = None,
    ) -> StepResult:
        # Built inside its stream message, as `StepStream.step` does.
        self._lockstep.route_by(session_route(session.session_id))
        message = pb.StepStreamRequest()
        session_id, sequence = session.session_id, session.take_sequence()
        fill_step_request(message.step, session_id, sequence, dt, attitude, reference, gyro, airspeed, reference_rates)
        session._replay.sent(message.step)

        async def answer() -> StepResult:
            return stream_result(session_id, sequence, await self._lockstep.exchange(message))

        retry = self._lockstep._client.retry
        try:
            try:
                result = await answer()
            except SkyholdError as error:
                # As in `StepStream.step`: a step answered UNAVAILABLE is sent again.
                if not retry.retryable(error):
                    raise
                result = await call_with_retry_async(retry, answer, failed=error)
        except SkyholdError as error:
            if not is_behind(error):
                raise
            return await session._step_replaying(message.step, self.send)
        session._replay.settled(result.raw)
        return result

    async def close(self) -> None:
        await self._lockstep.close()


class AsyncSessionStream:
    """The asyncio form of `SessionStream` (`async with`)."""

    def __init__(
        self, session: AsyncSession, *, step_timeout: float | None = None, stream_timeout: float = 3600.0
    ) -> None:
        self.session = session
        self._stream = AsyncStepStream(
            session.client,
            step_timeout=step_timeout,
            stream_timeout=stream_timeout,
            route=session_route(session.session_id),
        )

    async def __aenter__(self) -> AsyncSessionStream:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    @property
    def reconnects(self) -> int:
        return self._stream.reconnects

    @property
    def replica(self) -> str | None:
        return self._stream.replica

    async def send(self, request: pb.StepRequest) -> StepResult:
        return await self._stream.send(request)

    async def step(
        self,
        dt: float,
        attitude: Vector,
        reference: Vector,
        *,
        gyro: Vector | None = None,
        airspeed: float | None = None,
        reference_rates: Vector | None = None,
    ) -> StepResult:
        return await self._stream.step(
            self.session, dt, attitude, reference, gyro=gyro, airspeed=airspeed, reference_rates=reference_rates
        )

    async def close(self) -> None:
        await self._stream.close()


class AsyncBatchStream:
    """The asyncio form of `BatchStream` (`async with`)."""

    def __init__(
        self,
        client: AsyncClient,
        *,
        step_timeout: float | None = None,
        stream_timeout: float = 3600.0,
        route: str | None = None,
    ) -> None:
        self._lockstep = _AsyncLockstep(client, client.stub.StepBatchStream, step_timeout, stream_timeout, route)

    async def __aenter__(self) -> AsyncBatchStream:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    @property
    def replica(self) -> str | None:
        return self._lockstep.replica

    async def step_batch(self, requests: Iterable[pb.StepRequest], *, return_errors: bool = False) -> list[BatchResult]:
        batch = pb.StepBatchRequest(steps=list(requests))
        self._lockstep.route_by(batch_route(batch.steps, None))
        response = await self._lockstep.exchange(pb.StepBatchStreamRequest(batch=batch))
        for item in response.batch.results:
            if item.WhichOneof("result") == "step":
                self._lockstep._client._settle(item.step)
        return batch_results(response.batch, len(batch.steps), return_errors)

    async def close(self) -> None:
        await self._lockstep.close()
