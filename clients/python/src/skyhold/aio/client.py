"""The asyncio client: sessions, unary and batch stepping, safe retries, as
`skyhold.client` has them, with coroutines."""

from __future__ import annotations

import weakref
from collections.abc import AsyncIterator, Awaitable, Callable, Generator, Iterable, Sequence
from types import TracebackType
from typing import Any, TypeVar

import grpc

from skyhold import convert
from skyhold.aio.stream import AsyncBatchStream, AsyncSessionStream, AsyncStepStream
from skyhold.channel import TlsLike, aio_channel, metadata
from skyhold.convert import AirframeLike, ConfigLike, Vector
from skyhold.errors import AlreadyExists, NotFound, SkyholdError, from_rpc_error
from skyhold.replay import ReplayLog, is_behind
from skyhold.result import BatchResult, SessionInfo, StepResult, batch_results
from skyhold.retry import NO_RETRY, RetryPolicy, call_with_retry_async, created_by_lost_attempt
from skyhold.routing import batch_route, replica_of, routed, session_route
from skyhold.v1 import control_service_pb2 as pb
from skyhold.v1 import control_service_pb2_grpc as pb_grpc

_Request = TypeVar("_Request")
_Response = TypeVar("_Response")


class AsyncClient:
    """The asyncio form of `Client`; same arguments. Use `async with`, or
    `await client.close()`."""

    def __init__(
        self,
        address: str,
        *,
        token: str | None = None,
        tls: TlsLike = None,
        timeout: float = 5.0,
        retry: RetryPolicy = RetryPolicy(),
        options: Sequence[tuple[str, object]] | None = None,
        channel: grpc.aio.Channel | None = None,
    ) -> None:
        if not timeout > 0:
            raise ValueError("timeout must be positive")
        self.address = address
        self.timeout = float(timeout)
        self.retry = retry
        self.metadata = metadata(token)
        self._owns_channel = channel is None
        self.channel = channel if channel is not None else aio_channel(address, tls, options)
        self.stub = pb_grpc.ControlServiceStub(self.channel)
        self.last_replica: str | None = None
        # As `Client._sessions`: every answer tells its session how far it is durable.
        self._sessions: weakref.WeakValueDictionary[str, AsyncSession] = weakref.WeakValueDictionary()

    async def close(self) -> None:
        if self._owns_channel:
            await self.channel.close()

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    def __repr__(self) -> str:
        return f"AsyncClient({self.address!r})"

    async def _unary(
        self,
        method: grpc.aio.UnaryUnaryMultiCallable[_Request, _Response],
        request: _Request,
        *,
        route: str | None = None,
        retry: RetryPolicy | None = None,
        on_retry: Callable[[SkyholdError], None] | None = None,
    ) -> _Response:
        metadata = routed(self.metadata, route)

        async def attempt() -> _Response:
            call = method(request, timeout=self.timeout, metadata=metadata)
            try:
                response = await call
                self.last_replica = replica_of(await call.initial_metadata())
                return response
            except grpc.RpcError as error:
                raise from_rpc_error(error) from None

        return await call_with_retry_async(retry or self.retry, attempt, on_retry=on_retry)

    def create_session(
        self,
        kind: str = "composite",
        *,
        preset: str = "default",
        session_id: str | None = None,
        config: ConfigLike = None,
        airframe: AirframeLike = None,
    ) -> _PendingSession:
        """As `Client.create_session`. Await it for the `AsyncSession`, or use
        it directly in `async with` to delete the session on exit."""
        return _PendingSession(lambda: self._create(kind, preset, session_id, config, airframe))

    async def _create(
        self, kind: str, preset: str, session_id: str | None, config: ConfigLike, airframe: AirframeLike
    ) -> AsyncSession:
        request = convert.create_session_request(kind, preset, session_id, config, airframe)
        retried: list[SkyholdError] = []
        try:
            response = await self._unary(
                self.stub.CreateSession,
                request,
                route=session_route(session_id),
                retry=None if session_id else NO_RETRY,
                on_retry=retried.append,
            )
        except AlreadyExists:
            if not retried:
                raise
            lookup = pb.GetSessionRequest(session_id=request.session_id)
            found = (await self._unary(self.stub.GetSession, lookup, route=session_route(session_id))).session
            if not created_by_lost_attempt(found, request):
                raise
            return AsyncSession(self, SessionInfo.from_proto(found))
        return AsyncSession(self, SessionInfo.from_proto(response.session))

    def get_session(self, session_id: str) -> _PendingSession:
        """Attaches to an existing session (awaitable, or `async with`)."""

        async def attach() -> AsyncSession:
            return AsyncSession(self, await self.session_info(session_id))

        return _PendingSession(attach)

    async def session_info(self, session_id: str) -> SessionInfo:
        response = await self._unary(
            self.stub.GetSession, pb.GetSessionRequest(session_id=session_id), route=session_route(session_id)
        )
        return SessionInfo.from_proto(response.session)

    async def list_sessions(self, *, page_size: int = 100) -> AsyncIterator[SessionInfo]:
        """Every session, in id order, fetched a page at a time (`async for`)."""
        token = ""
        while True:
            response = await self._unary(
                self.stub.ListSessions, pb.ListSessionsRequest(page_size=page_size, page_token=token)
            )
            for info in response.sessions:
                yield SessionInfo.from_proto(info)
            token = response.next_page_token
            if not token:
                return

    async def reset_session(self, session_id: str) -> SessionInfo:
        response = await self._unary(
            self.stub.ResetSession, pb.ResetSessionRequest(session_id=session_id), route=session_route(session_id)
        )
        return SessionInfo.from_proto(response.session)

    async def delete_session(self, session_id: str) -> None:
        retried: list[SkyholdError] = []
        try:
            await self._unary(
                self.stub.DeleteSession,
                pb.DeleteSessionRequest(session_id=session_id),
                route=session_route(session_id),
                on_retry=retried.append,
            )
        except NotFound:
            if not retried:
                raise

    async def send_step(self, request: pb.StepRequest) -> StepResult:
        result = StepResult.from_proto(
            await self._unary(self.stub.Step, request, route=session_route(request.session_id))
        )
        self._settle(result.raw)
        return result

    def _settle(self, response: pb.StepResponse) -> None:
        session = self._sessions.get(response.session_id)
        if session is not None:
            session._replay.settled(response)

    async def step_batch(
        self, requests: Iterable[pb.StepRequest], *, return_errors: bool = False, route: str | None = None
    ) -> list[BatchResult]:
        """As `Client.step_batch`."""
        request = pb.StepBatchRequest(steps=list(requests))
        response = await self._unary(self.stub.StepBatch, request, route=batch_route(request.steps, route))
        for item in response.results:
            if item.WhichOneof("result") == "step":
                self._settle(item.step)
        return batch_results(response, len(request.steps), return_errors)

    def stream(
        self, *, step_timeout: float | None = None, stream_timeout: float = 3600.0, route: str | None = None
    ) -> AsyncStepStream:
        return AsyncStepStream(self, step_timeout=step_timeout, stream_timeout=stream_timeout, route=route)

    def batch_stream(
        self, *, step_timeout: float | None = None, stream_timeout: float = 3600.0, route: str | None = None
    ) -> AsyncBatchStream:
        return AsyncBatchStream(self, step_timeout=step_timeout, stream_timeout=stream_timeout, route=route)


