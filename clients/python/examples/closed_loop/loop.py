"""The lockstep loop: one fresh plant, one session, one StepStream; the
loss-of-control test; and `run`, which flies the selected controllers and
reports."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator, Optional, Sequence

import numpy as np

from .plant import Plant, Truth, session_config
from .report import metrics, plot, table, write_json
from .scenario import AXES, KINDS, NEEDS_GYRO, Reference, Scenario, scenario_from_args, wrap

# Loss of control: the attitude left this envelope, or a value became
# non-finite. A 20 degree bank command leaves a wide margin to 75 degrees.
ENVELOPE_DEG = {"roll": 75.0, "pitch": 45.0}
# ... or the roll or pitch tracking error (truth minus reference) grew past
# this. Yaw is left out: a controller that coordinates turns without holding
# a heading (the PX4-like cascade) drifts in heading without losing control.
MAX_TRACKING_ERROR_DEG = 45.0


@dataclass
class Trace:
    kind: str
    t: list = field(default_factory=list)
    truth: list = field(default_factory=list)
    rates: list = field(default_factory=list)
    reference: list = field(default_factory=list)
    measured: list = field(default_factory=list)
    fault: list = field(default_factory=list)
    estimate: list = field(default_factory=list)
    fault_estimate: list = field(default_factory=list)
    command: list = field(default_factory=list)
    saturated: list = field(default_factory=list)
    airspeed: list = field(default_factory=list)
    sideslip: list = field(default_factory=list)
    rpc_s: float = 0.0
    sim_s: float = 0.0
    wall_s: float = 0.0
    lost_control: bool = False
    lost_reason: str = ""
    limits: list = field(default_factory=list)

    def arrays(self, name: str) -> np.ndarray:
        return np.asarray(getattr(self, name), dtype=float)


def lost(truth: Truth, reference: np.ndarray, values: Sequence[np.ndarray]) -> str:
    """Why the aircraft counts as lost, or '' while it is controlled."""
    for v in values:
        if not np.all(np.isfinite(v)):
            return "a value became non-finite"
    roll, pitch = np.degrees(truth.attitude[:2])
    if abs(roll) > ENVELOPE_DEG["roll"]:
        return f"roll {roll:.1f} deg left the +-{ENVELOPE_DEG['roll']} deg envelope"
    if abs(pitch) > ENVELOPE_DEG["pitch"]:
        return f"pitch {pitch:.1f} deg left the +-{ENVELOPE_DEG['pitch']} deg envelope"
    err = np.degrees(np.abs(wrap(truth.attitude - reference)))[:2]
    if err.max() > MAX_TRACKING_ERROR_DEG:
        axis = AXES[int(np.argmax(err))]
        return f"{axis} tracking error {err.max():.1f} deg exceeded {MAX_TRACKING_ERROR_DEG} deg"
    return ""


def fly(client, kind: str, make_plant: Callable[[], Plant], scenario: Scenario, preset: str = "default",
        overrides: Optional[Callable[[str, Plant, Scenario], dict]] = None) -> Trace:
    """One run: a fresh plant, one session, one lockstep StepStream."""
    plant = make_plant()
    config = (overrides or session_config)(kind, plant, scenario)
    reference = Reference(scenario, plant.trim_attitude)
    trace = Trace(kind=kind, limits=plant.surfaces.limits)
    dt = scenario.dt
    start = time.perf_counter()
    airframe = getattr(plant, "airframe_model", None)  # the vehicle's model, where the plant has one
    with client.create_session(kind=kind, preset=preset, config=config, airframe=airframe) as session, \
            session.stream() as stream:
        for k in range(scenario.steps):
            t = k * dt
            truth = plant.truth()
            ref, ref_rates = reference.at(t)
            y = scenario.measure(t, truth.attitude)
            why = lost(truth, ref, (truth.attitude, truth.rates, np.array([truth.airspeed])))
            if why:
                trace.lost_control, trace.lost_reason = True, f"t={t:.2f} s: {why}"
                break
            t0 = time.perf_counter()
            result = stream.step(dt, y, ref, gyro=scenario.gyro_rates(truth.rates) if scenario.gyro else None,
                                 airspeed=truth.airspeed, reference_rates=ref_rates)
            t1 = time.perf_counter()
            plant.advance(np.asarray(result.command, dtype=float), dt, t)
            trace.sim_s += time.perf_counter() - t1
            trace.rpc_s += t1 - t0
            trace.t.append(t)
            trace.truth.append(truth.attitude.copy())
            trace.rates.append(truth.rates.copy())
            trace.airspeed.append(truth.airspeed)
            trace.sideslip.append(truth.sideslip)
            trace.reference.append(np.asarray(result.reference, dtype=float))
            trace.measured.append(y)
            trace.fault.append(scenario.fault(t))
            trace.estimate.append(np.asarray(result.attitude, dtype=float))
            trace.fault_estimate.append(np.asarray(result.sensor_fault, dtype=float))
            trace.command.append(np.asarray(result.command, dtype=float))
            trace.saturated.append(any(result.saturated))
            if not np.all(np.isfinite(result.command)):
                trace.lost_control, trace.lost_reason = True, f"t={t:.2f} s: a command became non-finite"
                break
    trace.wall_s = time.perf_counter() - start
    return trace


def fly_clean(client, kind: str, make_plant: Callable[[], Plant], scenario: Scenario, preset: str = "default",
              overrides: Optional[Callable[[str, Plant, Scenario], dict]] = None) -> dict:
    """The metrics of `scenario` flown without its sensor drift: the clean
    twin that grades control apart from fault handling."""
    clean = dataclasses.replace(scenario, fault_deg=None)
    return metrics(fly(client, kind, make_plant, clean, preset=preset, overrides=overrides), clean)


def compared_kinds(scenario: Scenario) -> tuple:
    """Every kind, without those that need the gyro when the run has none."""
    return tuple(k for k in KINDS if scenario.gyro or k not in NEEDS_GYRO)


def describe(info: dict) -> str:
    """A few lines on the plant: its scalars, the probed limits and G."""
    lines = [", ".join(f"{k} {v}" for k, v in info.items() if not isinstance(v, (dict, list)))]
    for name, s in info["surfaces"].items():
        lo, hi = s["limits_rad"]
        lines.append(f"  {name:<8} limits [{lo:+.4f}, {hi:+.4f}] rad, sign {s['sign']:+.0f}")
    lines.append("  G at trim (rad/s^2 per rad; rows p q r, columns aileron elevator rudder):")
    lines += [f"    {row}" for row in info["effectiveness_rad_s2_per_rad"]]
    return "\n".join(lines)


@contextlib.contextmanager
def server_address(address: Optional[str]) -> Iterator[str]:
    """The given server, or the project's own on a free loopback port."""
    if address:
        yield address
        return
    from skyhold.server import LocalServer

    with LocalServer() as srv:
        yield srv.address


