"""The asyncio client: the same shape as `skyhold.Client`, with coroutines.

    async with AsyncClient("127.0.0.1:50051") as client:
        async with client.create_session("composite") as session:
            result = await session.step(0.01, attitude, reference)
            async with session.stream() as stream:
                result = await stream.step(0.01, attitude, reference)
"""

from __future__ import annotations

import asyncio
import sys
from typing import Any, AsyncIterator, Awaitable, Callable, Generator, Iterable, Optional, Sequence

import grpc

from skyhold import convert
from skyhold.channel import TlsLike, aio_channel, metadata
from skyhold.convert import ConfigLike, Vector
from skyhold.errors import AlreadyExists, DeadlineExceeded, NotFound, SkyholdError, Unavailable, from_rpc_error
from skyhold.result import BatchResult, SessionInfo, StepResult, batch_results
from skyhold.retry import NO_RETRY, RetryPolicy, call_with_retry_async
from skyhold.stream import _result
from skyhold.v1 import control_service_pb2 as pb
from skyhold.v1 import control_service_pb2_grpc as pb_grpc

if sys.version_info >= (3, 11):
    _timeout = asyncio.timeout
else:  # pragma: no cover
    _timeout = None


async def _bounded(awaitable: Awaitable[Any], seconds: float) -> Any:
    if _timeout is not None:
        async with _timeout(seconds):
            return await awaitable
    return await asyncio.wait_for(awaitable, seconds)


