"""What the server answers, as frozen dataclasses of plain values and arrays."""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import grpc
import numpy as np

from skyhold import convert
from skyhold.errors import SkyholdError, from_step_error
from skyhold.v1 import control_service_pb2


@dataclass(frozen=True, eq=False)
class StepResult:
    """One step's answer. Arrays are read-only float64, in SI units.

    `command`, `unsaturated_command` and `saturated` are ordered
    (aileron, elevator, rudder); attitude-like arrays (roll, pitch, yaw),
    among them `reference`, the reference the controller tracked (the one
    sent, with the turn of the commanded bank added to yaw in the
    coordinated yaw mode);
    rate-like arrays (p, q, r); `effectiveness` is G_hat with rows p, q, r
    and columns aileron, elevator, rudder. `raw` is the `StepResponse`; the
    other fields are read from it on first access, so leave it unmodified
    (copy it first to change it).
    """

    session_id: str
    sequence: int
    step_index: int
    command: np.ndarray
    unsaturated_command: np.ndarray
    saturated: tuple[bool, bool, bool]
    attitude: np.ndarray
    rates: np.ndarray
    sensor_fault: np.ndarray
    kinematic_disturbance: np.ndarray
    dynamic_disturbance: np.ndarray
    zeta1: np.ndarray
    zeta2: np.ndarray
    effectiveness: np.ndarray
    fault_observable: bool
    tracking_error: np.ndarray
    reference: np.ndarray
    compute_time_ns: int
    raw: control_service_pb2.StepResponse = field(repr=False)

    @classmethod
    def from_proto(cls, response: control_service_pb2.StepResponse) -> StepResult:
        # Fields are read from `raw` on first access and kept: reading all 42
        # numbers out of the message costs ~15 us, most of a stream step's own
        # Python time, while a control loop usually wants `command` alone.
        result = object.__new__(cls)
        result.__dict__["raw"] = response
        return result

    if not TYPE_CHECKING:  # so that type checkers still flag unknown attributes

        def __getattr__(self, name: str) -> Any:
            # Only called for a field not read yet (frozen: nothing else writes).
            build = _FIELDS.get(name)
            state = self.__dict__
            if build is None or "raw" not in state:
                raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
            value = state[name] = build(state["raw"])
            return value

    def __eq__(self, other: object) -> bool:
        """Equal when every field but `compute_time_ns` is bit-identical."""
        if not isinstance(other, StepResult):
            return NotImplemented
        return same_response(self.raw, other.raw)

    __hash__ = None  # type: ignore[assignment]


# Read-only arrays straight from packed bytes: np.frombuffer of immutable
# bytes is read-only already, and this is a third of the cost of np.array
# followed by clearing the writeable flag.
_pack3 = struct.Struct("=3d").pack
_pack9 = struct.Struct("=9d").pack


def _surfaces(m: Any) -> np.ndarray:
    return np.frombuffer(_pack3(m.aileron, m.elevator, m.rudder))


def _angles(m: Any) -> np.ndarray:
    return np.frombuffer(_pack3(m.roll, m.pitch, m.yaw))


def _rates(m: Any) -> np.ndarray:
    return np.frombuffer(_pack3(m.p, m.q, m.r))


def _effectiveness(g: Any) -> np.ndarray:
    p, q, r = g.p, g.q, g.r
    return np.frombuffer(
        _pack9(p.aileron, p.elevator, p.rudder, q.aileron, q.elevator, q.rudder, r.aileron, r.elevator, r.rudder)
    ).reshape(3, 3)


def _flags(f: Any) -> tuple[bool, bool, bool]:
    return (f.aileron, f.elevator, f.rudder)