def run(args: argparse.Namespace, make_plant: Callable[[], Plant], title: str,
        overrides: Optional[Callable[[str, Plant, Scenario], dict]] = None) -> dict:
    """Flies the selected controllers, prints the table and timing, writes
    the JSON and the plot; returns the metrics per controller."""
    from skyhold import Client

    scenario = scenario_from_args(args)
    kinds = compared_kinds(scenario) if args.compare else (args.controller,)
    # The same run without the drift, beside it: control and fault handling apart.
    with_clean = args.compare and scenario.fault_deg is not None
    info = make_plant().describe()
    print(describe(info))
    traces, results = {}, {}
    with server_address(args.address) as address, Client(address) as client:
        for kind in kinds:
            traces[kind] = fly(client, kind, make_plant, scenario, preset=args.preset, overrides=overrides)
            results[kind] = metrics(traces[kind], scenario)
            if with_clean:
                results[kind]["clean"] = fly_clean(client, kind, make_plant, scenario, preset=args.preset,
                                                   overrides=overrides)
    print(table(results))
    for kind, m in results.items():
        print(f"{kind}: {m['steps']} steps, {m.get('steps_per_second', 0):.0f} steps/s; "
              f"rpc {m.get('rpc_seconds', 0):.2f} s, simulator {m.get('simulator_seconds', 0):.2f} s, "
              f"wall {m.get('wall_seconds', 0):.2f} s")
    if args.json:
        write_json(args.json, results, scenario, info)
    if args.plot:
        plot(args.plot, traces, scenario, title)
        print(f"plot written to {args.plot}")
    return results
