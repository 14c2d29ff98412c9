#!/usr/bin/env python3
"""Flies every fixed-wing aircraft shipped with JSBSim's PyPI wheel that the
JSBSim example can trim, and the MuJoCo Aerosonde of mujoco_loop.py, composite
against cascade (and backstepping without a gyro), with and without a gyro,
in the acceptance scenario (moderate turbulence, the 1-cosine gust, the
attitude-sensor drift and clipping), and says which models it left out and why.

    make sweep          # all of them: the table of docs/closed_loops.md
    python clients/python/examples/jsbsim_sweep.py --json sweep.json --markdown sweep.md
    python clients/python/examples/jsbsim_sweep.py --aircraft c172x DHC6 MuJoCo-aerosonde
    python clients/python/examples/jsbsim_sweep.py --all-kinds --markdown-kinds kinds.md

`--all-kinds` flies every controller kind (INDI only with the gyro), each
with the drift and without it, and `--markdown-kinds` writes their
roll/pitch, yaw and sideslip apart: the four-controller tables of
docs/closed_loops.md.

Nothing is hard-coded about which model is an aeroplane: each one is loaded,
and it is left out at the first step it fails (it has no wing, no aileron,
elevator or rudder command, it opens a network socket when loaded, neither
trim converges, a surface does not move, or its identified G is singular).
Two worker processes fly the models, one model each at a time, through one
server; every run is deterministic on its own. See docs/closed_loops.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing
import os
import re
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import closed_loop as cl  # noqa: E402
import jsbsim_loop  # noqa: E402

os.environ.setdefault("JSBSIM_DEBUG", "0")
import jsbsim  # noqa: E402

# The acceptance scenario (docs/closed_loops.md): 20 s so that the drift (t = 10 s)
# and the gust (t = 12 s) are both in; a 20 deg roll and 5 deg pitch step at 2 s.
SCENARIO = ["--turbulence", "4", "--seed", "1", "--gust", "--fault", "--clip", "--roll-step", "20",
            "--pitch-step", "5"]
# Moderate turbulence (3 to 4 m/s) is 40% of the airspeed of a glider at its
# default (C_L = 0.4) 8 m/s: no controller tracks there. Every model flies at
# least this fast (it changes only the minisgs).
MIN_AIRSPEED_KT = 30.0
KINDS = ("composite", "cascade")
# Without a gyro the composite must not lose what both baselines fly.
KINDS_NO_GYRO = ("composite", "backstepping", "cascade")


def candidates() -> list[str]:
    """Every model directory of the wheel with an XML of its own name."""
    root = Path(jsbsim.get_default_root_dir()) / "aircraft"
    return sorted(d.name for d in root.iterdir() if (d / f"{d.name}.xml").is_file())


def opens_socket(name: str) -> bool:
    """Whether loading the model binds a network port (an `<input port=...>`)."""
    text = (Path(jsbsim.get_default_root_dir()) / "aircraft" / name / f"{name}.xml").read_text(errors="replace")
    text = re.sub(r"<!--.*?-->", "", text, flags=re.S)
    return re.search(r"<input\b[^>]*\bport\s*=", text) is not None


def classify(name: str) -> str:
    """Why `name` is not a fixed-wing aeroplane with the three surfaces ('' if it is one)."""
    if opens_socket(name):
        return "opens a network input socket when loaded (left out to keep the tests off the network)"
    with jsbsim_loop.quiet_stdout():
        fdm = jsbsim.FGFDMExec(None)
        fdm.set_debug_level(0)
        if not fdm.load_model(name):
            return "JSBSim cannot load it"
    if fdm["metrics/Sw-sqft"] <= 0.0:
        return "no wing (metrics/Sw-sqft is 0)"
    props = fdm.get_property_manager()
    missing = [p for p in jsbsim_loop.COMMANDS + ("fcs/elevator-pos-rad", "fcs/rudder-pos-rad",
                                                   "fcs/left-aileron-pos-rad") if not props.hasNode(p)]
    if missing:
        return f"not a fixed-wing aircraft with aileron, elevator and rudder (no {', '.join(missing)})"
    return ""


def total_rms(m: dict) -> float:
    return float(np.sqrt(sum(v**2 for v in m["rms_tracking_error_deg"].values())))


# The MuJoCo Aerosonde (mujoco_loop.py) flies in the same scenario under this name.
MUJOCO = "MuJoCo-aerosonde"


def _mujoco_template(duration: float):
    import mujoco_loop

    args = mujoco_loop.parser().parse_args(["--duration", str(duration), *SCENARIO])
    scenario = cl.scenario_from_args(args)
    return scenario, mujoco_loop.Template(args, scenario)


def fly_model(task: tuple[str, str, float, bool]) -> dict:
    """Trims, probes and flies one model; the result or the reason it is left
    out. With `all_kinds`, every kind the gyro mode allows, each also without
    the drift (its metrics under "clean")."""
    name, address, duration, all_kinds = task
    from skyhold import Client

    out: dict = {"aircraft": name}
    started = time.perf_counter()
    if name == MUJOCO:
        scenario, template = _mujoco_template(duration)
    else:
        why = classify(name)
        if why:
            out["excluded"] = why
            return out
        args = jsbsim_loop.parser().parse_args(["--aircraft", name, "--duration", str(duration),
                                                "--min-airspeed", str(MIN_AIRSPEED_KT), *SCENARIO])
        scenario = cl.scenario_from_args(args)
        try:
            with jsbsim_loop.quiet_stdout():
                template = jsbsim_loop.Template(args, scenario)
        except (SystemExit, RuntimeError, jsbsim.TrimFailureError, np.linalg.LinAlgError) as exc:
            out["excluded"] = f"not trimmed or probed: {exc}"
            return out
    g = template.reference.effectiveness
    if not np.all(np.isfinite(g)) or abs(np.linalg.det(g)) < 1e-9 * np.prod(np.linalg.norm(g, axis=1)):
        out["excluded"] = "its identified control effectiveness is singular"
        return out
    out["plant"] = template.reference.describe()
    results: dict = {}
    with Client(address, timeout=30.0) as client:
        for gyro in (True, False):
            sc = scenario if gyro else dataclasses.replace(scenario, gyro=False)
            kinds = cl.compared_kinds(sc) if all_kinds else KINDS if gyro else KINDS_NO_GYRO
            for kind in kinds:
                trace = cl.fly(client, kind, template, sc)
                key = f"{kind}{'' if gyro else '_no_gyro'}"
                results[key] = cl.metrics(trace, sc)
                if all_kinds:
                    results[key]["clean"] = cl.fly_clean(client, kind, template, sc)
    out["controllers"] = results
    out["seconds"] = time.perf_counter() - started
    if _same_flight(results["composite"], results["cascade"]):
        # Two controllers, one flight: the aircraft ignores its surfaces in
        # flight (an FCS that reads FlightGear properties the probe created at 0).
        out = {"aircraft": name, "excluded": "it does not answer its surfaces in flight (both controllers fly the "
                                             "same track; its FCS reads FlightGear properties JSBSim alone lacks)"}
    return out


def _same_flight(a: dict, b: dict) -> bool:
    return all(math.isclose(a["rms_tracking_error_deg"][x], b["rms_tracking_error_deg"][x], rel_tol=1e-6)
               for x in cl.AXES)


def verdict(result: dict, gyro: bool) -> str:
    """'' when the composite meets the acceptance in this mode, else why not:
    never lost (without a gyro: where both baselines fly), never chattering,
    RMS (root sum of squares over the axes) at most the cascade's."""
    suffix = "" if gyro else "_no_gyro"
    c, k = result["controllers"][f"composite{suffix}"], result["controllers"][f"cascade{suffix}"]
    problems = []
    baselines_fly = gyro or not (k["lost_control"] or result["controllers"]["backstepping_no_gyro"]["lost_control"])
    if c["lost_control"] and (gyro or baselines_fly):
        problems.append(f"lost ({c['lost_reason']})")
    if c["chattering"]:
        surface, rate = max(c["command_reversals_per_s"].items(), key=lambda kv: kv[1])
        problems.append(f"chatters ({surface} {rate:.1f} reversals/s)")
    if not k["lost_control"] and not c["lost_control"] and total_rms(c) > total_rms(k):
        problems.append(f"RMS {total_rms(c):.2f} > cascade {total_rms(k):.2f} deg")
    return "; ".join(problems)