class _PendingSession:
    """An `AsyncSession` on its way: await it, or `async with` it."""

    def __init__(self, factory: Callable[[], Awaitable[AsyncSession]]) -> None:
        self._factory = factory
        self._session: AsyncSession | None = None

    def __await__(self) -> Generator[Any, None, AsyncSession]:
        return self._factory().__await__()

    async def __aenter__(self) -> AsyncSession:
        self._session = await self._factory()
        return self._session

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        assert self._session is not None
        await self._session.__aexit__(exc_type, exc, tb)


class AsyncSession:
    """The asyncio form of `Session`."""

    def __init__(self, client: AsyncClient, info: SessionInfo) -> None:
        self.client = client
        self.info = info
        self.session_id = info.session_id
        self.kind = info.kind
        self._last_sequence = info.last_sequence
        self._replay = ReplayLog(info.last_sequence)
        client._sessions[self.session_id] = self

    def __repr__(self) -> str:
        return f"AsyncSession({self.session_id!r}, kind={self.kind!r})"

    async def __aenter__(self) -> AsyncSession:
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        try:
            await self.delete()
        except NotFound:
            pass
        except SkyholdError:
            if exc_type is None:
                raise

    @property
    def next_sequence(self) -> int:
        return self._last_sequence + 1

    def _follow(self, info: SessionInfo) -> SessionInfo:
        self.info = info
        self._last_sequence = max(self._last_sequence, info.last_sequence)
        return info

    async def get(self) -> SessionInfo:
        return self._follow(await self.client.session_info(self.session_id))

    async def reset(self) -> SessionInfo:
        info = await self.client.reset_session(self.session_id)
        self._replay.reset()
        return self._follow(info)

    async def delete(self) -> None:
        await self.client.delete_session(self.session_id)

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
        """As `Session.request`."""
        request = pb.StepRequest()
        convert.fill_step_request(
            request, self.session_id, self.take_sequence(), dt, attitude, reference, gyro, airspeed, reference_rates
        )
        self._replay.sent(request)
        return request

    @property
    def unsettled(self) -> int:
        """As `Session.unsettled`."""
        return len(self._replay)

    async def replay(self, send: Callable[[pb.StepRequest], Awaitable[StepResult]] | None = None) -> int:
        """As `Session.replay`."""
        resend = self._replay.after(self.session_id, (await self.get()).last_sequence)
        for request in resend:
            await (send or self.client.send_step)(request)
        return len(resend)

    async def _step_replaying(
        self, request: pb.StepRequest, send: Callable[[pb.StepRequest], Awaitable[StepResult]]
    ) -> StepResult:
        try:
            return await send(request)
        except SkyholdError as error:
            if not is_behind(error):
                raise
        await self.replay(send)
        request.previous_sequence = 0
        return await send(request)

    def take_sequence(self) -> int:
        """As `Session.take_sequence` (the event loop is single-threaded, so no lock)."""
        self._last_sequence += 1
        return self._last_sequence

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
        """As `Session.step`."""
        request = self.request(dt, attitude, reference, gyro=gyro, airspeed=airspeed, reference_rates=reference_rates)
        return await self._step_replaying(request, self.client.send_step)

    def stream(self, *, step_timeout: float | None = None, stream_timeout: float = 3600.0) -> AsyncSessionStream:
        return AsyncSessionStream(self, step_timeout=step_timeout, stream_timeout=stream_timeout)
