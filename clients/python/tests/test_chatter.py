"""The chatter rule is one rule in both languages: the Python module
`closed_loop.chatter` counts the reversals and rates of the commands the
simulator recorded exactly as the simulator's own summary does."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from skyhold.server import find_binary

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import closed_loop as cl  # noqa: E402


def test_the_rule_on_simple_sequences():
    square = [0.0 if (k // 5) % 2 == 0 else 0.01 for k in range(100)]
    assert cl.reversals(square, 1.0) == 18  # a held step does not break a sequence
    assert cl.reversals([0.0, 0.0009] * 50, 1.0) == 0  # below 0.1% of the travel
    assert cl.reversals([0.0, 0.002] * 50 + [0.0], 1.0) == 99
    c = cl.chatter(np.column_stack([square] * 3), [(-0.5, 0.5)] * 3, 0.01, 1.0)
    assert c["chattering"] and c["command_reversals_per_s"]["rudder"] == 18.0


@pytest.mark.parametrize("controller", ["composite", "backstepping"])
def test_python_counts_what_the_simulator_counts(tmp_path, controller):
    out = tmp_path / controller
    subprocess.run([str(find_binary()), "simulate", "--controller", controller, "--no-plots", "--out", str(out),
                    "--duration", "8"], check=True, capture_output=True)
    summary = json.loads((out / "summary.json").read_text())["controllers"][controller]
    rows = list(csv.DictReader((out / "trace.csv").open()))
    applied = np.array([[float(r[f"applied_{s}"]) for s in cl.SURFACES] for r in rows])
    limits = [(summary["config"]["surfaces"][s]["min"], summary["config"]["surfaces"][s]["max"])
              for s in cl.SURFACES]
    ours = cl.chatter(applied, limits, 0.01, len(rows) * 0.01)
    for surface in cl.SURFACES:
        assert ours["command_reversals_per_s"][surface] == pytest.approx(summary["command_reversals_per_s"][surface])
        assert ours["surface_rate_deg_s"][surface] == pytest.approx(summary["surface_rate_deg_s"][surface], rel=1e-6)
    assert ours["chattering"] == summary["chattering"]