class AsyncClient:
    """The asyncio form of `Client`; same arguments. Use `async with`, or
    `await client.close()`."""

    def __init__(
        self,
        address: str,
        *,
        token: Optional[str] = None,
        tls: TlsLike = None,
        timeout: float = 5.0,
        retry: RetryPolicy = RetryPolicy(),
        options: Optional[Sequence[tuple[str, object]]] = None,
        channel: Optional[grpc.aio.Channel] = None,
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

    async def close(self) -> None:
        if self._owns_channel:
            await self.channel.close()

    async def __aenter__(self) -> "AsyncClient":
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    def __repr__(self) -> str:
        return f"AsyncClient({self.address!r})"

    async def _unary(self, method, request, *, retry: Optional[RetryPolicy] = None, on_retry=None):
        async def attempt():
            try:
                return await method(request, timeout=self.timeout, metadata=self.metadata)
            except grpc.RpcError as error:
                raise from_rpc_error(error) from None

        return await call_with_retry_async(retry or self.retry, attempt, on_retry=on_retry)

    def create_session(
        self,
        kind: str = "composite",
        *,
        preset: str = "default",
        session_id: Optional[str] = None,
        config: ConfigLike = None,
    ) -> "_PendingSession":
        """As `Client.create_session`. Await it for the `AsyncSession`, or use
        it directly in `async with` to delete the session on exit."""
        return _PendingSession(lambda: self._create(kind, preset, session_id, config))

    async def _create(self, kind: str, preset: str, session_id: Optional[str], config: ConfigLike) -> "AsyncSession":
        request = pb.CreateSessionRequest(session_id=session_id or "", kind=convert.kind_value(kind), preset=preset or "")
        message = convert.controller_config(kind, config)
        if message is not None:
            request.config.CopyFrom(message)
        retried: list[SkyholdError] = []
        try:
            response = await self._unary(
                self.stub.CreateSession,
                request,
                retry=None if session_id else NO_RETRY,
                on_retry=retried.append,
            )
        except AlreadyExists:
            if not retried:
                raise
            info = (await self._unary(self.stub.GetSession, pb.GetSessionRequest(session_id=request.session_id))).session
            if info.step_count != 0 or info.kind != request.kind:
                raise
            return AsyncSession(self, SessionInfo.from_proto(info))
        return AsyncSession(self, SessionInfo.from_proto(response.session))

    def get_session(self, session_id: str) -> "_PendingSession":
        """Attaches to an existing session (awaitable, or `async with`)."""

        async def attach() -> AsyncSession:
            return AsyncSession(self, await self.session_info(session_id))

        return _PendingSession(attach)

    async def session_info(self, session_id: str) -> SessionInfo:
        response = await self._unary(self.stub.GetSession, pb.GetSessionRequest(session_id=session_id))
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
        response = await self._unary(self.stub.ResetSession, pb.ResetSessionRequest(session_id=session_id))
        return SessionInfo.from_proto(response.session)

    async def delete_session(self, session_id: str) -> None:
        retried: list[SkyholdError] = []
        try:
            await self._unary(
                self.stub.DeleteSession, pb.DeleteSessionRequest(session_id=session_id), on_retry=retried.append
            )
        except NotFound:
            if not retried:
                raise

    async def send_step(self, request: pb.StepRequest) -> StepResult:
        return StepResult.from_proto(await self._unary(self.stub.Step, request))

    async def step_batch(self, requests: Iterable[pb.StepRequest], *, return_errors: bool = False) -> list[BatchResult]:
        """As `Client.step_batch`."""
        request = pb.StepBatchRequest(steps=list(requests))
        response = await self._unary(self.stub.StepBatch, request)
        return batch_results(response, len(request.steps), return_errors)

    def stream(self, *, step_timeout: Optional[float] = None, stream_timeout: float = 3600.0) -> "AsyncStepStream":
        return AsyncStepStream(self, step_timeout=step_timeout, stream_timeout=stream_timeout)

    def batch_stream(self, *, step_timeout: Optional[float] = None, stream_timeout: float = 3600.0) -> "AsyncBatchStream":
        return AsyncBatchStream(self, step_timeout=step_timeout, stream_timeout=stream_timeout)


class _PendingSession:
    """An `AsyncSession` on its way: await it, or `async with` it."""

    def __init__(self, factory: Callable[[], Awaitable["AsyncSession"]]) -> None:
        self._factory = factory
        self._session: Optional[AsyncSession] = None

    def __await__(self) -> Generator[Any, None, "AsyncSession"]:
        return self._factory().__await__()

    async def __aenter__(self) -> "AsyncSession":
        self._session = await self._factory()
        return self._session

    async def __aexit__(self, exc_type, exc, tb) -> None:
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

    def __repr__(self) -> str:
        return f"AsyncSession({self.session_id!r}, kind={self.kind!r})"

    async def __aenter__(self) -> "AsyncSession":
        return self

    async def __aexit__(self, exc_type, exc, tb) -> None:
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
        return self._follow(await self.client.reset_session(self.session_id))

    async def delete(self) -> None:
        await self.client.delete_session(self.session_id)

    def request(
        self,
        dt: float,
        attitude: Vector,
        reference: Vector,
        *,
        gyro: Optional[Vector] = None,
        airspeed: Optional[float] = None,
        reference_rates: Optional[Vector] = None,
    ) -> pb.StepRequest:
        """As `Session.request` (the event loop is single-threaded, so no lock)."""
        self._last_sequence += 1
        request = pb.StepRequest()
        convert.fill_step_request(
            request, self.session_id, self._last_sequence, dt, attitude, reference, gyro, airspeed, reference_rates
        )
        return request

    async def step(
        self,
        dt: float,
        attitude: Vector,
        reference: Vector,
        *,
        gyro: Optional[Vector] = None,
        airspeed: Optional[float] = None,
        reference_rates: Optional[Vector] = None,
    ) -> StepResult:
        """As `Session.step`."""
        request = self.request(dt, attitude, reference, gyro=gyro, airspeed=airspeed, reference_rates=reference_rates)
        return await self.client.send_step(request)

    def stream(self, *, step_timeout: Optional[float] = None, stream_timeout: float = 3600.0) -> "AsyncSessionStream":
        return AsyncSessionStream(self, step_timeout=step_timeout, stream_timeout=stream_timeout)


class _AsyncLockstep:
    """The asyncio form of `skyhold.stream._Lockstep`."""

    def __init__(self, client: AsyncClient, method: Callable[..., Any], step_timeout: Optional[float], stream_timeout: float) -> None:
        self._client = client
        self._method = method
        self.step_timeout = float(step_timeout if step_timeout is not None else client.timeout)
        if not self.step_timeout > 0 or not stream_timeout > 0:
            raise ValueError("step_timeout and stream_timeout must be positive")
        self._stream_timeout = float(stream_timeout)
        self._call: Any = None
        self._lock = asyncio.Lock()
        self._closed = False
        self.reconnects = 0

    def _drop(self) -> None:
        if self._call is not None:
            self._call.cancel()
        self._call = None

    async def exchange(self, message: Any) -> Any:
        async with self._lock:
            if self._closed:
                raise ValueError("the stream is closed")
            first = [True]

            async def attempt() -> Any:
                if not first[0]:
                    self.reconnects += 1
                first[0] = False
                if self._call is None:
                    self._call = self._method(timeout=self._stream_timeout, metadata=self._client.metadata)
                try:
                    response = await _bounded(self._exchange_once(message), self.step_timeout)
                except (asyncio.TimeoutError, TimeoutError):
                    self._drop()
                    raise DeadlineExceeded(f"no answer within step_timeout={self.step_timeout} s") from None
                except grpc.RpcError as error:
                    self._drop()
                    raise from_rpc_error(error) from None
                except asyncio.InvalidStateError:
                    self._drop()
                    raise Unavailable("the stream had already ended") from None
                if response is grpc.aio.EOF:
                    self._drop()
                    raise Unavailable("the server ended the stream")
                return response

            return await call_with_retry_async(self._client.retry, attempt)

    async def _exchange_once(self, message: Any) -> Any:
        await self._call.write(message)
        return await self._call.read()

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

    def __init__(self, client: AsyncClient, *, step_timeout: Optional[float] = None, stream_timeout: float = 3600.0) -> None:
        self._lockstep = _AsyncLockstep(client, client.stub.StepStream, step_timeout, stream_timeout)

    async def __aenter__(self) -> "AsyncStepStream":
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    @property
    def reconnects(self) -> int:
        return self._lockstep.reconnects

    async def send(self, request: pb.StepRequest) -> StepResult:
        return _result(request.session_id, request.sequence, await self._lockstep.exchange(pb.StepStreamRequest(step=request)))

    async def step(
        self,
        session: AsyncSession,
        dt: float,
        attitude: Vector,
        reference: Vector,
        *,
        gyro: Optional[Vector] = None,
        airspeed: Optional[float] = None,
        reference_rates: Optional[Vector] = None,
    ) -> StepResult:
        # Built inside its stream message, as `StepStream.step` does.
        message = pb.StepStreamRequest()
        session._last_sequence += 1
        session_id, sequence = session.session_id, session._last_sequence
        convert.fill_step_request(
            message.step, session_id, sequence, dt, attitude, reference, gyro, airspeed, reference_rates
        )
        return _result(session_id, sequence, await self._lockstep.exchange(message))

    async def close(self) -> None:
        await self._lockstep.close()


class AsyncSessionStream:
    """The asyncio form of `SessionStream` (`async with`)."""

    def __init__(self, session: AsyncSession, *, step_timeout: Optional[float] = None, stream_timeout: float = 3600.0) -> None:
        self.session = session
        self._stream = AsyncStepStream(session.client, step_timeout=step_timeout, stream_timeout=stream_timeout)

    async def __aenter__(self) -> "AsyncSessionStream":
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    @property
    def reconnects(self) -> int:
        return self._stream.reconnects

    async def send(self, request: pb.StepRequest) -> StepResult:
        return await self._stream.send(request)

    async def step(
        self,
        dt: float,
        attitude: Vector,
        reference: Vector,
        *,
        gyro: Optional[Vector] = None,
        airspeed: Optional[float] = None,
        reference_rates: Optional[Vector] = None,
    ) -> StepResult:
        return await self._stream.step(
            self.session, dt, attitude, reference, gyro=gyro, airspeed=airspeed, reference_rates=reference_rates
        )

    async def close(self) -> None:
        await self._stream.close()


class AsyncBatchStream:
    """The asyncio form of `BatchStream` (`async with`)."""

    def __init__(self, client: AsyncClient, *, step_timeout: Optional[float] = None, stream_timeout: float = 3600.0) -> None:
        self._lockstep = _AsyncLockstep(client, client.stub.StepBatchStream, step_timeout, stream_timeout)

    async def __aenter__(self) -> "AsyncBatchStream":
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def step_batch(self, requests: Iterable[pb.StepRequest], *, return_errors: bool = False) -> list[BatchResult]:
        batch = pb.StepBatchRequest(steps=list(requests))
        response = await self._lockstep.exchange(pb.StepBatchStreamRequest(batch=batch))
        return batch_results(response.batch, len(batch.steps), return_errors)

    async def close(self) -> None:
        await self._lockstep.close()
