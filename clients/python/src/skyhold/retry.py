"""Bounded retries with exponential backoff for calls that are safe to repeat.

A step is safe to repeat because its request keeps its sequence number: the
server answers a repeated last sequence from its cache without stepping again.
"""

from __future__ import annotations

import asyncio
import random
import time
from collections.abc import Awaitable, Callable, Iterator
from dataclasses import dataclass
from typing import TypeVar

import grpc

from skyhold.errors import SkyholdError
from skyhold.v1 import control_service_pb2

T = TypeVar("T")

RETRYABLE = frozenset({grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED})


@dataclass(frozen=True)
class RetryPolicy:
    """How often and how patiently a failed call is repeated.

    `max_attempts` counts the first try (1 disables retries). The n-th retry
    waits `min(max_backoff, initial_backoff * multiplier**(n-1))`, scaled by a
    random factor in [1 - jitter, 1] so that many clients do not retry in step;
    or, when the server said how long to wait (`SkyholdError.retry_delay`, a
    replica set's lease of another replica), that long, up to `max_pushback`.
    """

    max_attempts: int = 4
    initial_backoff: float = 0.05
    max_backoff: float = 1.0
    multiplier: float = 2.0
    jitter: float = 0.2
    codes: frozenset[grpc.StatusCode] = RETRYABLE
    max_pushback: float = 10.0

    def __post_init__(self) -> None:
        if self.max_attempts < 1:
            raise ValueError("max_attempts must be at least 1")
        if self.initial_backoff < 0 or self.max_backoff < 0 or self.multiplier < 1 or self.max_pushback < 0:
            raise ValueError("backoffs and max_pushback must be >= 0 and multiplier >= 1")
        if not 0 <= self.jitter <= 1:
            raise ValueError("jitter must be in [0, 1]")

    def backoffs(self) -> Iterator[float]:
        """The waits before each retry (max_attempts - 1 of them)."""
        delay = self.initial_backoff
        for _ in range(self.max_attempts - 1):
            yield min(self.max_backoff, delay) * (1.0 - self.jitter * random.random())
            delay *= self.multiplier

    def retryable(self, error: SkyholdError) -> bool:
        return error.code in self.codes

    def wait(self, backoff: float, error: SkyholdError) -> float:
        """The wait before retrying after `error`: the server's delay when it
        gave one (at most `max_pushback`), else `backoff`."""
        if error.retry_delay is not None:
            return max(backoff, min(self.max_pushback, error.retry_delay))
        return backoff


NO_RETRY = RetryPolicy(max_attempts=1)


def created_by_lost_attempt(
    found: control_service_pb2.SessionInfo, request: control_service_pb2.CreateSessionRequest
) -> bool:
    """Whether `found`, the session a retried create met as ALREADY_EXISTS, is
    the one an earlier attempt made before its answer was lost. Only a session
    not stepped yet and of the requested kind can be: any other is someone
    else's, and the error stands."""
    return found.step_count == 0 and found.kind == request.kind


def call_with_retry(
    policy: RetryPolicy,
    attempt: Callable[[], T],
    *,
    sleep: Callable[[float], None] = time.sleep,
    on_retry: Callable[[SkyholdError], None] | None = None,
    failed: SkyholdError | None = None,
) -> T:
    """Runs `attempt` until it succeeds, fails for good, or attempts run out.

    `attempt` raises `SkyholdError`; the last error is re-raised. `failed`
    is the error of a first attempt the caller already made.
    """
    waits = policy.backoffs()
    while True:
        try:
            if failed is not None:
                error, failed = failed, None
                raise error
            return attempt()
        except SkyholdError as error:
            if not policy.retryable(error):
                raise
            wait = next(waits, None)
            if wait is None:
                raise
            if on_retry is not None:
                on_retry(error)
            sleep(policy.wait(wait, error))


async def call_with_retry_async(
    policy: RetryPolicy,
    attempt: Callable[[], Awaitable[T]],
    *,
    on_retry: Callable[[SkyholdError], None] | None = None,
    failed: SkyholdError | None = None,
) -> T:
    """The asyncio form of `call_with_retry`."""
    waits = policy.backoffs()
    while True:
        try:
            if failed is not None:
                error, failed = failed, None
                raise error
            return await attempt()
        except SkyholdError as error:
            if not policy.retryable(error):
                raise
            wait = next(waits, None)
            if wait is None:
                raise
            if on_retry is not None:
                on_retry(error)
            await asyncio.sleep(policy.wait(wait, error))