def sweep(names: list[str], address: str, duration: float, workers: int, all_kinds: bool = False) -> list[dict]:
    tasks = [(n, address, duration, all_kinds) for n in names]
    if workers <= 1:
        return [fly_model(t) for t in tasks]
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        return pool.map(fly_model, tasks, chunksize=1)


def _rms(m: dict | None) -> str:
    return "-" if m is None else "lost" if m["lost_control"] else f"{total_rms(m):.2f}"


def rows(results: list[dict]) -> list[tuple[str, ...]]:
    """One row per flown model and gyro mode: aircraft, gyro, the RMS of the
    composite, cascade and backstepping (root sum of squares over the axes,
    deg), the composite's worst surface reversal rate and saturation, the verdict."""
    out = []
    for r in results:
        if "excluded" in r:
            continue
        for gyro in (True, False):
            s = "" if gyro else "_no_gyro"
            c, k = r["controllers"][f"composite{s}"], r["controllers"][f"cascade{s}"]
            b = r["controllers"].get(f"backstepping{s}")
            rev = max(c["command_reversals_per_s"].values())
            out.append((r["aircraft"], "yes" if gyro else "no", _rms(c), _rms(k), _rms(b), f"{rev:.1f}",
                        f"{100 * c['saturated_fraction']:.1f}", verdict(r, gyro) or "ok"))
    return out


