"""The attitude loop closed around the MuJoCo Aerosonde (1 kHz rigid body,
controller at 100 Hz) through a real server: 30 s in moderate Dryden
turbulence (severity 4), a 20 deg roll step and a 5 deg pitch step, the
attitude sensor drifting by (3, -2, 4) deg and clipped at roll +-22, pitch
+-20 deg, gyro rates passed through.

The bounds were measured with (see docs/closed_loops.md for the tables):

    python clients/python/examples/mujoco_loop.py --compare --turbulence 4 --seed 1 \
        --fault --clip --json mujoco.json
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import closed_loop as cl  # noqa: E402
import mujoco_loop  # noqa: E402

SCENARIO = ["--duration", "30", "--turbulence", "4", "--seed", "1", "--roll-step", "20", "--pitch-step", "5",
            "--fault", "--clip"]
# Composite controller, seed 1: measured RMS tracking error (roll, pitch, yaw)
# 0.74, 1.38, 1.08 deg with the gains derived for the probed G (0.21, 0.08,
# 0.11 before, with its surfaces chattering); the bounds leave 2.5-3x for
# platform differences. See docs/closed_loops.md.
COMPOSITE_RMS_BOUND_DEG = (2.0, 3.5, 3.0)
ATTITUDE_BOUND_DEG = {"roll": 45.0, "pitch": 35.0}


@pytest.fixture(scope="module")
def runs(client) -> dict:
    args = mujoco_loop.parser().parse_args(SCENARIO)
    scenario = cl.scenario_from_args(args)
    template = mujoco_loop.Template(args, scenario)
    out = {}
    for kind in ("composite", "cascade"):
        trace = cl.fly(client, kind, template, scenario)
        out[kind] = (trace, cl.metrics(trace, scenario), scenario)
    return out


def test_composite_stays_controlled(runs):
    trace, m, scenario = runs["composite"]
    assert not m["lost_control"], m["lost_reason"]
    assert m["steps"] == scenario.steps
    for key in ("truth", "rates", "command", "estimate"):
        assert np.all(np.isfinite(trace.arrays(key))), f"non-finite {key}"
    attitude = np.degrees(np.abs(trace.arrays("truth")))
    assert attitude[:, 0].max() < ATTITUDE_BOUND_DEG["roll"]
    assert attitude[:, 1].max() < ATTITUDE_BOUND_DEG["pitch"]


def test_surfaces_stay_within_their_probed_limits(runs):
    for kind, (trace, _, _) in runs.items():
        commands = trace.arrays("command")
        for j, (lo, hi) in enumerate(trace.limits):
            assert lo < 0 < hi
            assert commands[:, j].min() >= lo - 1e-9 and commands[:, j].max() <= hi + 1e-9, (
                f"{kind}: {cl.SURFACES[j]} outside [{lo}, {hi}]")


def test_probe_finds_the_servo_limits_around_trim():
    # The servos deflect +-25 deg; the elevator is trimmed at about -7 deg,
    # so the probe must find ~18 deg of travel one way and ~32 the other.
    plant = mujoco_loop.MuJoCoUAV(mujoco_loop.DEFAULT_AIRFRAME)
    aileron, elevator, rudder = (np.degrees(lim) for lim in plant.surfaces.limits)
    assert aileron == pytest.approx((-25.0, 25.0))
    assert rudder == pytest.approx((-25.0, 25.0))
    trim = np.degrees(plant.trim_elevator)
    assert sorted(np.abs(elevator)) == pytest.approx(sorted([25.0 + trim, 25.0 - trim]))
    # In the server's convention G has the diagonal signs (+, -, -).
    assert np.sign(np.diag(plant.effectiveness)).tolist() == cl.CONVENTION.tolist()


def test_composite_tracks_within_the_measured_bound(runs):
    rms = runs["composite"][1]["rms_tracking_error_deg"]
    for axis, bound in zip(cl.AXES, COMPOSITE_RMS_BOUND_DEG):
        assert rms[axis] <= bound, f"composite RMS {axis} error {rms[axis]:.3f} deg > {bound} deg"


def test_composite_is_no_worse_than_the_cascade(runs):
    def total(m: dict) -> float:
        return float(np.sqrt(sum(v**2 for v in m["rms_tracking_error_deg"].values())))

    composite, cascade = runs["composite"][1], runs["cascade"][1]
    assert not composite["lost_control"]
    if cascade["lost_control"]:
        return  # a shorter run's RMS is not comparable; flying beats losing it
    assert total(composite) <= total(cascade), (
        f"composite RMS {composite['rms_tracking_error_deg']} vs cascade {cascade['rms_tracking_error_deg']}")


def test_composite_does_not_chatter(runs):
    m = runs["composite"][1]
    assert not m["chattering"], f"composite reverses {m['command_reversals_per_s']} per s"


def test_the_comparison_flies_every_kind_with_and_without_the_drift(client, capsys):
    """`--compare --fault`: all four kinds (INDI with the gyro), each also
    without the drift, and the report with roll/pitch, yaw and sideslip
    apart; without the gyro INDI is left out."""
    args = mujoco_loop.parser().parse_args(["--duration", "8", "--roll-step", "10", "--fault", "--compare",
                                            "--address", client.address])
    results = cl.run(args, mujoco_loop.Template(args, cl.scenario_from_args(args)), "test")
    assert list(results) == list(cl.KINDS)
    out = capsys.readouterr().out
    assert "no sensor drift" in out and "beta" in out
    for kind, m in results.items():
        assert not m["lost_control"] and not m["clean"]["lost_control"], kind
        assert np.isfinite(m["rms_sideslip_deg"]) and np.isfinite(m["clean"]["rms_sideslip_deg"])
    # The clean twin is the same run without the drift, whose ramp (centred
    # at 10 s) is 0.25 deg of roll by 8 s: the cascade follows the sensor,
    # so its roll error differs measurably between the two.
    drift = results["cascade"]["rms_tracking_error_deg"]["roll"]
    clean = results["cascade"]["clean"]["rms_tracking_error_deg"]["roll"]
    assert abs(drift - clean) > 1e-3, (drift, clean)
    no_gyro = cl.scenario_from_args(mujoco_loop.parser().parse_args(["--no-gyro"]))
    assert "indi" not in cl.compared_kinds(no_gyro)
