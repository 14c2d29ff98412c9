"""What a simulated aircraft offers the loop (`Plant`), the autothrottle
that holds its airspeed, and the session overrides that describe it to the
server."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .scenario import AXES, SURFACES, Scenario
from .surfaces import SurfaceMap


class Autothrottle:
    """Holds the trim airspeed with the engine, outside the attitude loop:
    `out = trim + kp e + ki integral(e)`, e = V_trim - V, clipped to
    [lo, hi]; the integrator stops growing into the clip."""

    def __init__(self, trim: float, v_trim: float, kp: float, ki: float, lo: float, hi: float):
        self.trim, self.v_trim, self.kp, self.ki, self.lo, self.hi = trim, v_trim, kp, ki, lo, hi
        self.integral = 0.0

    def __call__(self, airspeed: float, dt: float) -> float:
        e = self.v_trim - airspeed
        out = self.trim + self.kp * e + self.ki * (self.integral + e * dt)
        if self.lo < out < self.hi:
            self.integral += e * dt
        return float(np.clip(out, self.lo, self.hi))


@dataclass
class Truth:
    attitude: np.ndarray  # phi, theta, psi (rad)
    rates: np.ndarray  # p, q, r (rad/s)
    airspeed: float  # true airspeed (m/s)


class Plant(Protocol):
    surfaces: SurfaceMap
    effectiveness: np.ndarray  # G at trim, controller convention, rad/s^2 per rad
    trim_airspeed: float
    trim_attitude: np.ndarray

    def truth(self) -> Truth: ...

    def advance(self, command: np.ndarray, dt: float, t: float) -> None:
        """Holds the controller's command (rad) for dt seconds."""

    def describe(self) -> dict: ...


def _surface_limits(surfaces: SurfaceMap) -> dict:
    return {n: {"min": lo, "max": hi} for n, (lo, hi) in zip(SURFACES, surfaces.limits)}


def _matrix(g: np.ndarray) -> dict:
    return {row: {s: float(g[i, j]) for j, s in enumerate(SURFACES)} for i, row in enumerate(("p", "q", "r"))}


def session_config(kind: str, plant: Plant, scenario: Scenario) -> dict:
    """Overrides of the preset that describe this airframe: its surface
    limits (from the probe), its control effectiveness at trim (from the
    identification) and trim airspeed, and the sensor range of the scenario.
    Gains stay the preset's."""
    config: dict = {"surfaces": _surface_limits(plant.surfaces), "trim_airspeed": plant.trim_airspeed}
    if kind == "composite":
        config.pop("trim_airspeed")
        config["effectiveness"] = {"nominal": _matrix(plant.effectiveness), "trim_airspeed": plant.trim_airspeed}
        ranges = scenario.clip_ranges()
        unbounded = {"unbounded": True}
        config["sensor_range"] = {
            "roll": unbounded if ranges is None else {"unbounded": False, "min": -ranges[0], "max": ranges[0]},
            "pitch": unbounded if ranges is None else {"unbounded": False, "min": -ranges[1], "max": ranges[1]},
            "yaw": unbounded,
        }
    elif kind == "backstepping":
        config["effectiveness"] = _matrix(plant.effectiveness)
    elif kind == "cascade":
        # the signs of G's diagonal: the commands are in this convention
        config["control_signs"] = {a: float(np.sign(plant.effectiveness[i, i])) for i, a in enumerate(AXES)}
    return config
