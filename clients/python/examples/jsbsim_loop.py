#!/usr/bin/env python3
"""Closes skyhold's attitude loop around a JSBSim aircraft (PyPI `jsbsim`, its
shipped models), in lockstep through one StepStream.

    python clients/python/examples/jsbsim_loop.py --aircraft c172x --compare --plot out.png
    python clients/python/examples/jsbsim_loop.py --aircraft minisgs --turbulence 4 --seed 3 \
        --roll-step 20 --pitch-step 5 --fault --clip --compare --json out.json

Per run: load and trim the model (JSBSim's trim, or the Newton fallback below
where it fails, e.g. on a glider), probe each surface's deflection per
normalised command, identify the control effectiveness at trim, then fly.
Everything model-specific is measured, so any shipped fixed-wing model with
the standard `fcs/*-cmd-norm` and `fcs/*-pos-rad` properties flies by name.
See docs/closed_loops.md.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import closed_loop as cl  # noqa: E402

os.environ.setdefault("JSBSIM_DEBUG", "0")  # no banner per FGFDMExec instance
import jsbsim  # noqa: E402

FT = 0.3048
KT = 0.514444
PROBE_NORMS = np.linspace(-1.0, 1.0, 9)
COMMANDS = ("fcs/aileron-cmd-norm", "fcs/elevator-cmd-norm", "fcs/rudder-cmd-norm")
# Where a model may report each surface's deflection, and the factor to rad;
# the first that moves with the command is used. (A differential aileron is
# read as (left - right) / 2 where the right one moves too.)
POSITIONS = (
    (("fcs/left-aileron-pos-rad", 1.0), ("fcs/aileron-pos-rad", 1.0), ("fcs/left-aileron-pos-deg", math.pi / 180),
     ("fcs/aileron-pos-deg", math.pi / 180), ("fcs/left-aileron-pos-norm", 1.0), ("fcs/aileron-pos-norm", 1.0)),
    (("fcs/elevator-pos-rad", 1.0), ("fcs/elevator-pos-deg", math.pi / 180), ("fcs/elevator-pos-norm", 1.0)),
    (("fcs/rudder-pos-rad", 1.0), ("fcs/rudder-pos-deg", math.pi / 180), ("fcs/rudder-pos-norm", 1.0)),
)
# Properties a model reads from FlightGear that JSBSim alone does not define
# are created (at 0), at most this many per model.
MAX_CREATED_PROPERTIES = 20
# Without --airspeed, the speeds tried in turn (times the default): a model
# may trim at one and not another.
DEFAULT_SPEED_FACTORS = (1.0, 1.25, 1.5, 0.8)
NEWTON = "newton fallback"


@contextlib.contextmanager
def quiet_stdout():
    """Silences what C++ code writes to file descriptor 1."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


