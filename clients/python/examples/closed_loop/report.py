"""Metrics of a run, the comparison table, the JSON report and the plot."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import numpy as np

from .chatter import chatter
from .scenario import AXES, SURFACES, Scenario, wrap

if TYPE_CHECKING:
    from .loop import Trace


def _axes(v) -> dict:
    return {"roll": float(v[0]), "pitch": float(v[1]), "yaw": float(v[2])}


def metrics(trace: Trace, scenario: Scenario) -> dict:
    """Tracking error is truth minus the reference the controller tracked
    (what the aircraft did, not what the controller believes), over the whole
    run; the sideslip is the truth's (how well turns are coordinated, the
    rudder's job, apart from the heading); the chatter metrics are
    `chatter.chatter`'s."""
    if not trace.t:
        nan = {a: float("nan") for a in AXES}
        return {"rms_tracking_error_deg": nan, "max_abs_tracking_error_deg": nan, "saturated_fraction": 1.0,
                "rms_sideslip_deg": float("nan"),
                "lost_control": True, "lost_reason": trace.lost_reason, "steps": 0, "chattering": False,
                "surface_rate_deg_s": dict.fromkeys(SURFACES, 0.0),
                "command_reversals_per_s": dict.fromkeys(SURFACES, 0.0)}
    err = np.degrees(wrap(trace.arrays("truth") - trace.arrays("reference")))
    rms = np.sqrt(np.mean(err**2, axis=0))
    mx = np.max(np.abs(err), axis=0)
    n = len(trace.t)
    commands = trace.arrays("command")
    within = all(
        np.all(commands[:, j] >= lo - 1e-9) and np.all(commands[:, j] <= hi + 1e-9)
        for j, (lo, hi) in enumerate(trace.limits)
    )
    lost_control = trace.lost_control or n < scenario.steps or not np.all(np.isfinite(err))
    return {
        "rms_tracking_error_deg": _axes(rms),
        "rms_sideslip_deg": float(np.degrees(np.sqrt(np.mean(trace.arrays("sideslip") ** 2)))),
        "max_abs_tracking_error_deg": _axes(mx),
        "saturated_fraction": float(np.mean(trace.saturated)),
        "lost_control": bool(lost_control),
        "lost_reason": trace.lost_reason,
        "commands_within_limits": bool(within),
        "max_abs_attitude_deg": _axes(np.max(np.abs(np.degrees(trace.arrays("truth"))), axis=0)),
        "airspeed_range_mps": [float(np.min(trace.airspeed)), float(np.max(trace.airspeed))],
        **chatter(commands, trace.limits, scenario.dt, n * scenario.dt),
        "steps": n,
        "steps_per_second": n / trace.wall_s if trace.wall_s > 0 else float("nan"),
        "rpc_seconds": trace.rpc_s,
        "simulator_seconds": trace.sim_s,
        "wall_seconds": trace.wall_s,
    }


def _per_surface(values: dict, digits: int) -> str:
    return "/".join(f"{values.get(s, float('nan')):.{digits}f}" for s in SURFACES)


def _apart(m: dict) -> str:
    r = m["rms_tracking_error_deg"]
    return f"{r['roll']:6.2f} {r['pitch']:6.2f} {r['yaw']:6.2f} {m['rms_sideslip_deg']:6.2f}"


def fair_table(results: dict) -> str:
    """Roll and pitch (the attitude loop), yaw (the heading) and sideslip
    (the coordination), RMS over the run, without the sensor drift beside
    with it: what each controller's control is worth and what its fault
    handling adds. Empty when no result has its clean twin."""
    if not any("clean" in m for m in results.values()):
        return ""
    cols = f"{'roll':>6} {'pitch':>6} {'yaw':>6} {'beta':>6}"
    lines = [f"{'':<13} {'no sensor drift':^27} | {'with the drift':^27}", f"{'controller':<13} {cols} | {cols}"]
    for kind, m in results.items():
        clean = _apart(m["clean"]) if "clean" in m else " " * 27
        lines.append(f"{kind:<13} {clean} | {_apart(m)}")
    lines.append("RMS over the run, deg; beta = true sideslip")
    return "\n".join(lines)


