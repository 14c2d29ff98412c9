"""The client benches the docs name run as written: briefly, against the
server under test, every mode answered and every ratio computed. (Their
figures are the benches' business, not a test's: nothing here is timed.)"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path
from types import ModuleType

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench"


def load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"skyhold_bench_{name}", BENCH / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_client_overhead_bench_steps_a_real_stream_object(capsys: pytest.CaptureFixture[str]) -> None:
    assert load("client_overhead").main(["--steps", "50", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    figures = dict(re.findall(r"^(generated stub alone|SessionStream.step)\s+([0-9.]+) us/step$", out, re.M))
    assert set(figures) == {"generated stub alone", "SessionStream.step"}, out
    assert all(float(v) > 0 for v in figures.values())


def test_the_client_bench_runs_every_mode_against_a_server(server_address: str, tmp_path: Path) -> None:
    bench = load("bench_client")
    out = tmp_path / "python.json"
    argv = ["--address", server_address, "--duration", "0.2", "--warmup", "0", "--batch-size", "4"]
    assert bench.main([*argv, "--json", str(out)]) == 0
    records = {r["mode"]: r for r in json.loads(out.read_text())}
    assert set(records) == {f"python-{m}" for m in bench.MODES}
    for mode, r in records.items():
        assert r["steps"] > 0, mode
        assert r["sessions"] == (4 if "batch" in mode or "formation" in mode else 1), mode
    for mode, base in bench.BASELINE_OF.items():
        r = records[f"python-{mode}"]
        assert r["baseline"] == f"python-{base}"
        assert set(r["ratio_to_baseline"]) == {"p50", "p99", "throughput"}
