"""Every fixed-wing JSBSim model of the wheel that the example can trim, and
the MuJoCo Aerosonde, in the acceptance scenario: 20 s in moderate turbulence
(severity 4), the 1-cosine gust, the attitude-sensor drift and clipping, a
20 deg roll and 5 deg pitch step, with a gyro and without one. The composite
must never be lost (without a gyro: wherever both baselines fly), never
chatter (more than 5 reversals/s on a surface), and its RMS tracking error
(root sum of squares over the axes) must be at most the cascade's.

The models and the result table are in docs/closed_loops.md, made by

    make sweep

(`jsbsim_sweep.py`, which tries every model of the wheel and says why it
leaves one out). This test flies a bounded subset (CI_MODELS: a light
single, the twin-engine utility aircraft, the small glider and the MuJoCo
Aerosonde) with the same code and settings, two worker processes through one
server; with SKYHOLD_FULL_SWEEP=1 (what `make sweep-test` sets) it flies all
of MODELS. It also checks that the wheel holds no model the lists do not
account for.
"""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

import pytest

pytest.importorskip("jsbsim")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import jsbsim_sweep  # noqa: E402

# What `jsbsim_sweep.py` flies with JSBSim 1.3.3 (the wheel's version in
# clients/python/pyproject.toml), and the MuJoCo Aerosonde.
MODELS = (
    "B747",
    "Boeing314",
    "C130",
    "Concorde",
    "DHC6",
    "F80C",
    "J3Cub",
    "MD11",
    "OV10",
    "SGS",
    "T37",
    "T38",
    "XB-70",
    "c172p",
    "c172r",
    "c172x",
    "c182",
    "c310",
    "f15",
    "f16",
    "minisgs",
    "p51d",
    "pa28",
    "pc7",
    "sgs126",
    "sgs233",
    "t6texan2",
    jsbsim_sweep.MUJOCO,
)
CI_MODELS = ("c172x", "DHC6", "minisgs", jsbsim_sweep.MUJOCO)
FULL = bool(os.environ.get("SKYHOLD_FULL_SWEEP"))
# What it leaves out, and why (its own words; docs/closed_loops.md).
EXCLUDED = {
    "737": "opens a network input socket",
    **{name: "does not answer its surfaces in flight" for name in ("fokker50", "L17")},
    "blank": "JSBSim cannot load it",
    **{
        name: "the surface does not move with its command"
        for name in (
            "787-8",
            "A4",
            "B17",
            "Camel",
            "F4N",
            "Pterosaur",
            "Short_S23",
            "Submarine_Scout",
            "f104",
            "fokker100",
            "global5000",
            "pogo-jsbsim",
        )
    },
    "A320": "no travel around trim",
    **{
        name: "neither JSBSim's trim nor the fallback trimmed"
        for name in (
            "F450",
            "J246",
            "L410",
            "Shuttle",
            "X15",
            "ah1s",
            "ball",
            "ballx",
            "dr1",
            "f22",
            "mk82",
            "paraglider",
            "weather-balloon",
            "wrightFlyer1903",
            "x24b",
        )
    },
    "ZLT-NT": "SVD did not converge",
}
# Known misses, measured by `make sweep` (docs/closed_loops.md, "Every JSBSim
# model"): each is expected to fail, strictly, so that a fix shows up.
KNOWN = {
    ("SGS", True): "chatters: a 16 m-span glider at 30 kt in turbulence of 3-4 m/s",
    ("minisgs", True): "chatters: aileron 5.8 reversals/s",
    ("sgs126", True): "chatters, 44% saturated (the cascade fares worse: RMS 34 deg)",
    ("f16", True): "RMS 6.2 > cascade 5.5 deg, 62% saturated",
    ("J3Cub", False): "chatters",
    ("c172p", False): "chatters",
    ("SGS", False): "chatters",
    ("minisgs", False): "chatters",
    ("sgs126", False): "chatters",
    ("OV10", False): "RMS 3.73 > cascade 3.58 deg",
    ("f16", False): "RMS 9.4 > cascade 5.9 deg",
    (jsbsim_sweep.MUJOCO, False): "RMS 6.9 > cascade 6.4 deg",
}
FLOWN = MODELS if FULL else CI_MODELS
# docs/closed_loops.md's sweep table is the measured sweep. The verdict
# compares with the cascade only, and the composite's RMS once grew to six
# times the table with every verdict passing (docs/controller.md, "An offset
# from the start"): past the table's figure by more than this share (and 0.05
# deg) it fails. The flights are seeded, so the figures repeat on a platform.
DOCUMENTED_RMS_MARGIN = 1.1


@functools.cache
def documented_rms() -> dict:
    """(aircraft, gyro) -> the composite's RMS in docs/closed_loops.md's
    sweep table (the rows under its `| aircraft | gyro | composite RMS` header)."""
    lines = (Path(__file__).resolve().parents[3] / "docs" / "closed_loops.md").read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| aircraft | gyro | composite RMS"))
    table = {}
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[2] != "lost":
            table[(cells[0], cells[1] == "yes")] = float(cells[2])
    return table


@pytest.fixture(scope="module")
def results(server_address: str) -> dict:
    flown = jsbsim_sweep.sweep(list(FLOWN), server_address, 20.0, 2)
    return {r["aircraft"]: r for r in flown}


def test_every_model_of_the_wheel_is_flown_or_left_out_for_a_reason():
    unaccounted = sorted(set(jsbsim_sweep.candidates()) - set(MODELS) - set(EXCLUDED))
    assert not set(MODELS) & set(EXCLUDED)
    assert not unaccounted, f"models of the wheel neither flown nor left out: {unaccounted}"


@pytest.mark.parametrize("gyro", [True, False], ids=["gyro", "no_gyro"])
@pytest.mark.parametrize("name", FLOWN)
def test_composite_meets_the_acceptance(results, name, gyro, request):
    result = results[name]
    assert "excluded" not in result, f"{name} was left out: {result.get('excluded')}"
    if (name, gyro) in KNOWN:
        request.applymarker(pytest.mark.xfail(reason=KNOWN[(name, gyro)], strict=True))
    why = jsbsim_sweep.verdict(result, gyro)
    assert not why, f"{name} {'with' if gyro else 'without'} a gyro: {why}"


@pytest.mark.parametrize("gyro", [True, False], ids=["gyro", "no_gyro"])
@pytest.mark.parametrize("name", FLOWN)
def test_composite_rms_stays_at_the_documented_figure(results, name, gyro):
    documented = documented_rms().get((name, gyro))
    assert documented is not None, f"{name} has no composite RMS in docs/closed_loops.md's sweep table"
    c = results[name]["controllers"]["composite" + ("" if gyro else "_no_gyro")]
    assert not c["lost_control"], c["lost_reason"]
    rms = jsbsim_sweep.total_rms(c)
    bound = DOCUMENTED_RMS_MARGIN * documented + 0.05
    assert rms <= bound, f"{name}: composite RMS {rms:.2f} deg, documented {documented:.2f} (bound {bound:.2f})"