class JSBSimAircraft:
    """A trimmed JSBSim model and everything the loop needs to know about it."""

    def __init__(self, name: str, *, airspeed_kts: float | None = None, altitude_ft: float = 4000.0,
                 heading_deg: float = 0.0, substeps: int = 2, rate_hz: float = 100.0, scenario: cl.Scenario | None = None,
                 calibrate: bool = True, min_airspeed_kts: float = 0.0, known_trim: str | None = None):
        self.name = name
        self.altitude_ft = altitude_ft
        self.heading_deg = heading_deg
        self.substeps = substeps
        self.sim_dt = 1.0 / (rate_hz * substeps)
        self.scenario = scenario
        self.aileron_differential = False
        self.positions = [p[0] for p in POSITIONS]
        self.created: list[str] = []
        if airspeed_kts:
            speeds = [airspeed_kts]
        else:
            default = max(self._default_airspeed_kts(self._load()), min_airspeed_kts)
            speeds = [f * default for f in DEFAULT_SPEED_FACTORS]
        for k, speed in enumerate(speeds):
            self.airspeed_kts = speed
            try:
                self.fdm, self.trim_method = self._trimmed(known_trim)
                break
            except SystemExit:
                if k + 1 == len(speeds):
                    raise
        self.trim_attitude = self._attitude()
        self.trim_airspeed = self.fdm["velocities/vt-fps"] * FT
        if calibrate:
            self.surfaces = self._probe()
            g_model = self._identify()
            self.effectiveness = cl.assign_signs(self.surfaces, g_model)
        self.autothrottle = None
        if scenario is not None:
            self._disturbances(scenario)
            if scenario.autothrottle and self.fdm.get_propulsion().get_num_engines() > 0:
                # 5% throttle per m/s of airspeed error (a glider has none)
                self.autothrottle = cl.Autothrottle(self.fdm["fcs/throttle-cmd-norm"], self.trim_airspeed,
                                                    0.05, 0.01, 0.0, 1.0)
        self.gust_started = False

    # -- set-up -----------------------------------------------------------

    def _load(self) -> jsbsim.FGFDMExec:
        fdm = jsbsim.FGFDMExec(None)
        fdm.set_debug_level(0)
        if not fdm.load_model(self.name):
            raise SystemExit(f"JSBSim could not load aircraft {self.name!r}")
        # A model's own <output> (c172x has one) would write a CSV file into
        # the working folder even when disabled: point it at the null device.
        fdm.disable_output()
        i = 0
        while fdm.get_output_filename(i):
            fdm.set_output_filename(i, os.devnull)
            i += 1
        fdm.set_dt(self.sim_dt)
        self._define_missing(fdm)
        return fdm

    def _define_missing(self, fdm: jsbsim.FGFDMExec) -> None:
        """Creates (at 0) the FlightGear properties the model reads but JSBSim
        alone does not define, which would otherwise stop the run."""
        for name in self.created:
            fdm.get_property_manager().get_node(name, True)
        for _ in range(MAX_CREATED_PROPERTIES):
            try:
                with quiet_stdout():
                    fdm.run_ic()
                return
            except Exception as exc:  # JSBSim raises a plain error naming the property
                missing = re.search(r"The property (\S+) does not exist", str(exc))
                if missing is None:
                    raise
                self.created.append(missing.group(1))
                fdm.get_property_manager().get_node(missing.group(1), True)

    @staticmethod
    def _default_airspeed_kts(fdm: jsbsim.FGFDMExec) -> float:
        """Level flight at a lift coefficient of 0.4 (a moderate cruise for
        most of the shipped models), from the model's weight and wing area."""
        weight = fdm["inertia/weight-lbs"]
        area = fdm["metrics/Sw-sqft"]
        rho = 0.0023769 * (1.0 - 6.8756e-6 * 4000.0) ** 4.2559  # slug/ft^3 near 4000 ft
        v_fps = math.sqrt(2.0 * weight / (rho * area * 0.4))
        return v_fps * FT / KT

    def _has(self, fdm: jsbsim.FGFDMExec, prop: str) -> bool:
        return fdm.get_property_manager().hasNode(prop)

    def _initial(self, fdm: jsbsim.FGFDMExec, alpha_deg: float = 0.0, gamma_deg: float = 0.0) -> None:
        fdm["ic/h-sl-ft"] = self.altitude_ft
        fdm["ic/vc-kts"] = self.airspeed_kts
        fdm["ic/alpha-deg"] = alpha_deg
        fdm["ic/gamma-deg"] = gamma_deg
        fdm["ic/beta-deg"] = 0.0
        fdm["ic/phi-deg"] = 0.0
        fdm["ic/psi-true-deg"] = self.heading_deg
        for axis in "pqr":
            fdm[f"ic/{axis}-rad_sec"] = 0.0
        fdm.run_ic()

    def _trimmed(self, known: str | None = None) -> tuple[jsbsim.FGFDMExec, str]:
        """A newly loaded instance, trimmed: JSBSim's full trim with the
        engines running; where it fails (a glider has no throttle to trim
        udot), the Newton fallback on another new instance (a failed trim
        leaves the engines and controls wherever it gave up, so every
        instance trimmed by the fallback starts from the same state).
        `known`: the method that trimmed this model at this speed before
        (trim is deterministic, and a failing JSBSim trim can take seconds)."""
        fdm = self._load()
        if self._prepare(fdm) and not (known or "").startswith(NEWTON):
            try:
                with quiet_stdout():  # JSBSim explains a failed trim on stdout; the fallback follows
                    fdm["simulation/do_simple_trim"] = 1
                return fdm, "jsbsim full trim"
            except jsbsim.TrimFailureError:
                fdm = self._load()
                self._prepare(fdm)
        self._newton_trim(fdm)
        return fdm, f"{NEWTON} (alpha, flight-path angle, pitch trim)"

    def _prepare(self, fdm: jsbsim.FGFDMExec) -> bool:
        """The initial condition with the engines running; whether it has engines."""
        self._initial(fdm)
        if fdm.get_propulsion().get_num_engines() == 0:
            return False
        fdm["propulsion/set-running"] = -1
        self._set_throttle(fdm, 0.7)
        if self._has(fdm, "fcs/mixture-cmd-norm"):
            fdm["fcs/mixture-cmd-norm"] = 1.0
        return True

    @staticmethod
    def _set_throttle(fdm: jsbsim.FGFDMExec, value: float) -> None:
        for i in range(fdm.get_propulsion().get_num_engines()):
            fdm[f"fcs/throttle-cmd-norm[{i}]"] = value

    def _newton_trim(self, fdm: jsbsim.FGFDMExec) -> None:
        """Wings-level steady flight at the requested airspeed: solves for
        angle of attack, flight-path angle and pitch-trim command so that
        udot = wdot = qdot = 0 (a powered model keeps its throttle, a glider
        finds its glide angle). Jacobian by finite differences on run_ic()."""

        def residual(x: np.ndarray) -> np.ndarray:
            fdm["fcs/pitch-trim-cmd-norm"] = float(x[2])
            self._initial(fdm, alpha_deg=float(x[0]), gamma_deg=float(x[1]))
            return np.array([fdm["accelerations/udot-ft_sec2"], fdm["accelerations/wdot-ft_sec2"],
                             10.0 * fdm["accelerations/qdot-rad_sec2"]])

        x = np.array([2.0, -3.0, 0.0])
        h = np.array([0.01, 0.01, 0.001])
        for _ in range(50):
            r = residual(x)
            if np.max(np.abs(r)) < 1e-6:
                break
            jac = np.column_stack([(residual(x + h[i] * np.eye(3)[i]) - r) / h[i] for i in range(3)])
            dx = np.linalg.lstsq(jac, -r, rcond=None)[0]
            x = x + np.clip(dx, [-2.0, -2.0, -0.2], [2.0, 2.0, 0.2])
            x[2] = np.clip(x[2], -1.0, 1.0)
        r = residual(x)
        if np.max(np.abs(r)) > 1e-3:
            raise SystemExit(f"{self.name}: neither JSBSim's trim nor the fallback trimmed at "
                             f"{self.airspeed_kts:.1f} kt (residual udot, wdot, 10 qdot = {r}); try --airspeed")

    def _fresh(self) -> jsbsim.FGFDMExec:
        """Another instance in the same trimmed state."""
        return self._trimmed(self.trim_method)[0]

    def _read(self, fdm: jsbsim.FGFDMExec, position: tuple[str, float]) -> float:
        name, scale = position
        return fdm[name] * scale if self._has(fdm, name) else 0.0

    def _deflections(self, fdm: jsbsim.FGFDMExec) -> np.ndarray:
        """Aileron (the differential (left - right) / 2 where both sides
        move), elevator, rudder, model rad (or the model's normalised
        position where it reports no angle)."""
        aileron = self._read(fdm, self.positions[0])
        if self.aileron_differential:
            right = (self.positions[0][0].replace("left-", "right-"), self.positions[0][1])
            aileron = 0.5 * (aileron - self._read(fdm, right))
        return np.array([aileron, self._read(fdm, self.positions[1]), self._read(fdm, self.positions[2])])

    def _find_positions(self) -> None:
        """Per surface, the first position property that moves with its command."""
        for j, (cmd, candidates) in enumerate(zip(COMMANDS, POSITIONS)):
            moved = []
            for n in (-1.0, 1.0):
                fdm = self._fresh()
                fdm[cmd] = n
                self._settle(fdm)
                moved.append([self._read(fdm, c) for c in candidates])
            for k, c in enumerate(candidates):
                if abs(moved[1][k] - moved[0][k]) > 1e-6:
                    self.positions[j] = c
                    break

    def _settle(self, fdm: jsbsim.FGFDMExec, seconds: float = 0.2) -> None:
        for _ in range(max(1, int(round(seconds / self.sim_dt)))):
            fdm.run()

    def _probe(self) -> cl.SurfaceMap:
        """Commands each surface over [-1, 1] from trim and reads its
        deflection, relative to the trimmed deflection."""
        self._find_positions()
        fdm = self._fresh()
        right_name = (self.positions[0][0].replace("left-", "right-"), self.positions[0][1])
        right = []
        for n in (-1.0, 1.0):
            fdm[COMMANDS[0]] = n
            self._settle(fdm)
            right.append(self._read(fdm, right_name))
        self.aileron_differential = "left-" in self.positions[0][0] and abs(right[1] - right[0]) > 1e-6
        axes = []
        for j, (cmd, name) in enumerate(zip(COMMANDS, cl.SURFACES)):
            # a sweep up and a sweep down, averaged: actuator hysteresis cancels
            fdm = self._fresh()
            sweeps = []
            for norms in (PROBE_NORMS, PROBE_NORMS[::-1]):
                values = []
                for n in norms:
                    fdm[cmd] = float(n)
                    self._settle(fdm)  # let actuator dynamics settle
                    values.append(self._deflections(fdm)[j])
                sweeps.append(np.array(values))
            axes.append(cl.probed_axis(name, PROBE_NORMS, 0.5 * (sweeps[0] + sweeps[1][::-1])))
        return cl.SurfaceMap(axes)

    def _identify(self) -> np.ndarray:
        """G (body angular acceleration per rad of model deflection) at trim:
        central differences of JSBSim's pdot/qdot/rdot after a small
        deflection (20% of the smaller travel) held for two simulator steps."""
        g = np.zeros((3, 3))
        for j, axis in enumerate(self.surfaces.axes):
            delta = 0.2 * min(-axis.deflections.min(), axis.deflections.max())
            order = np.argsort(axis.deflections)
            acc, defl = [], []
            for d in (delta, -delta):
                fdm = self._fresh()
                base = self._deflections(fdm)[j]
                fdm[COMMANDS[j]] = float(np.interp(d, axis.deflections[order], axis.norms[order]))
                self._settle(fdm, 2 * self.sim_dt)
                defl.append(self._deflections(fdm)[j] - base)
                acc.append([fdm["accelerations/pdot-rad_sec2"], fdm["accelerations/qdot-rad_sec2"],
                            fdm["accelerations/rdot-rad_sec2"]])
            g[:, j] = (np.array(acc[0]) - np.array(acc[1])) / (defl[0] - defl[1])
        return g

    def _disturbances(self, sc: cl.Scenario) -> None:
        fdm = self.fdm
        fdm["simulation/randomseed"] = sc.seed
        if sc.turbulence > 0:
            fdm["atmosphere/turb-type"] = 3  # MIL-spec Dryden
            fdm["atmosphere/turbulence/milspec/severity"] = sc.turbulence
            # only matters below 1000 ft; light/moderate/severe ~ 15/30/45 kt
            fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = 7.5 * sc.turbulence * KT / FT

    # -- the plant protocol ----------------------------------------------

    def _attitude(self) -> np.ndarray:
        f = self.fdm
        return np.array([f["attitude/phi-rad"], f["attitude/theta-rad"], float(cl.wrap(f["attitude/psi-rad"]))])

    def truth(self) -> cl.Truth:
        f = self.fdm
        return cl.Truth(self._attitude(),
                        np.array([f["velocities/p-rad_sec"], f["velocities/q-rad_sec"], f["velocities/r-rad_sec"]]),
                        f["velocities/vt-fps"] * FT, f["aero/beta-rad"])

    def advance(self, command: np.ndarray, dt: float, t: float) -> None:
        sc = self.scenario
        if sc is not None and sc.gust is not None and not self.gust_started and t >= sc.gust_start:
            self._start_gust(sc)
        for cmd, n in zip(COMMANDS, self.surfaces.to_norm(command)):
            self.fdm[cmd] = n
        if self.autothrottle is not None:
            self._set_throttle(self.fdm, self.autothrottle(self.fdm["velocities/vt-fps"] * FT, dt))
        for _ in range(self.substeps):
            self.fdm.run()

    def _start_gust(self, sc: cl.Scenario) -> None:
        f = self.fdm
        f["atmosphere/cosine-gust/startup-duration-sec"] = 1.0
        f["atmosphere/cosine-gust/steady-duration-sec"] = sc.gust_length - 2.0
        f["atmosphere/cosine-gust/end-duration-sec"] = 1.0
        f["atmosphere/cosine-gust/magnitude-ft_sec"] = sc.gust / FT
        f["atmosphere/cosine-gust/frame"] = 1  # body
        f["atmosphere/cosine-gust/X-velocity-ft_sec"] = 0.0
        f["atmosphere/cosine-gust/Y-velocity-ft_sec"] = 1.0
        f["atmosphere/cosine-gust/Z-velocity-ft_sec"] = 1.0
        f["atmosphere/cosine-gust/start"] = 1
        self.gust_started = True

    def describe(self) -> dict:
        return {
            "simulator": f"JSBSim {jsbsim.__version__}",
            "aircraft": self.name,
            "trim": self.trim_method,
            "trim_airspeed_mps": round(self.trim_airspeed, 3),
            "altitude_ft": self.altitude_ft,
            "trim_attitude_deg": np.round(np.degrees(self.trim_attitude), 3).tolist(),
            "simulator_dt_s": self.sim_dt,
            "surfaces": self.surfaces.describe(),
            "effectiveness_rad_s2_per_rad": np.round(self.effectiveness, 3).tolist(),
        }