_FIELDS: dict[str, Callable[[Any], Any]] = {
    "session_id": lambda r: r.session_id,
    "sequence": lambda r: r.sequence,
    "step_index": lambda r: r.step_index,
    "command": lambda r: _surfaces(r.command),
    "unsaturated_command": lambda r: _surfaces(r.unsaturated_command),
    "saturated": lambda r: _flags(r.saturated),
    "attitude": lambda r: _angles(r.estimates.attitude),
    "rates": lambda r: _rates(r.estimates.rates),
    "sensor_fault": lambda r: _angles(r.estimates.sensor_fault),
    "kinematic_disturbance": lambda r: _angles(r.estimates.kinematic_disturbance),
    "dynamic_disturbance": lambda r: _rates(r.estimates.dynamic_disturbance),
    "zeta1": lambda r: _angles(r.estimates.auxiliary.zeta1),
    "zeta2": lambda r: _rates(r.estimates.auxiliary.zeta2),
    "effectiveness": lambda r: _effectiveness(r.estimates.effectiveness),
    "fault_observable": lambda r: r.fault_observable,
    "tracking_error": lambda r: _angles(r.tracking_error),
    "reference": lambda r: _angles(r.reference),
    "compute_time_ns": lambda r: r.compute_time_ns,
}


def same_response(a: control_service_pb2.StepResponse, b: control_service_pb2.StepResponse) -> bool:
    """Bit-identical except `compute_time_ns` and `durable_sequence` (not part
    of the step: they may vary between identical runs)."""
    a2, b2 = control_service_pb2.StepResponse(), control_service_pb2.StepResponse()
    a2.CopyFrom(a)
    b2.CopyFrom(b)
    a2.compute_time_ns = 0
    b2.compute_time_ns = 0
    a2.ClearField("durable_sequence")
    b2.ClearField("durable_sequence")
    return a2.SerializeToString(deterministic=True) == b2.SerializeToString(deterministic=True)


@dataclass(frozen=True)
class SessionInfo:
    """A session as the server describes it. `config` is the effective
    configuration of its kind, every field set, as a nested dict of proto
    field names; `raw` is the `SessionInfo` message."""

    session_id: str
    kind: str
    preset: str
    config: dict[str, Any]
    step_count: int
    last_sequence: int
    raw: control_service_pb2.SessionInfo = field(repr=False, compare=False)
    #: "ready", or "failed" when the server could not keep serving the
    #: session (it then refuses to step until it is reset; `state_reason` says why).
    state: str = "ready"
    state_reason: str = ""
    #: The name of the token that created the session ("" without tokens).
    owner: str = ""

    @property
    def failed(self) -> bool:
        return self.state == "failed"

    @classmethod
    def from_proto(cls, info: control_service_pb2.SessionInfo) -> SessionInfo:
        states = {control_service_pb2.SESSION_STATE_FAILED: "failed"}
        return cls(
            session_id=info.session_id,
            kind=convert.kind_name(info.kind),
            preset=info.preset,
            config=convert.config_dict(info.config),
            step_count=info.step_count,
            last_sequence=info.last_sequence,
            raw=info,
            state=states.get(info.state, "ready"),
            state_reason=info.state_reason,
            owner=info.owner,
        )


def stream_result(session_id: str, sequence: int, response: control_service_pb2.StepStreamResponse) -> StepResult:
    """The result of one lockstep stream step, its item error raised. An answer
    to another step than the one sent means the stream is out of step, so it
    is an error rather than a result handed to the wrong caller."""
    which = response.WhichOneof("result")
    if which == "error":
        raise from_step_error(response.error)
    if which != "step":
        raise SkyholdError("the server answered an empty stream response", code=grpc.StatusCode.INTERNAL)
    step = response.step
    if step.sequence != sequence or step.session_id != session_id:
        raise SkyholdError(
            f"out of order: sent {session_id}#{sequence}, got {step.session_id}#{step.sequence}",
            code=grpc.StatusCode.INTERNAL,
        )
    return StepResult.from_proto(step)


BatchResult = StepResult | SkyholdError


def batch_results(
    response: control_service_pb2.StepBatchResponse, expected: int, return_errors: bool
) -> list[BatchResult]:
    """The results of a batch, in request order; an item error is raised (the
    first one) or, with `return_errors`, put in its place."""
    if len(response.results) != expected:
        raise SkyholdError(
            f"batch answered {len(response.results)} results for {expected} steps", code=grpc.StatusCode.INTERNAL
        )
    results: list[BatchResult] = []
    for index, item in enumerate(response.results):
        if item.WhichOneof("result") == "step":
            results.append(StepResult.from_proto(item.step))
            continue
        error = from_step_error(item.error, index=index)
        if not return_errors:
            raise error
        results.append(error)
    return results
