"""Chatter: how often a surface command turns back, and how fast it moves.

The same rule as the simulator's (`crates/sim/src/chatter.rs`): a reversal is
a sign change of the command's step `du = u(k) - u(k-1)`, counting only steps
larger than `REVERSAL_THRESHOLD` (0.1%) of the surface's travel (max - min);
steps below it neither count nor break a sequence. More than
`CHATTER_REVERSALS_PER_S` reversals a second on any surface is chattering,
whatever the tracking error.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

REVERSAL_THRESHOLD = 0.001
CHATTER_REVERSALS_PER_S = 5.0


def reversals(commands: Sequence[float] | np.ndarray, travel: float) -> int:
    """The number of reversals of one surface's commands (rad) for its travel (rad)."""
    du = np.diff(np.asarray(commands, dtype=float))
    significant = np.sign(du[np.abs(du) > REVERSAL_THRESHOLD * travel])
    return int(np.count_nonzero(significant[1:] != significant[:-1]))


def chatter(commands: np.ndarray, limits: Sequence[tuple[float, float]], dt: float, duration: float) -> dict:
    """Per surface (aileron, elevator, rudder): `surface_rate_deg_s` (mean
    |du/dt|), `command_reversals_per_s`, and `chattering` when any surface
    reverses more than 5 times a second."""
    commands = np.asarray(commands, dtype=float).reshape(-1, 3)
    names = ("aileron", "elevator", "rudder")
    steps = max(len(commands) - 1, 0)
    rate = (np.degrees(np.abs(np.diff(commands, axis=0)).sum(axis=0)) / (steps * dt)) if steps else np.zeros(3)
    per_s = np.array([reversals(commands[:, j], hi - lo) for j, (lo, hi) in enumerate(limits)]) / max(duration, 1e-9)
    return {
        "surface_rate_deg_s": dict(zip(names, map(float, rate))),
        "command_reversals_per_s": dict(zip(names, map(float, per_s))),
        "chattering": bool(np.any(per_s > CHATTER_REVERSALS_PER_S)),
    }