class Template:
    """Probes and identifies once, then hands out trimmed copies per run
    (same trim, same map) so every controller flies the same aircraft."""

    def __init__(self, args: argparse.Namespace, scenario: cl.Scenario):
        self.args, self.scenario = args, scenario
        self.reference = JSBSimAircraft(args.aircraft, airspeed_kts=args.airspeed, altitude_ft=args.altitude,
                                        heading_deg=args.heading, rate_hz=args.rate, substeps=args.substeps,
                                        min_airspeed_kts=args.min_airspeed)
        # The sensor noise the composite is told (None: the server's default).
        self.noise: tuple[float, float] | None = None
        if scenario.turbulence > 0:
            self.noise = cl.measure_noise(self, scenario.dt)

    def __call__(self) -> JSBSimAircraft:
        a = self.args
        plant = JSBSimAircraft(a.aircraft, airspeed_kts=self.reference.airspeed_kts, altitude_ft=a.altitude,
                               heading_deg=a.heading, rate_hz=a.rate, substeps=a.substeps, scenario=self.scenario, calibrate=False,
                               known_trim=self.reference.trim_method)
        plant.surfaces = self.reference.surfaces
        plant.effectiveness = self.reference.effectiveness
        plant.aileron_differential = self.reference.aileron_differential
        plant.positions = self.reference.positions
        plant.noise = self.noise
        return plant


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--aircraft", default="c172x", help="a JSBSim aircraft shipped with the wheel (default c172x)")
    p.add_argument("--airspeed", type=float, default=None, metavar="KT",
                   help="trim calibrated airspeed, kt (default: level flight at C_L = 0.4, then 1.25, 1.5 and "
                        "0.8 times that until one trims)")
    p.add_argument("--min-airspeed", type=float, default=0.0, metavar="KT",
                   help="the default airspeed is at least this, kt (default 0)")
    p.add_argument("--altitude", type=float, default=4000.0, metavar="FT", help="trim altitude, ft (default 4000)")
    p.add_argument("--heading", type=float, default=0.0, metavar="DEG", help="initial true heading, deg (default 0)")
    p.add_argument("--substeps", type=int, default=2, help="JSBSim steps per controller step (default 2)")
    cl.add_scenario_arguments(p)
    return p


def main(argv: list[str] | None = None) -> dict:
    args = parser().parse_args(argv)
    scenario = cl.scenario_from_args(args)
    template = Template(args, scenario)
    title = (f"JSBSim {args.aircraft}: turbulence {args.turbulence}, seed {args.seed}"
             f"{', gust' if args.gust else ''}{', fault' if args.fault is not None else ''}"
             f"{', clip' if args.clip else ''}{', no gyro' if not args.gyro else ''}")
    return cl.run(args, template, title)


if __name__ == "__main__":
    main()
