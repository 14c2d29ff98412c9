"""What a session keeps so that nothing is lost when its server restarts or
fails over: the requests sent after the last one the server said was
durable (`StepResponse.durable_sequence`).

Every request carries the last sequence the server accepted
(`previous_sequence`). A server that comes back behind it (it restarted from
a state store that had not committed those steps yet, or another replica
took the session over) refuses with FAILED_PRECONDITION on
`previous_sequence`; the session then re-sends the kept requests after the
server's `last_sequence`, in order, each answered as a normal step, and the
state arrives bit-identical. Shared by the sync and asyncio sessions.
"""

from __future__ import annotations

import threading

from skyhold.errors import FailedPrecondition, SkyholdError
from skyhold.v1 import control_service_pb2 as pb


def is_behind(error: SkyholdError) -> bool:
    """Whether `error` is a server saying the session is behind its client
    (on `previous_sequence`, or an item's: `steps[3].previous_sequence`,
    `rows[3].previous_sequence`)."""
    return isinstance(error, FailedPrecondition) and any(
        f == "previous_sequence" or f.endswith(".previous_sequence") for f in error.fields
    )


class ReplayLog:
    """The requests of one session that a restart could still lose."""

    def __init__(self, last_sequence: int) -> None:
        self._lock = threading.Lock()
        self.accepted = last_sequence
        self.durable = last_sequence
        self._kept: dict[int, pb.StepRequest] = {}

    def __len__(self) -> int:
        with self._lock:
            return len(self._kept)

    def reset(self) -> None:
        """After ResetSession: the server's sequence starts over, nothing
        before it can be replayed."""
        with self._lock:
            self.accepted = 0
            self.durable = 0
            self._kept.clear()

    def sent(self, request: pb.StepRequest) -> None:
        """Marks `request` with the last accepted sequence and keeps it."""
        with self._lock:
            request.previous_sequence = self.accepted
            self._kept[request.sequence] = request

    def settled(self, response: pb.StepResponse) -> None:
        """Drops what the answer says is durable (a server without a state
        store says nothing: there is nothing it could replay)."""
        with self._lock:
            self.accepted = max(self.accepted, response.sequence)
            durable = response.durable_sequence if response.HasField("durable_sequence") else response.sequence
            if durable > self.durable:
                self.durable = durable
            if self._kept:
                for sequence in [s for s in self._kept if s <= self.durable]:
                    del self._kept[sequence]

    def after(self, session_id: str, last_sequence: int) -> list[pb.StepRequest]:
        """The kept requests after `last_sequence` (the server's), in order,
        ready to be re-sent; FailedPrecondition when the server is behind
        what it had said was durable (that state is gone)."""
        with self._lock:
            if last_sequence < self.durable:
                raise FailedPrecondition(
                    f"session {session_id} came back at sequence {last_sequence}, "
                    f"behind {self.durable} that the server had said was durable"
                )
            self.accepted = last_sequence
            resend = [self._kept[s] for s in sorted(self._kept) if s > last_sequence]
        for request in resend:
            # The server is at the request before it: nothing to check.
            request.previous_sequence = 0
        return resend
