"""Inputs shared by the tests that fly sessions through restarts: a free
loopback port to start a server on again, and a step's deterministic
measurements."""

from __future__ import annotations

import math
import socket


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def flight(k: int) -> dict[str, object]:
    t = 0.01 * k
    return dict(
        dt=0.01,
        attitude=(0.15 * math.sin(0.7 * t), 0.05 + 0.04 * math.cos(0.5 * t), 0.1 * math.sin(0.3 * t)),
        reference=(0.2, 0.05, 0.0),
        gyro=(0.105 * math.cos(0.7 * t), -0.02 * math.sin(0.5 * t), 0.03 * math.cos(0.3 * t)),
        airspeed=25.0,
    )