def table(results: dict) -> str:
    head = (f"{'controller':<13} {'RMS roll':>8} {'pitch':>6} {'yaw':>6} {'beta':>6}  {'max roll':>8} {'pitch':>6} {'yaw':>6}"
            f"  {'sat %':>6}  {'lost':>4}  {'rev/s a/e/r':>15} {'|du/dt| a/e/r':>15} {'chat':>4}"
            f"  {'steps/s':>7} {'rpc s':>6} {'sim s':>6}")
    lines = [head, "-" * len(head)]
    for kind, m in results.items():
        r, x = m["rms_tracking_error_deg"], m["max_abs_tracking_error_deg"]
        lines.append(
            f"{kind:<13} {r['roll']:8.2f} {r['pitch']:6.2f} {r['yaw']:6.2f} {m['rms_sideslip_deg']:6.2f}  "
            f"{x['roll']:8.2f} {x['pitch']:6.2f} "
            f"{x['yaw']:6.2f}  {100 * m['saturated_fraction']:6.1f}  {'yes' if m['lost_control'] else 'no':>4}  "
            f"{_per_surface(m['command_reversals_per_s'], 1):>15} {_per_surface(m['surface_rate_deg_s'], 0):>15} "
            f"{'yes' if m['chattering'] else 'no':>4}  "
            f"{m.get('steps_per_second', float('nan')):7.0f} {m.get('rpc_seconds', float('nan')):6.2f} "
            f"{m.get('simulator_seconds', float('nan')):6.2f}"
        )
    lines.append("tracking error = truth - the reference tracked, deg, whole run; beta = RMS true sideslip, deg;\n"
                 "sat % = steps with any surface "
                 "saturated; rev/s = command reversals per second (steps > 0.1% of travel changing sign);\n"
                 "|du/dt| = mean surface rate, deg/s; chat = more than 5 reversals/s on a surface")
    for kind, m in results.items():
        if m.get("lost_reason"):
            lines.append(f"{kind}: lost control at {m['lost_reason']}")
        if m.get("clean", {}).get("lost_reason"):
            lines.append(f"{kind}, no sensor drift: lost control at {m['clean']['lost_reason']}")
    fair = fair_table(results)
    return "\n".join(lines) + ("\n\n" + fair if fair else "")


def write_json(path: str, results: dict, scenario: Scenario, plant_info: dict) -> None:
    with open(path, "w") as f:
        json.dump({"scenario": scenario.describe(), "plant": plant_info, "controllers": results}, f, indent=2)
        f.write("\n")


def plot(path: str, traces: dict, scenario: Scenario, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"composite": "tab:blue", "backstepping": "tab:orange", "cascade": "tab:green", "indi": "tab:red"}
    fig, ax = plt.subplots(4, 3, figsize=(15, 13), sharex=True)
    first = next(iter(traces.values()))
    for kind, tr in traces.items():
        if not tr.t:
            continue
        t = tr.arrays("t")
        # yaw unwrapped for display: a turn crosses +-180 deg
        truth = np.degrees(np.unwrap(tr.arrays("truth"), axis=0))
        ref = np.degrees(np.unwrap(tr.arrays("reference"), axis=0))
        cmd = np.degrees(tr.arrays("command"))
        err = np.degrees(wrap(tr.arrays("truth") - tr.arrays("reference")))
        for i, axis in enumerate(AXES):
            ax[0, i].plot(t, truth[:, i], color=colours[kind], label=kind)
            ax[1, i].plot(t, err[:, i], color=colours[kind], label=kind)
            ax[3, i].plot(t, cmd[:, i], color=colours[kind], lw=0.8, label=kind)
        if tr is first or kind == "composite":
            for i in range(3):
                ax[0, i].plot(t, ref[:, i], "k--", lw=1, label="reference")
    est_kind = "composite" if "composite" in traces else next(iter(traces))
    tr = traces[est_kind]
    if tr.t:
        t = tr.arrays("t")
        truth = tr.arrays("truth")
        est_err = np.degrees(wrap(tr.arrays("estimate") - truth))
        meas_err = np.degrees(wrap(tr.arrays("measured") - truth))
        fault, fest = np.degrees(tr.arrays("fault")), np.degrees(tr.arrays("fault_estimate"))
        for i in range(3):
            a = ax[2, i]
            a.plot(t, est_err[:, i], color="tab:blue", label=f"{est_kind} estimate - truth")
            a.plot(t, meas_err[:, i], color="0.6", lw=0.8, label="measurement - truth")
            a.plot(t, fault[:, i], "r--", lw=1, label="true sensor fault")
            a.plot(t, fest[:, i], color="tab:purple", lw=1, label=f"{est_kind} fault estimate")
    for i, axis in enumerate(AXES):
        ax[0, i].set_title(f"{axis} (deg)")
        ax[1, i].set_title(f"{axis} tracking error, truth - reference (deg)")
        ax[2, i].set_title(f"{axis} attitude errors and sensor fault (deg)")
        lo, hi = np.degrees(first.limits[i])
        ax[3, i].axhline(lo, color="r", lw=0.8, ls=":", label="limits")
        ax[3, i].axhline(hi, color="r", lw=0.8, ls=":")
        ax[3, i].set_title(f"{SURFACES[i]} command (deg from trim)")
        ax[3, i].set_xlabel("t (s)")
        for r in range(4):
            ax[r, i].grid(alpha=0.3)
    for r in range(4):
        ax[r, 0].legend(fontsize=7, loc="best")
    if scenario.clip:
        for i in range(2):
            for s in (-1, 1):
                ax[0, i].axhline(s * scenario.clip_deg[i], color="0.5", lw=0.6, ls=":")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
