"""What a simulated aircraft offers the loop (`Plant`), the autothrottle
that holds its airspeed, and the session overrides that describe it to the
server."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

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
    sideslip: float = float("nan")  # true sideslip (rad), positive with the wind from the right; nan: not known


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


YAW_MODES = {"coordinated": "YAW_MODE_COORDINATED", "track": "YAW_MODE_TRACK"}
# The gyro noise the server's default bandwidths are derived for, rad/s.
DEFAULT_GYRO_NOISE = 0.002
# The measured turbulence spread counts as this much gyro noise (turbulence is
# redder than white sensor noise: the same spread turns the surfaces more).
RATE_NOISE_FACTOR = 2.0


def measure_noise(make_plant: Callable[[], "Plant"], dt: float, seconds: float = 3.0) -> tuple[float, float]:
    """What the sensors show beyond the aircraft's own smooth motion, in
    trimmed flight with the surfaces held, as white-noise standard
    deviations (the largest axis): the attitude's (rad, from its second
    differences, var 6 sigma^2 for white noise) and the body rates' (rad/s,
    from their steps, var 2 sigma^2). The loops' sensors are exact, so the
    first is about 0; turbulence makes the second. The composite is told
    them as its sensor noise, so that its surfaces do not chase the
    turbulence (see docs/closed_loops.md)."""
    plant = make_plant()
    attitude, rates = [], []
    for k in range(int(round(seconds / dt))):
        truth = plant.truth()
        attitude.append(truth.attitude.copy())
        rates.append(truth.rates.copy())
        plant.advance(np.zeros(3), dt, k * dt)
    attitude = np.unwrap(np.asarray(attitude), axis=0)
    second = np.diff(attitude, n=2, axis=0)
    steps = np.diff(np.asarray(rates), axis=0)
    return (float(np.max(np.std(second, axis=0)) / np.sqrt(6.0)),
            float(np.max(np.std(steps, axis=0)) / np.sqrt(2.0)))


def session_config(kind: str, plant: Plant, scenario: Scenario) -> dict:
    """Overrides of the preset that describe this airframe: its surface
    limits (from the probe), its control effectiveness at trim (from the
    identification) and trim airspeed, the control period and yaw mode, and
    the sensor range of the scenario. The server derives the gains again for
    them (the composite's from its bandwidths)."""
    config: dict = {"surfaces": _surface_limits(plant.surfaces), "trim_airspeed": plant.trim_airspeed,
                    "control_period": scenario.dt, "yaw_mode": YAW_MODES[scenario.yaw_mode]}
    if kind == "composite":
        config.pop("trim_airspeed")
        noise = getattr(plant, "noise", None)
        if noise is not None:
            config["bandwidths"] = {"attitude_noise": noise[0], "gyro_noise": max(noise[1] * RATE_NOISE_FACTOR,
                                                                                  DEFAULT_GYRO_NOISE)}
        config["effectiveness"] = {"nominal": _matrix(plant.effectiveness), "trim_airspeed": plant.trim_airspeed}
        if not scenario.gyro_bias_fit:
            config["fault"] = {"estimate_gyro_bias": False}
        ranges = scenario.clip_ranges()
        unbounded = {"unbounded": True}
        config["sensor_range"] = {
            "roll": unbounded if ranges is None else {"unbounded": False, "min": -ranges[0], "max": ranges[0]},
            "pitch": unbounded if ranges is None else {"unbounded": False, "min": -ranges[1], "max": ranges[1]},
            "yaw": unbounded,
        }
    elif kind in ("backstepping", "indi"):
        config["effectiveness"] = _matrix(plant.effectiveness)
        if kind == "indi":
            config["gyro"] = scenario.gyro
    elif kind == "cascade":
        # the signs of G's diagonal: the commands are in this convention
        config["control_signs"] = {a: float(np.sign(plant.effectiveness[i, i])) for i, a in enumerate(AXES)}
        if not scenario.yaw_steps:
            # PX4's heading loop is its navigation controller's, flown when
            # the run commands a heading (the server's default); none here
            config["heading_time_constant"] = 0.0
    return config
