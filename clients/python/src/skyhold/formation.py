"""Formations: a swarm's sessions stepped together from numpy arrays.

    with client.formation(ids) as formation:
        answer = formation.step(0.01, attitudes, references, gyro=rates)
        surfaces = answer.command          # (n, 3) array, rad; NaN where a row failed

One `StepFormation` stream carries the whole formation: its first message
names the sessions, each later one carries one column per input (the arrays'
bytes, little-endian doubles) and is answered with one column per output,
read back with `numpy.frombuffer`. No Python work is done per drone.

Rows are the sessions in the order given. A row that fails (its session
unknown, an input out of range) is answered with its error in
`FormationAnswer.errors` and leaves its session as it was; the other rows
step. Sequence numbers are kept per row: each starts after the session's
last accepted step (read at the open) and advances for every row that
stepped, so a resent step after a reconnect is answered from the server's
cache. Each step also says the last sequence the client saw accepted
(`previous_sequence`), so a server that came back behind (it lost steps
it had answered) refuses those rows as BEHIND rather than stepping them
from an older state; a formation does not re-send lost steps itself (a
`Session` does).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import grpc
import numpy as np

from skyhold.errors import SkyholdError, from_step_error
from skyhold.routing import session_route
from skyhold.stream import _Lockstep
from skyhold.v1 import formation_pb2 as fpb

if TYPE_CHECKING:
    from skyhold.client import Client

_F64 = np.dtype("<f8")
_U64 = np.dtype("<u8")

# The estimates columns, as FormationEstimates names them; all (n, 3) but
# `effectiveness`, (n, 3, 3).
ESTIMATES = (
    "unsaturated_command",
    "attitude",
    "rates",
    "sensor_fault",
    "kinematic_disturbance",
    "dynamic_disturbance",
    "zeta1",
    "zeta2",
    "tracking_error",
    "reference",
    "effectiveness",
)


@dataclass(frozen=True)
class FormationAnswer:
    """One step of every row. Arrays are read-only views of the answer."""

    command: np.ndarray
    """(n, 3) sat(u): aileron, elevator, rudder in rad; NaN for a failed row."""
    saturated: np.ndarray
    """(n, 3) bool: where the surface command saturated."""
    step_index: np.ndarray
    """(n,) uint64: steps the session has taken, this one included; 0 for a failed row."""
    fault_observable: np.ndarray
    """(n,) bool."""
    compute_time_ns: np.ndarray
    """(n,) uint64: server time spent on each row's step."""
    durable_sequence: np.ndarray | None
    """(n,) uint64: as `StepResult.durable_sequence`; None in memory only."""
    estimates: dict[str, np.ndarray] | None
    """The `ESTIMATES` columns when the formation was opened with estimates."""
    errors: dict[int, SkyholdError] = field(default_factory=dict)
    """The rows that did not step, by row, each with its typed error."""

    @property
    def ok(self) -> np.ndarray:
        """(n,) bool: the rows that stepped."""
        mask = np.ones(len(self.step_index), dtype=bool)
        mask[list(self.errors)] = False
        return mask

    def raise_for_errors(self) -> None:
        """Raises the first row's error, if any (its `.index` is the row)."""
        for row in sorted(self.errors):
            raise self.errors[row]


def _column(value: Any, rows: int, width: int, name: str) -> bytes:
    """The bytes of one input column: `rows` x `width` doubles, or one value
    (or one row) broadcast to every row."""
    array = np.asarray(value, dtype=_F64)
    shape = (rows,) if width == 1 else (rows, width)
    if array.shape != shape:
        try:
            array = np.broadcast_to(array, shape)
        except ValueError:
            raise ValueError(f"{name} must have shape {shape} (or broadcast to it), got {array.shape}") from None
    return np.ascontiguousarray(array, dtype=_F64).tobytes()


def _view(data: bytes, dtype: np.dtype, shape: tuple[int, ...]) -> np.ndarray:
    return np.frombuffer(data, dtype=dtype).reshape(shape)


def _row_errors(errors: Sequence[fpb.FormationRowError]) -> dict[int, SkyholdError]:
    return {e.row: from_step_error(e.error, index=e.row) for e in errors}


