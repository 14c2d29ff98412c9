"""Helpers of the compliance suite: unique ids, reproducible step inputs,
and byte comparison of responses."""

from __future__ import annotations

import math
import uuid
from typing import Optional

import numpy as np

from skyhold import Session
from skyhold import convert
from skyhold.v1 import control_service_pb2 as pb

RUN_PREFIX = f"compliance-{uuid.uuid4().hex[:8]}"


def unique_id(name: str) -> str:
    return f"{RUN_PREFIX}-{name}-{uuid.uuid4().hex[:6]}"


def scripted_inputs(count: int, seed: int = 7, *, gyro: bool = True) -> list[dict]:
    """`count` plausible steps of a small UAV rolling into a turn: varying dt,
    noisy attitude, gyro rates, airspeed, a smooth reference."""
    rng = np.random.default_rng(seed)
    steps = []
    t = 0.0
    for _ in range(count):
        dt = float(rng.uniform(0.008, 0.012))
        t += dt
        ramp = 0.5 * (1.0 + math.erf((t - 0.2) / 0.1))
        reference = (math.radians(20) * ramp, math.radians(2) + math.radians(5) * ramp, math.radians(10) * ramp)
        attitude = tuple(0.7 * r + float(rng.normal(0, 1e-3)) for r in reference)
        step = {
            "dt": dt,
            "attitude": attitude,
            "reference": reference,
            "airspeed": float(25.0 + rng.normal(0, 0.2)),
        }
        if gyro:
            step["gyro"] = tuple(float(v) for v in rng.normal(0, 0.02, 3))
        steps.append(step)
    return steps


def request_for(session_id: str, sequence: int, step: dict) -> pb.StepRequest:
    return convert.step_request(
        session_id,
        sequence,
        step["dt"],
        step["attitude"],
        step["reference"],
        gyro=step.get("gyro"),
        airspeed=step.get("airspeed"),
        reference_rates=step.get("reference_rates"),
    )


def comparable(response: pb.StepResponse, *, keep_sequence: bool = True) -> bytes:
    """A response's bytes without the fields allowed to differ between twin
    sessions (session id, compute time, how far the state store had
    committed; the sequence too unless kept)."""
    copy = pb.StepResponse()
    copy.CopyFrom(response)
    copy.session_id = ""
    copy.compute_time_ns = 0
    copy.ClearField("durable_sequence")
    if not keep_sequence:
        copy.sequence = 0
    return copy.SerializeToString(deterministic=True)


def max_dt(session: Session) -> Optional[float]:
    value = session.info.config.get("max_dt")
    return float(value) if value is not None else None