def table(results: list[dict]) -> str:
    widths = (16, 5, 14, 12, 12, 9, 6)
    head = ("aircraft", "gyro", "composite RMS", "cascade RMS", "backstep RMS", "rev/s max", "sat %")
    line = lambda cells: " ".join(  # noqa: E731
        f"{c:<{w}}" if i < 2 else f"{c:>{w}}" for i, (c, w) in enumerate(zip(cells, widths)))
    lines = [line(head) + "  verdict"] + [line(row[:-1]) + f"  {row[-1]}" for row in rows(results)]
    lines.append("left out:")
    lines += [f"  {r['aircraft']}: {r['excluded']}" for r in results if "excluded" in r]
    return "\n".join(lines)


def markdown(results: list[dict]) -> str:
    """The table of docs/closed_loops.md."""
    head = ("aircraft", "gyro", "composite RMS", "cascade RMS", "backstepping RMS",
            "composite rev/s (worst surface)", "composite saturated %", "verdict")
    lines = ["| " + " | ".join(head) + " |", "|---|---|---:|---:|---:|---:|---:|---|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows(results)]
    return "\n".join(lines) + "\n"


def _apart(m: dict) -> str:
    if m["lost_control"]:
        return "lost | | |"
    r = m["rms_tracking_error_deg"]
    return f"{r['roll']:.2f} / {r['pitch']:.2f} | {r['yaw']:.2f} | {m['rms_sideslip_deg']:.2f} |"


def markdown_kinds(results: list[dict]) -> str:
    """Every kind's roll/pitch, yaw and sideslip RMS (deg) without the
    drift and with it, and its worst surface's reversals per second (with
    the drift), per model and gyro mode."""
    head = ("aircraft", "gyro", "controller", "clean roll / pitch", "yaw", "beta", "drift roll / pitch", "yaw",
            "beta", "rev/s")
    lines = ["| " + " | ".join(head) + " |", "|---|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        if "excluded" in r:
            continue
        for key, m in r["controllers"].items():
            if "clean" not in m:
                continue
            kind, gyro = (key[: -len("_no_gyro")], "no") if key.endswith("_no_gyro") else (key, "yes")
            rev = max(m["command_reversals_per_s"].values())
            lines.append(f"| {r['aircraft']} | {gyro} | {kind} | {_apart(m['clean'])} {_apart(m)} {rev:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--aircraft", nargs="*", default=None,
                   help=f"models to try (default: every one in the wheel, and {MUJOCO})")
    p.add_argument("--duration", type=float, default=20.0, help="simulated time per run, s (default 20)")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--address", default=None, help="a running skyhold server (default: start one)")
    p.add_argument("--json", default=None, metavar="FILE", help="write every result as JSON")
    p.add_argument("--markdown", default=None, metavar="FILE", help="write the table as Markdown")
    p.add_argument("--all-kinds", action="store_true",
                   help="fly every controller kind (INDI only with the gyro), each with and without the drift")
    p.add_argument("--markdown-kinds", default=None, metavar="FILE",
                   help="with --all-kinds: write the per-kind table (roll/pitch, yaw, sideslip; clean, drift)")
    args = p.parse_args(argv)
    if args.markdown_kinds and not args.all_kinds:
        p.error("--markdown-kinds needs --all-kinds")
    names = args.aircraft or [*candidates(), MUJOCO]
    with cl.server_address(args.address) as address:
        results = sweep(names, address, args.duration, args.workers, args.all_kinds)
    print(table(results))
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(markdown(results))
    if args.markdown_kinds:
        with open(args.markdown_kinds, "w") as f:
            f.write(markdown_kinds(results))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2, default=lambda x: None if isinstance(x, float) and math.isnan(x) else x)
            f.write("\n")
    return results


if __name__ == "__main__":
    main()
