"""The attitude loop closed around JSBSim's c172x and minisgs through a real
server: 30 s in moderate turbulence (MIL-spec severity 4), a 20 deg roll step
and a 5 deg pitch step, the attitude sensor drifting by (3, -2, 4) deg and
clipped at roll +-22, pitch +-20 deg, gyro rates passed through.

The bounds were measured with (see docs/closed_loops.md for the tables):

    python clients/python/examples/jsbsim_loop.py --aircraft c172x --compare \
        --turbulence 4 --seed 1 --fault --clip --json c172x.json
    python clients/python/examples/jsbsim_loop.py --aircraft minisgs --airspeed 30 --compare \
        --turbulence 4 --seed 1 --fault --clip --json minisgs.json
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("jsbsim")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import closed_loop as cl  # noqa: E402
import jsbsim_loop  # noqa: E402
import jsbsim_sweep  # noqa: E402

SCENARIO = ["--duration", "30", "--turbulence", "4", "--seed", "1", "--roll-step", "20", "--pitch-step", "5",
            "--fault", "--clip"]
# The glider flies at 30 kt: at its default (C_L = 0.4) speed of 8 m/s the
# turbulence's sigma of 3-4 m/s is half its airspeed.
AIRCRAFT = {"c172x": [], "minisgs": ["--airspeed", "30"]}

# Composite controller, seed 1: measured RMS tracking error (roll, pitch, yaw)
# c172x 0.38, 0.39, 0.60 deg; minisgs 2.90, 1.30, 4.73 deg. The bounds leave
# ~3x for platform differences. See docs/closed_loops.md. (Before the gains were
# derived from bandwidths, the composite measured 0.09, 0.08, 0.07 and 0.19, 0.06, 0.21 deg with its
# surfaces reversing 11-19 and 19-30 times a second: chattering.)
COMPOSITE_RMS_BOUND_DEG = {
    "c172x": (1.2, 1.2, 1.8),
    "minisgs": (9.0, 4.0, 14.0),
}
# The glider at 30 kt in 3-4 m/s turbulence: its aileron reverses 6.0 times a
# second (measured), above the chatter line of 5 (docs/closed_loops.md).
CHATTER_KNOWN = {"minisgs": "aileron 6.0 reversals/s (30 kt glider in moderate turbulence)"}
# Bounded attitude: the 20 deg bank plus turbulence stays well inside this.
ATTITUDE_BOUND_DEG = {"roll": 45.0, "pitch": 35.0}


@pytest.fixture(scope="module", params=list(AIRCRAFT))
def flights(request: pytest.FixtureRequest, client) -> tuple[str, dict]:
    name = request.param
    args = jsbsim_loop.parser().parse_args(["--aircraft", name, *AIRCRAFT[name], *SCENARIO])
    scenario = cl.scenario_from_args(args)
    template = jsbsim_loop.Template(args, scenario)
    runs = {}
    for kind in ("composite", "cascade"):
        trace = cl.fly(client, kind, template, scenario)
        runs[kind] = (trace, cl.metrics(trace, scenario), scenario)
    return name, runs


@pytest.mark.parametrize("name, method", [("c172x", "jsbsim full trim"), ("minisgs", "newton fallback")])
def test_trim_holds_and_the_probe_finds_travel_around_it(name, method):
    plant = jsbsim_loop.JSBSimAircraft(name, airspeed_kts=30.0 if name == "minisgs" else None)
    assert plant.trim_method.startswith(method)
    start = plant.truth()
    for _ in range(int(round(5.0 / plant.sim_dt))):  # 5 s open loop at trim
        plant.fdm.run()
    drift = np.degrees(np.abs(cl.wrap(plant.truth().attitude - start.attitude)))
    assert drift.max() < 0.1, f"{name}: {drift} deg in 5 s"
    for axis, (lo, hi) in zip(plant.surfaces.axes, plant.surfaces.limits):
        assert lo < 0 < hi and np.all(np.diff(axis.controller_table()[0]) > 0), axis
    # The trim uses part of the elevator's travel, so what is left is uneven.
    lo, hi = plant.surfaces.limits[1]
    assert abs(abs(lo) - hi) > 0.05
    assert np.sign(np.diag(plant.effectiveness)).tolist() == cl.CONVENTION.tolist()


def test_composite_stays_controlled(flights):
    name, runs = flights
    trace, m, scenario = runs["composite"]
    assert not m["lost_control"], f"{name}: {m['lost_reason']}"
    assert m["steps"] == scenario.steps
    for key in ("truth", "rates", "command", "estimate"):
        assert np.all(np.isfinite(trace.arrays(key))), f"{name}: non-finite {key}"
    attitude = np.degrees(np.abs(trace.arrays("truth")))
    assert attitude[:, 0].max() < ATTITUDE_BOUND_DEG["roll"]
    assert attitude[:, 1].max() < ATTITUDE_BOUND_DEG["pitch"]


def test_surfaces_stay_within_their_probed_limits(flights):
    name, runs = flights
    for kind, (trace, m, _) in runs.items():
        commands = trace.arrays("command")
        for j, (lo, hi) in enumerate(trace.limits):
            assert lo < 0 < hi, f"{name}: {cl.SURFACES[j]} limits {lo, hi} do not bracket trim"
            assert commands[:, j].min() >= lo - 1e-9 and commands[:, j].max() <= hi + 1e-9, (
                f"{name} {kind}: {cl.SURFACES[j]} outside [{lo}, {hi}]")


def test_composite_tracks_within_the_measured_bound(flights):
    name, runs = flights
    rms = runs["composite"][1]["rms_tracking_error_deg"]
    for axis, bound in zip(cl.AXES, COMPOSITE_RMS_BOUND_DEG[name]):
        assert rms[axis] <= bound, f"{name}: composite RMS {axis} error {rms[axis]:.3f} deg > {bound} deg"


def test_composite_is_no_worse_than_the_cascade(flights):
    name, runs = flights

    def total(m: dict) -> float:
        return float(np.sqrt(sum(v**2 for v in m["rms_tracking_error_deg"].values())))

    composite, cascade = runs["composite"][1], runs["cascade"][1]
    assert not composite["lost_control"]
    if cascade["lost_control"]:
        return  # a shorter run's RMS is not comparable; flying beats losing it
    assert total(composite) <= total(cascade), (
        f"{name}: composite RMS {composite['rms_tracking_error_deg']} vs cascade {cascade['rms_tracking_error_deg']}")


def test_composite_does_not_chatter(flights, request):
    name, runs = flights
    if name in CHATTER_KNOWN:
        request.applymarker(pytest.mark.xfail(reason=CHATTER_KNOWN[name], strict=True))
    m = runs["composite"][1]
    assert not m["chattering"], f"{name}: composite reverses {m['command_reversals_per_s']} per s"


# The twin-engine utility aircraft without a gyro in the sweep's acceptance
# scenario, where the 20 deg bank plus the 3 deg roll drift passes the 22 deg
# roll range: five turbulence seeds, each with the drift and without (one
# probe per seed for both, as --compare does). Measured (docs/closed_loops.md,
# "Why the DHC-6 was lost"): the composite flies all ten; backstepping is lost
# on two with the drift, the cascade on none.
DHC6_NO_GYRO = ["--aircraft", "DHC6", "--duration", "20", "--min-airspeed", str(jsbsim_sweep.MIN_AIRSPEED_KT),
                *jsbsim_sweep.SCENARIO, "--no-gyro"]


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_without_a_gyro_the_composite_is_not_lost_where_both_baselines_fly(client, seed):
    args = jsbsim_loop.parser().parse_args([*DHC6_NO_GYRO, "--seed", str(seed)])
    drift = cl.scenario_from_args(args)
    template = jsbsim_loop.Template(args, drift)
    for scenario in (drift, dataclasses.replace(drift, fault_deg=None)):
        run = "with the drift" if scenario.fault_deg is not None else "clean"
        composite = cl.metrics(cl.fly(client, "composite", template, scenario), scenario)
        assert not composite["chattering"], f"seed {seed} {run}: {composite['command_reversals_per_s']}"
        if not composite["lost_control"]:
            continue
        # Lost: a failure unless a baseline is lost too.
        baselines = {kind: cl.metrics(cl.fly(client, kind, template, scenario), scenario)["lost_control"]
                     for kind in ("backstepping", "cascade")}
        assert any(baselines.values()), f"seed {seed} {run}: {composite['lost_reason']}, both baselines fly"


# An uncalibrated gyro on the c172x: a bias of (1, -1, 0.5) deg/s. Measured
# (seed 1, docs/closed_loops.md, "A biased gyro"): the composite fits it over
# its healthy period (fault.estimate_gyro_bias, the presets' choice) and flies
# as with an unbiased gyro; without the fit it reads the bias as a growing
# sensor drift and flies into it (RMS 10.1, 13.8, 9.8 deg, surfaces at their
# limits on 44% of the steps).
GYRO_BIAS = ["--aircraft", "c172x", *SCENARIO, "--gyro-bias", "1,-1,0.5"]


def test_a_gyro_bias_is_fitted_and_without_the_fit_flown_into(client):
    args = jsbsim_loop.parser().parse_args(GYRO_BIAS)
    biased = cl.scenario_from_args(args)
    assert biased.gyro_bias_fit
    template = jsbsim_loop.Template(args, biased)
    fitted = cl.metrics(cl.fly(client, "composite", template, biased), biased)
    unfitting = dataclasses.replace(biased, gyro_bias_fit=False)
    unfitted = cl.metrics(cl.fly(client, "composite", template, unfitting), unfitting)
    assert max(unfitted["rms_tracking_error_deg"].values()) > 5.0, unfitted["rms_tracking_error_deg"]
    assert not fitted["lost_control"], fitted["lost_reason"]
    assert not fitted["chattering"], fitted["command_reversals_per_s"]
    for axis, bound in zip(cl.AXES, COMPOSITE_RMS_BOUND_DEG["c172x"]):
        rms = fitted["rms_tracking_error_deg"][axis]
        assert rms <= bound, f"fitted: composite RMS {axis} error {rms:.3f} deg > {bound} deg"


# JSBSim's sensors are exact, so the composite is told an attitude noise of
# about 0 (`measure_noise`). Its fault observer also fits a sensor offset
# present from the start; one the healthy period's small motions cannot
# resolve was once taken as real: the Concorde's pitch, 3.3 deg from its
# first 2 s of trimmed flight in turbulence, then flown into (pitch RMS 2.9
# deg against 0.4 without the fit), and the c172x's 0.66 deg. The fit's tests
# now judge by no less than 0.05 deg of noise (docs/controller.md, "An offset
# from the start").
EXACT_SENSORS = ["--aircraft", "Concorde", "--duration", "6", "--turbulence", "4", "--seed", "1"]


def test_exact_sensors_in_turbulence_are_not_read_as_a_sensor_offset(client):
    args = jsbsim_loop.parser().parse_args(EXACT_SENSORS)
    scenario = cl.scenario_from_args(args)
    assert scenario.fault_deg is None and scenario.gyro_bias_fit
    trace = cl.fly(client, "composite", jsbsim_loop.Template(args, scenario), scenario)
    assert not trace.lost_control, trace.lost_reason
    estimate = np.degrees(np.abs(trace.arrays("fault_estimate")))
    assert estimate.max() < 0.5, f"a sensor fault of {estimate.max(axis=0)} deg read where none is"
