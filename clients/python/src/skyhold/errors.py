"""Typed exceptions for gRPC statuses and for per-item stream/batch errors.

A unary RPC fails with a gRPC status whose `grpc-status-details-bin` trailer
may carry a `google.rpc.Status` with `google.rpc.BadRequest` (or
`PreconditionFailure`) details; a stream or batch item fails with a
`skyhold.v1.StepError` carrying the code the unary RPC would have returned.
Both become the same exception classes, so callers handle one set.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple, cast

import grpc
from google.rpc import error_details_pb2, status_pb2

from skyhold.routing import replica_of
from skyhold.v1 import types_pb2

STATUS_DETAILS_KEY = "grpc-status-details-bin"

_CODES_BY_VALUE = {code.value[0]: code for code in grpc.StatusCode}


class FieldViolation(NamedTuple):
    """One invalid value, named by its field path (`attitude.roll`, `dt`)."""

    field: str
    description: str


class SkyholdError(Exception):
    """A call to the server failed.

    Attributes:
        code: the `grpc.StatusCode`.
        details: the status message.
        field_violations: every `(field, description)` the server named.
        status: the parsed `google.rpc.Status`, when the server sent one.
        index: for a batch item, its position in the request; else None.
        replica: the replica that refused the call (its `x-skyhold-replica`),
            when the server named one; None for a batch or stream item.
        retry_delay: seconds the server asked the client to wait before
            trying again (`google.rpc.RetryInfo`, or a stream or batch
            item's `retry_delay`), when it said; the retry policy honours it.
    """

    code: grpc.StatusCode = grpc.StatusCode.UNKNOWN
    replica: str | None = None
    retry_delay: float | None = None

    def __init__(
        self,
        details: str = "",
        *,
        code: grpc.StatusCode | None = None,
        field_violations: Iterable[tuple[str, str]] = (),
        status: status_pb2.Status | None = None,
        index: int | None = None,
    ) -> None:
        if code is not None:
            self.code = code
        self.details = details
        self.field_violations = [FieldViolation(f, d) for f, d in field_violations]
        self.status = status
        self.index = index
        super().__init__(self._describe())

    def _describe(self) -> str:
        text = f"{self.code.name}: {self.details}" if self.details else self.code.name
        # Servers often spell the violations in the message already.
        unsaid = [f"{v.field}: {v.description}" for v in self.field_violations]
        unsaid = [item for item in unsaid if item not in self.details]
        if unsaid:
            text += " [" + "; ".join(unsaid) + "]"
        if self.index is not None:
            text = f"item {self.index}: {text}"
        return text

    @property
    def fields(self) -> list[str]:
        """The violated field paths, in the server's order."""
        return [v.field for v in self.field_violations]


class InvalidArgument(SkyholdError):
    code = grpc.StatusCode.INVALID_ARGUMENT


class NotFound(SkyholdError):
    code = grpc.StatusCode.NOT_FOUND


class AlreadyExists(SkyholdError):
    code = grpc.StatusCode.ALREADY_EXISTS


class ResourceExhausted(SkyholdError):
    code = grpc.StatusCode.RESOURCE_EXHAUSTED


class FailedPrecondition(SkyholdError):
    code = grpc.StatusCode.FAILED_PRECONDITION


class Unavailable(SkyholdError):
    code = grpc.StatusCode.UNAVAILABLE


class DeadlineExceeded(SkyholdError):
    code = grpc.StatusCode.DEADLINE_EXCEEDED


class Unauthenticated(SkyholdError):
    code = grpc.StatusCode.UNAUTHENTICATED


class PermissionDenied(SkyholdError):
    code = grpc.StatusCode.PERMISSION_DENIED


class Cancelled(SkyholdError):
    code = grpc.StatusCode.CANCELLED


class Internal(SkyholdError):
    code = grpc.StatusCode.INTERNAL


_CLASSES: dict[grpc.StatusCode, type[SkyholdError]] = {
    cls.code: cls
    for cls in (
        InvalidArgument,
        NotFound,
        AlreadyExists,
        ResourceExhausted,
        FailedPrecondition,
        Unavailable,
        DeadlineExceeded,
        Unauthenticated,
        PermissionDenied,
        Cancelled,
        Internal,
    )
}


def status_code(value: int) -> grpc.StatusCode:
    """The `grpc.StatusCode` of a numeric code (UNKNOWN for unknown numbers)."""
    return _CODES_BY_VALUE.get(value, grpc.StatusCode.UNKNOWN)


def make_error(
    code: grpc.StatusCode,
    details: str = "",
    field_violations: Iterable[tuple[str, str]] = (),
    *,
    status: status_pb2.Status | None = None,
    index: int | None = None,
) -> SkyholdError:
    """The exception class for `code`, or `SkyholdError` itself for others."""
    cls = _CLASSES.get(code, SkyholdError)
    return cls(details, code=code, field_violations=field_violations, status=status, index=index)


def violations_of_status(status: status_pb2.Status) -> list[FieldViolation]:
    """Field violations in the `BadRequest` and `PreconditionFailure` details."""
    found: list[FieldViolation] = []
    for detail in status.details:
        # Unpack checks the type first and answers False for another one.
        bad = error_details_pb2.BadRequest()
        if detail.Unpack(bad):
            found.extend(FieldViolation(v.field, v.description) for v in bad.field_violations)
            continue
        failure = error_details_pb2.PreconditionFailure()
        if detail.Unpack(failure):
            found.extend(FieldViolation(v.subject, v.description) for v in failure.violations)
    return found


def retry_delay_of_status(status: status_pb2.Status) -> float | None:
    """The delay of a `RetryInfo` detail, in seconds, if there is one."""
    for detail in status.details:
        info = error_details_pb2.RetryInfo()
        if detail.Unpack(info) and info.HasField("retry_delay"):
            return info.retry_delay.ToTimedelta().total_seconds()
    return None


def parse_status_details(trailing_metadata: Iterable[tuple[str, object]] | None) -> status_pb2.Status | None:
    """The `google.rpc.Status` in the trailers, or None when absent or garbled."""
    for key, value in trailing_metadata or ():
        if key == STATUS_DETAILS_KEY and isinstance(value, (bytes, bytearray)):
            status = status_pb2.Status()
            try:
                status.ParseFromString(bytes(value))
            except Exception:  # a garbled trailer must not hide the real error
                return None
            return status
    return None


def from_rpc_error(error: grpc.RpcError) -> SkyholdError:
    """Converts a failed call (sync or asyncio) into a typed exception."""
    code = error.code() if hasattr(error, "code") else grpc.StatusCode.UNKNOWN
    details = (error.details() if hasattr(error, "details") else "") or ""
    trailers = None
    if hasattr(error, "trailing_metadata"):
        # grpc-stubs types the sync trailers as records with .key and .value;
        # grpcio's are namedtuples of (key, value), the pairs asyncio's
        # `Metadata` yields too, and pairs are what is read here.
        trailers = cast("Iterable[tuple[str, object]] | None", error.trailing_metadata())
    status = parse_status_details(trailers)
    violations = violations_of_status(status) if status is not None else []
    exc = make_error(code, details, violations, status=status)
    if status is not None:
        exc.retry_delay = retry_delay_of_status(status)
    headers = error.initial_metadata() if hasattr(error, "initial_metadata") else None
    exc.replica = replica_of(cast("Iterable[tuple[str, object]] | None", headers), trailers)
    exc.__cause__ = error
    return exc


def from_stream_error(error: grpc.RpcError) -> SkyholdError:
    """As `from_rpc_error`, for a lockstep stream: a stream reset in the
    middle (RST_STREAM, which gRPC reports as INTERNAL) is UNAVAILABLE, so
    that the stream is reopened. That is what a proxy does when the replica
    behind it dies; the server itself answers an error in the stream or in
    its trailers, never with a reset. Reopening is safe: the pending step is
    resent with its sequence number."""
    exc = from_rpc_error(error)
    if exc.code == grpc.StatusCode.INTERNAL and "RST_STREAM" in exc.details:
        reset = Unavailable(f"the stream was reset on its way (a proxy lost its backend?): {exc.details}")
        reset.replica = exc.replica
        reset.__cause__ = error
        return reset
    return exc


def from_step_error(error: types_pb2.StepError, index: int | None = None) -> SkyholdError:
    """Converts a stream or batch item's `StepError` into a typed exception."""
    violations = [(v.field, v.description) for v in error.field_violations]
    exc = make_error(status_code(error.code), error.message, violations, index=index)
    if error.HasField("retry_delay"):
        exc.retry_delay = error.retry_delay.ToTimedelta().total_seconds()
    return exc
