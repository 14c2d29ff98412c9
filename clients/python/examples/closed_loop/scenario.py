"""The scenario of a closed-loop run: the attitude reference (smoothed step
sequences and the coordinated-turn heading), the attitude-sensor drift and
clipping, the disturbance settings, and their command-line options. All of it
is applied on the client side to what the controller sees."""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

KINDS = ("composite", "backstepping", "cascade", "indi")
# Kinds that take their angular acceleration from the gyro: left out of a
# comparison without one.
NEEDS_GYRO = ("indi",)
AXES = ("roll", "pitch", "yaw")
SURFACES = ("aileron", "elevator", "rudder")
GRAVITY = 9.80665


def wrap(a):
    """Angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)


def parse_sequence(text: str) -> list[tuple[float, float]]:
    """`"2:20,15:-10,25:0"` -> [(2, 20), (15, -10), (25, 0)]: at time t (s)
    the command moves to the value (deg, relative to trim)."""
    points = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        try:
            t, v = item.split(":")
            points.append((float(t), float(v)))
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad sequence item {item!r}: expected TIME:DEG") from None
    return sorted(points)


def parse_triple(text: str) -> np.ndarray:
    values = [float(v) for v in text.split(",")]
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}")
    return np.array(values)


def smooth_steps(t: float, steps: Sequence[tuple[float, float]], width: float) -> tuple[float, float]:
    """Value and rate of a sum of erf-smoothed steps (the paper's smooth step),
    each reaching 50% at its time and ~99% `width` seconds later."""
    value, rate, previous = 0.0, 0.0, 0.0
    s = width / 2.0  # erf(2) ~ 0.995
    for t0, v in steps:
        delta = v - previous
        x = (t - t0) / s
        value += delta * 0.5 * (1.0 + math.erf(x))
        rate += delta * math.exp(-x * x) / (s * math.sqrt(math.pi))
        previous = v
    return value, rate


@dataclass
class Scenario:
    duration: float = 30.0
    rate_hz: float = 100.0
    seed: int = 1
    turbulence: float = 0.0  # MIL-spec severity 0..7
    gust: Optional[float] = None  # 1-cosine gust magnitude, m/s
    gust_start: float = 12.0
    gust_length: float = 5.0
    fault_deg: Optional[np.ndarray] = None  # drift amplitude (roll, pitch, yaw)
    fault_time: float = 10.0
    fault_width: float = 4.0
    clip: bool = False
    clip_deg: np.ndarray = field(default_factory=lambda: np.array([22.0, 20.0]))
    gyro: bool = True
    gyro_bias_deg_s: Optional[np.ndarray] = None  # constant gyro bias (p, q, r)
    gyro_bias_fit: bool = True  # the composite fits it (fault.estimate_gyro_bias, the presets' choice)
    roll_steps: list = field(default_factory=list)
    pitch_steps: list = field(default_factory=list)
    yaw_steps: list = field(default_factory=list)
    step_width: float = 2.0
    yaw_mode: str = "coordinated"  # the server's yaw mode: "coordinated" or "track"
    autothrottle: bool = True

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def steps(self) -> int:
        return int(round(self.duration * self.rate_hz))

    def fault(self, t: float) -> np.ndarray:
        """Attitude-sensor drift s(t): an erf ramp from 0 to `fault_deg`
        centred at `fault_time` (a slow drift after a healthy period)."""
        if self.fault_deg is None:
            return np.zeros(3)
        ramp = 0.5 * (1.0 + math.erf((t - self.fault_time) / (self.fault_width / 2.0)))
        return np.radians(self.fault_deg) * ramp

    def clip_ranges(self) -> Optional[np.ndarray]:
        return np.radians(self.clip_deg) if self.clip else None

    def measure(self, t: float, attitude: np.ndarray) -> np.ndarray:
        """What the attitude sensor reports: truth plus drift, yaw wrapped,
        roll and pitch clipped to the sensor range."""
        y = np.asarray(attitude, dtype=float) + self.fault(t)
        y[2] = float(wrap(y[2]))
        ranges = self.clip_ranges()
        if ranges is not None:
            y[0] = np.clip(y[0], -ranges[0], ranges[0])
            y[1] = np.clip(y[1], -ranges[1], ranges[1])
        return y

    def gyro_rates(self, rates: np.ndarray) -> np.ndarray:
        """What the rate gyro reports: the body rates plus its bias."""
        if self.gyro_bias_deg_s is None:
            return rates
        return np.asarray(rates, dtype=float) + np.radians(self.gyro_bias_deg_s)

    def describe(self) -> dict:
        return {
            "duration_s": self.duration,
            "controller_rate_hz": self.rate_hz,
            "seed": self.seed,
            "turbulence_severity": self.turbulence,
            "gust_mps": self.gust,
            "fault_deg": None if self.fault_deg is None else list(map(float, self.fault_deg)),
            "fault_time_s": self.fault_time,
            "clip_deg": list(map(float, self.clip_deg)) if self.clip else None,
            "gyro": self.gyro,
            "gyro_bias_deg_s": None if self.gyro_bias_deg_s is None else list(map(float, self.gyro_bias_deg_s)),
            "gyro_bias_fit": self.gyro_bias_fit,
            "roll_steps_deg": self.roll_steps,
            "pitch_steps_deg": self.pitch_steps,
            "yaw_steps_deg": self.yaw_steps,
            "yaw_mode": self.yaw_mode,
            "autothrottle": self.autothrottle,
        }


class Reference:
    """Attitude reference and its rates sent to the controller: trim attitude
    plus the smoothed step sequences. In the `coordinated` yaw mode the
    server adds the turn of the commanded bank, g tan(phi_d) / V, to yaw (and
    answers the reference it tracked in `StepResult.reference`), so that a
    bank command is flyable without a sideslip."""

    def __init__(self, scenario: Scenario, trim_attitude: np.ndarray):
        self.scenario = scenario
        self.trim = np.asarray(trim_attitude, dtype=float)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        sc = self.scenario
        values, rates = np.zeros(3), np.zeros(3)
        for i, steps in enumerate((sc.roll_steps, sc.pitch_steps, sc.yaw_steps)):
            v, r = smooth_steps(t, steps, sc.step_width)
            values[i], rates[i] = math.radians(v), math.radians(r)
        reference = self.trim + values
        reference[2] = float(wrap(reference[2]))
        return reference, rates


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("scenario (all applied on the client side)")
    g.add_argument("--duration", type=float, default=30.0, help="simulated time, s (default 30)")
    g.add_argument("--rate", type=float, default=100.0, help="controller rate, Hz (default 100)")
    g.add_argument("--seed", type=int, default=1, help="turbulence seed (default 1)")
    g.add_argument("--turbulence", type=float, default=0.0, metavar="SEVERITY",
                   help="MIL-spec Dryden turbulence severity 0..7 (3 light, 4 moderate, 6 severe)")
    g.add_argument("--gust", type=float, nargs="?", const=3.0, default=None, metavar="MPS",
                   help="a 1-cosine gust (body y and z, 5 s from t=12 s), magnitude in m/s (default 3)")
    g.add_argument("--fault", type=parse_triple, nargs="?", const=np.array([3.0, -2.0, 4.0]), default=None,
                   metavar="R,P,Y", help="attitude-sensor drift, deg, an erf ramp centred at t=10 s (default 3,-2,4)")
    g.add_argument("--clip", action="store_true", help="clip the attitude sensor at roll +-22, pitch +-20 deg")
    g.add_argument("--no-gyro", dest="gyro", action="store_false", help="do not pass the rate gyro to the controller")
    g.add_argument("--gyro-bias", type=parse_triple, default=None, metavar="P,Q,R",
                   help="a constant bias on the gyro's body rates, deg/s (an uncalibrated MEMS gyro)")
    g.add_argument("--no-gyro-bias-fit", dest="gyro_bias_fit", action="store_false",
                   help="the composite does not fit the gyro's bias over its healthy period (fault.estimate_gyro_bias "
                        "off; the presets fit it)")
    g.add_argument("--roll-step", type=float, default=20.0, metavar="DEG", help="roll step at t=2 s, deg (default 20)")
    g.add_argument("--pitch-step", type=float, default=5.0, metavar="DEG", help="pitch step at t=2 s, deg (default 5)")
    g.add_argument("--yaw-step", type=float, default=None, metavar="DEG", help="yaw step at t=2 s, deg")
    for axis in AXES:
        g.add_argument(f"--{axis}-seq", type=parse_sequence, default=None, metavar="T:DEG,...",
                       help=f"{axis} command sequence relative to trim, e.g. 2:20,15:-20,25:0")
    g.add_argument("--yaw-mode", choices=("coordinated", "track"), default="coordinated",
                   help="the server's yaw mode. coordinated: the yaw reference follows the turn of the commanded "
                        "bank (default); track: the yaw reference is the trim heading plus the yaw commands")
    g.add_argument("--fixed-throttle", dest="autothrottle", action="store_false",
                   help="hold the trim throttle (default: a PI autothrottle holds the trim airspeed where the "
                        "model has an engine, as an autopilot's outer loop would)")
    r = parser.add_argument_group("run")
    r.add_argument("--controller", choices=KINDS, default="composite", help="controller without --compare")
    r.add_argument("--compare", action="store_true",
                   help="run every controller on the same seed (INDI only with the gyro); with --fault, each also "
                        "flies the run without it")
    r.add_argument("--preset", default="default", help="server preset of every controller (default 'default')")
    r.add_argument("--address", default=None, metavar="HOST:PORT",
                   help="a running skyhold server (default: start one on a free loopback port)")
    r.add_argument("--json", default=None, metavar="FILE", help="write the metrics per controller as JSON")
    r.add_argument("--plot", default=None, metavar="PNG", help="draw the runs (matplotlib, Agg)")


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    def steps(axis: str, step: Optional[float]) -> list:
        seq = getattr(args, f"{axis}_seq")
        if seq is not None:
            return seq
        return [(2.0, step)] if step else []

    return Scenario(
        duration=args.duration, rate_hz=args.rate, seed=args.seed, turbulence=args.turbulence,
        gust=args.gust, fault_deg=args.fault, clip=args.clip, gyro=args.gyro,
        gyro_bias_deg_s=args.gyro_bias, gyro_bias_fit=args.gyro_bias_fit,
        roll_steps=steps("roll", args.roll_step), pitch_steps=steps("pitch", args.pitch_step),
        yaw_steps=steps("yaw", args.yaw_step), yaw_mode=args.yaw_mode, autothrottle=args.autothrottle,
    )