class Formation:
    """A lockstep `StepFormation` stream over fixed sessions (`Client.formation`)."""

    def __init__(
        self,
        client: Client,
        session_ids: Sequence[str],
        *,
        estimates: bool = False,
        step_timeout: float | None = None,
        stream_timeout: float = 3600.0,
        route: str | None = None,
    ) -> None:
        ids = [str(i) for i in session_ids]
        if not ids:
            raise ValueError("a formation needs at least one session id")
        self.session_ids: tuple[str, ...] = tuple(ids)
        self.estimates = bool(estimates)
        self.next_sequence = np.ones(len(ids), dtype=np.uint64)
        """Each row's next sequence number (the session's last one plus 1)."""
        self.open_errors: dict[int, SkyholdError] = {}
        """Rows whose session could not be read when the stream opened."""
        self._opened = False
        opening = fpb.StepFormationRequest(open=fpb.FormationOpen(session_ids=ids, estimates=self.estimates))
        self._lockstep: _Lockstep[fpb.StepFormationRequest, fpb.StepFormationResponse] = _Lockstep(
            client,
            client.stub.StepFormation,
            step_timeout,
            stream_timeout,
            route if route is not None else session_route(ids[0]),
            opening=(opening, self._read_open),
        )
        try:
            self._lockstep.connect()
        except BaseException:
            # Nobody can close a formation that failed to open: stop its watchdog.
            self._lockstep.close()
            raise

    def __enter__(self) -> Formation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __len__(self) -> int:
        return len(self.session_ids)

    @property
    def replica(self) -> str | None:
        """The replica answering this stream (its `x-skyhold-replica`)."""
        return self._lockstep.replica

    @property
    def reconnects(self) -> int:
        return self._lockstep.reconnects

    def _read_open(self, response: fpb.StepFormationResponse) -> None:
        if response.WhichOneof("message") != "opened":
            raise SkyholdError("the server did not answer the formation's open", code=grpc.StatusCode.INTERNAL)
        opened = response.opened
        last = np.frombuffer(opened.last_sequence, dtype=_U64)
        if len(last) != len(self.session_ids):
            raise SkyholdError(
                f"the open answered {len(last)} rows for {len(self.session_ids)}", code=grpc.StatusCode.INTERNAL
            )
        self.open_errors = _row_errors(opened.errors)
        # Only the first open sets the sequences: a reconnect resends the
        # pending step as it was, and the server answers it from its cache.
        if not self._opened:
            self.next_sequence = last.astype(np.uint64) + np.uint64(1)
            self._opened = True

    def step(
        self,
        dt: float | np.ndarray,
        attitude: np.ndarray,
        reference: np.ndarray,
        *,
        gyro: np.ndarray | None = None,
        airspeed: float | np.ndarray | None = None,
        reference_rates: np.ndarray | None = None,
        sequence: np.ndarray | None = None,
        previous_sequence: np.ndarray | None = None,
    ) -> FormationAnswer:
        """Steps every row once. Vectors are (n, 3) arrays in SI units
        (attitude and reference in rad as roll, pitch, yaw; gyro in rad/s);
        `dt` and `airspeed` are one value or (n,). `sequence` defaults to
        `next_sequence`, `previous_sequence` to `next_sequence - 1` (each
        row's last accepted step). Row errors are in the answer's `errors`
        (`raise_for_errors` raises the first); a message the server refuses
        whole raises."""
        n = len(self.session_ids)
        seq = self.next_sequence if sequence is None else np.asarray(sequence, dtype=np.uint64)
        if seq.shape != (n,):
            raise ValueError(f"sequence must have shape ({n},), got {seq.shape}")
        columns = fpb.FormationStep(
            sequence=np.ascontiguousarray(seq, dtype=_U64).tobytes(),
            dt=_column(dt, n, 1, "dt"),
            attitude=_column(attitude, n, 3, "attitude"),
            reference=_column(reference, n, 3, "reference"),
        )
        if previous_sequence is None:
            prev = self.next_sequence - np.uint64(1)
        else:
            prev = np.asarray(previous_sequence, dtype=np.uint64)
            if prev.shape != (n,):
                raise ValueError(f"previous_sequence must have shape ({n},), got {prev.shape}")
        columns.previous_sequence = np.ascontiguousarray(prev, dtype=_U64).tobytes()
        if gyro is not None:
            columns.gyro = _column(gyro, n, 3, "gyro")
        if airspeed is not None:
            columns.airspeed = _column(airspeed, n, 1, "airspeed")
        if reference_rates is not None:
            columns.reference_rates = _column(reference_rates, n, 3, "reference_rates")
        response = self._lockstep.exchange(fpb.StepFormationRequest(step=columns))
        if response.WhichOneof("message") != "step":
            raise SkyholdError("the server answered a formation step with no step", code=grpc.StatusCode.INTERNAL)
        answer = self._answer(response.step, n)
        self.next_sequence = np.where(answer.ok, seq + np.uint64(1), self.next_sequence)
        return answer

    def _answer(self, step: fpb.FormationAnswer, n: int) -> FormationAnswer:
        try:
            estimates = None
            if step.HasField("estimates"):
                est = step.estimates
                estimates = {
                    name: _view(getattr(est, name), _F64, (n, 3, 3) if name == "effectiveness" else (n, 3))
                    for name in ESTIMATES
                }
            return FormationAnswer(
                command=_view(step.command, _F64, (n, 3)),
                saturated=_view(step.saturated, np.dtype(np.uint8), (n, 3)).astype(bool),
                step_index=_view(step.step_index, _U64, (n,)),
                fault_observable=_view(step.fault_observable, np.dtype(np.uint8), (n,)).astype(bool),
                compute_time_ns=_view(step.compute_time_ns, _U64, (n,)),
                durable_sequence=_view(step.durable_sequence, _U64, (n,)) if step.durable_sequence else None,
                estimates=estimates,
                errors=_row_errors(step.errors),
            )
        except ValueError as error:
            raise SkyholdError(
                f"the server answered columns of the wrong size: {error}", code=grpc.StatusCode.INTERNAL
            ) from None

    def close(self) -> None:
        self._lockstep.close()
