"""What the server answers, as frozen dataclasses of plain values and arrays."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Union

import grpc
import numpy as np

from skyhold import convert
from skyhold.errors import SkyholdError, from_step_error
from skyhold.v1 import control_service_pb2


@dataclass(frozen=True, eq=False)
class StepResult:
    """One step's answer. Arrays are read-only float64, in SI units.

    `command`, `unsaturated_command` and `saturated` are ordered
    (aileron, elevator, rudder); attitude-like arrays (roll, pitch, yaw);
    rate-like arrays (p, q, r); `effectiveness` is G_hat with rows p, q, r
    and columns aileron, elevator, rudder. `raw` is the `StepResponse`.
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
    compute_time_ns: int
    raw: control_service_pb2.StepResponse = field(repr=False)

    @classmethod
    def from_proto(cls, response: control_service_pb2.StepResponse) -> "StepResult":
        # One array for all 42 numbers, handed out as read-only views: a
        # tenth of the cost of an array per vector, which matters in batches.
        e = response.estimates
        c, u, a, w, f = response.command, response.unsaturated_command, e.attitude, e.rates, e.sensor_fault
        k, d, z1, z2, t = e.kinematic_disturbance, e.dynamic_disturbance, e.auxiliary.zeta1, e.auxiliary.zeta2, response.tracking_error
        g = e.effectiveness
        gp, gq, gr = g.p, g.q, g.r
        flat = np.array(
            (
                c.aileron, c.elevator, c.rudder,
                u.aileron, u.elevator, u.rudder,
                a.roll, a.pitch, a.yaw,
                w.p, w.q, w.r,
                f.roll, f.pitch, f.yaw,
                k.roll, k.pitch, k.yaw,
                d.p, d.q, d.r,
                z1.roll, z1.pitch, z1.yaw,
                z2.p, z2.q, z2.r,
                t.roll, t.pitch, t.yaw,
                gp.aileron, gp.elevator, gp.rudder,
                gq.aileron, gq.elevator, gq.rudder,
                gr.aileron, gr.elevator, gr.rudder,
            ),
            dtype=float,
        )
        flat.flags.writeable = False
        flags = response.saturated
        return cls(
            session_id=response.session_id,
            sequence=response.sequence,
            step_index=response.step_index,
            command=flat[0:3],
            unsaturated_command=flat[3:6],
            saturated=(flags.aileron, flags.elevator, flags.rudder),
            attitude=flat[6:9],
            rates=flat[9:12],
            sensor_fault=flat[12:15],
            kinematic_disturbance=flat[15:18],
            dynamic_disturbance=flat[18:21],
            zeta1=flat[21:24],
            zeta2=flat[24:27],
            effectiveness=flat[30:39].reshape(3, 3),
            fault_observable=response.fault_observable,
            tracking_error=flat[27:30],
            compute_time_ns=response.compute_time_ns,
            raw=response,
        )

    def __eq__(self, other: object) -> bool:
        """Equal when every field but `compute_time_ns` is bit-identical."""
        if not isinstance(other, StepResult):
            return NotImplemented
        return same_response(self.raw, other.raw)

    __hash__ = None  # type: ignore[assignment]


def same_response(a: control_service_pb2.StepResponse, b: control_service_pb2.StepResponse) -> bool:
    """Bit-identical except `compute_time_ns` (the one field allowed to vary)."""
    a2, b2 = control_service_pb2.StepResponse(), control_service_pb2.StepResponse()
    a2.CopyFrom(a)
    b2.CopyFrom(b)
    a2.compute_time_ns = 0
    b2.compute_time_ns = 0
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

    @classmethod
    def from_proto(cls, info: control_service_pb2.SessionInfo) -> "SessionInfo":
        return cls(
            session_id=info.session_id,
            kind=convert.kind_name(info.kind),
            preset=info.preset,
            config=convert.config_dict(info.config),
            step_count=info.step_count,
            last_sequence=info.last_sequence,
            raw=info,
        )


BatchResult = Union[StepResult, SkyholdError]


def batch_results(response: control_service_pb2.StepBatchResponse, expected: int, return_errors: bool) -> list[BatchResult]:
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
