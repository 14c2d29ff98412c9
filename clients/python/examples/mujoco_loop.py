#!/usr/bin/env python3
"""Closes skyhold's attitude loop around a small fixed-wing UAV simulated as a
MuJoCo rigid body, in lockstep through one StepStream.

    python clients/python/examples/mujoco_loop.py --compare --plot out.png
    python clients/python/examples/mujoco_loop.py --turbulence 4 --seed 3 --roll-step 20 \
        --pitch-step 5 --fault --clip --compare --json out.json

The airframe is the Aerosonde of Beard & McLain (airframes/aerosonde.toml for
inertia, geometry and moment coefficients; the force coefficients below).
The world is NED (gravity "0 0 9.80665"), the body forward-right-down; MuJoCo
integrates the free rigid body at 1 kHz while this file computes the
aerodynamic forces and moments each step and applies them through
`xfrc_applied`. The surfaces are first-order servos driven by normalised
commands in [-1, 1] (the trim command among them), probed and identified as
the JSBSim loop does.
See docs/closed_loops.md.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tomllib
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import closed_loop as cl  # noqa: E402

import mujoco  # noqa: E402

DEFAULT_AIRFRAME = Path(__file__).resolve().parents[3] / "airframes" / "aerosonde.toml"

# Force coefficients of the same airframe (mavsim_python, 2nd edition); the
# polar replaces the linear drag model with the induced drag of the lift.
FORCES = {
    "C_L_0": 0.23, "C_L_alpha": 5.61, "C_L_q": 7.95, "C_L_delta_e": 0.13,
    "C_D_p": 0.043, "C_D_q": 0.0, "C_D_delta_e": 0.0135, "e": 0.9,
    "C_Y_0": 0.0, "C_Y_beta": -0.98, "C_Y_p": 0.0, "C_Y_r": 0.0, "C_Y_delta_a": 0.075, "C_Y_delta_r": 0.19,
    "M": 50.0, "alpha0": 0.47,  # blending of the linear lift into a flat plate past stall
}
# Servos: deflection = limit * clip(command, -1, 1), first-order lag 20 ms.
SERVO_LIMIT = np.radians([25.0, 25.0, 25.0])
SERVO_TAU = 0.02
# MIL-HDBK-1797 turbulence intensity sigma (m/s) at medium/high altitude
# (the 3750 ft row) per severity index 1..7; scale lengths 1750 ft.
SIGMA_BY_SEVERITY = np.array([0.0, 1.5, 3.3, 7.4, 10.6, 16.0, 23.0, 28.4]) * 0.3048
SCALE_LENGTH = 1750.0 * 0.3048

MJCF = """
<mujoco model="aerosonde">
  <option timestep="{dt}" gravity="0 0 9.80665" density="0" viscosity="0" integrator="RK4"/>
  <worldbody>
    <body name="airframe" pos="0 0 -1000">
      <freejoint name="free"/>
      <inertial pos="0 0 0" mass="{mass}" fullinertia="{jx} {jy} {jz} 0 {ixz} 0"/>
      <geom type="box" size="0.6 0.08 0.06" contype="0" conaffinity="0" mass="0"/>
      <geom type="box" size="0.1 {half_span} 0.01" contype="0" conaffinity="0" mass="0"/>
    </body>
  </worldbody>
</mujoco>
"""


def euler_from_quat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    theta = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.array([phi, theta, psi])


def quat_from_euler(phi: float, theta: float, psi: float) -> np.ndarray:
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


class Aero:
    """The coefficient model: body forces (N) and moments (N m) from the air
    velocity in body axes, body rates and surface deflections (rad; Beard's
    signs: positive aileron rolls right, positive elevator pitches down,
    positive rudder yaws left)."""

    def __init__(self, airframe: dict):
        self.geo = airframe["geometry"]
        self.rho = airframe["atmosphere"]["rho"]
        self.m = airframe["moments"]
        self.f = FORCES
        self.aspect = self.geo["b"] ** 2 / self.geo["s"]

    def __call__(self, v_air: np.ndarray, omega: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u, v, w = v_air
        p, q, r = omega
        da, de, dr = delta
        va = max(math.sqrt(u * u + v * v + w * w), 1e-3)
        alpha = math.atan2(w, u)
        beta = math.asin(max(-1.0, min(1.0, v / va)))
        g, f, m = self.geo, self.f, self.m
        qs = 0.5 * self.rho * va * va * g["s"]
        b2v, c2v = g["b"] / (2 * va), g["c"] / (2 * va)
        sig = (1 + math.exp(-f["M"] * (alpha - f["alpha0"])) + math.exp(f["M"] * (alpha + f["alpha0"]))) / (
            (1 + math.exp(-f["M"] * (alpha - f["alpha0"]))) * (1 + math.exp(f["M"] * (alpha + f["alpha0"]))))
        cl_lin = f["C_L_0"] + f["C_L_alpha"] * alpha
        c_lift = (1 - sig) * cl_lin + sig * 2 * math.copysign(1.0, alpha) * math.sin(alpha) ** 2 * math.cos(alpha)
        c_drag = f["C_D_p"] + cl_lin**2 / (math.pi * f["e"] * self.aspect)
        ca, sa = math.cos(alpha), math.sin(alpha)
        lift = qs * (c_lift + f["C_L_q"] * c2v * q + f["C_L_delta_e"] * de)
        drag = qs * (c_drag + f["C_D_q"] * c2v * q + f["C_D_delta_e"] * abs(de))
        side = qs * (f["C_Y_0"] + f["C_Y_beta"] * beta + f["C_Y_p"] * b2v * p + f["C_Y_r"] * b2v * r
                     + f["C_Y_delta_a"] * da + f["C_Y_delta_r"] * dr)
        force = np.array([-drag * ca + lift * sa, side, -drag * sa - lift * ca])
        roll = qs * g["b"] * (m["C_l_0"] + m["C_l_beta"] * beta + m["C_l_p"] * b2v * p + m["C_l_r"] * b2v * r
                              + m["C_l_delta_a"] * da + m["C_l_delta_r"] * dr)
        pitch = qs * g["c"] * (m["C_m_0"] + m["C_m_alpha"] * alpha + m["C_m_q"] * c2v * q + m["C_m_delta_e"] * de)
        yaw = qs * g["b"] * (m["C_n_0"] + m["C_n_beta"] * beta + m["C_n_p"] * b2v * p + m["C_n_r"] * b2v * r
                             + m["C_n_delta_a"] * da + m["C_n_delta_r"] * dr)
        return force, np.array([roll, pitch, yaw])


class Dryden:
    """MIL-F-8785C Dryden linear turbulence in body axes, driven by white
    noise and scaled so each component has variance sigma^2:
    H_u = 1/(1 + tau s), H_v = H_w = (1 + sqrt(3) tau s)/(1 + tau s)^2,
    tau = L / V. The rotational components are left out."""

    def __init__(self, severity: float, airspeed: float, dt: float, seed: int):
        idx = np.clip(severity, 0, 7)
        self.sigma = float(np.interp(idx, np.arange(8), SIGMA_BY_SEVERITY))
        self.tau = SCALE_LENGTH / airspeed
        self.dt = dt
        self.rng = np.random.default_rng(seed)
        self.u = 0.0
        self.x = np.zeros((2, 2))  # two second-order filters (v, w), two states each

    def step(self) -> np.ndarray:
        if self.sigma == 0.0:
            return np.zeros(3)
        tau, dt, s = self.tau, self.dt, self.sigma
        # white noise of intensity q discretised as N(0, q / dt)
        n = self.rng.standard_normal(3) / math.sqrt(dt)
        self.u += dt / tau * (-self.u + math.sqrt(2 * tau) * s * n[0])
        out = [self.u]
        for k in range(2):
            x1, x2 = self.x[k]
            x1 += dt / tau * (-x1 + math.sqrt(tau) * s * n[k + 1])
            x2 += dt / tau * (-x2 + x1)
            self.x[k] = (x1, x2)
            out.append(x2 + math.sqrt(3.0) * (x1 - x2))
        return np.array(out)


class MuJoCoUAV:
    def __init__(self, airframe_path: Path, *, airspeed: float | None = None, sim_hz: float = 1000.0,
                 rate_hz: float = 100.0, scenario: cl.Scenario | None = None, calibrate: bool = True):
        with open(airframe_path, "rb") as f:
            self.airframe = tomllib.load(f)
        # The same file is the controllers' model of the vehicle (the probed
        # surfaces and identified G then override what it says).
        self.airframe_model = self.airframe
        self.airframe_path = airframe_path
        self.aero = Aero(self.airframe)
        self.sim_dt = 1.0 / sim_hz
        self.substeps = int(round(sim_hz / rate_hz))
        if abs(self.substeps * rate_hz - sim_hz) > 1e-6:
            raise SystemExit(f"the simulator rate {sim_hz} Hz must be a multiple of the controller rate {rate_hz} Hz")
        self.scenario = scenario
        self.airspeed = airspeed or self.airframe["trim"]["airspeed"]
        inertia, geo = self.airframe["inertia"], self.airframe["geometry"]
        self.mass = inertia["mass"]
        xml = MJCF.format(dt=self.sim_dt, mass=inertia["mass"], jx=inertia["jx"], jy=inertia["jy"], jz=inertia["jz"],
                          ixz=-inertia["jxz"], half_span=geo["b"] / 2)
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.trim_alpha, self.trim_elevator, self.thrust = self._trim()
        self.trim_thrust = self.thrust
        self.trim_norm = np.array([0.0, self.trim_elevator / SERVO_LIMIT[1], 0.0])
        self.trim_attitude = np.array([0.0, self.trim_alpha, 0.0])
        self.trim_airspeed = self.airspeed
        self.reset()
        if calibrate:
            self.surfaces = self._probe()
            self.effectiveness = cl.assign_signs(self.surfaces, self._identify())
        self.autothrottle = None
        if scenario is not None and scenario.autothrottle:
            # acceleration of 0.5 m/s^2 per m/s of airspeed error, thrust in [0, 4 T_trim]
            self.autothrottle = cl.Autothrottle(self.thrust, self.airspeed, 0.5 * self.mass, 0.1 * self.mass,
                                                0.0, 4.0 * self.thrust)
        self.turbulence = None
        if scenario is not None and scenario.turbulence > 0:
            self.turbulence = Dryden(scenario.turbulence, self.airspeed, self.sim_dt, scenario.seed)
        self.time = 0.0

    # -- trim, probe, identification --------------------------------------

    def _trim(self) -> tuple[float, float, float]:
        """Level wings-level flight at the trim airspeed: alpha, elevator and
        thrust with zero body-x force, body-z force and pitching moment."""
        v, g = self.airspeed, 9.80665

        def residual(x):
            alpha, de, thrust = x
            force, moment = self.aero(np.array([v * math.cos(alpha), 0.0, v * math.sin(alpha)]), np.zeros(3),
                                      np.array([0.0, de, 0.0]))
            return np.array([force[0] + thrust - self.mass * g * math.sin(alpha),
                             force[2] + self.mass * g * math.cos(alpha), moment[1]])

        x = np.array([0.05, -0.1, 10.0])
        for _ in range(50):
            r = residual(x)
            if np.max(np.abs(r)) < 1e-9:
                break
            h = 1e-6
            jac = np.column_stack([(residual(x + h * np.eye(3)[i]) - r) / h for i in range(3)])
            x = x - np.linalg.solve(jac, r)
        return float(x[0]), float(x[1]), float(x[2])

    def reset(self) -> None:
        d = self.data
        mujoco.mj_resetData(self.model, d)
        a = self.trim_alpha
        d.qpos[3:7] = quat_from_euler(0.0, a, 0.0)
        # free joint: linear velocity in world axes, angular velocity in body axes
        d.qvel[0:3] = self._body_to_world() @ np.array([self.airspeed * math.cos(a), 0.0, self.airspeed * math.sin(a)])
        d.qvel[3:6] = 0.0
        mujoco.mj_forward(self.model, d)
        self.delta = self.trim_norm * SERVO_LIMIT
        self.norm_cmd = self.trim_norm.copy()
        self.time = 0.0

    def _body_to_world(self) -> np.ndarray:
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, self.data.qpos[3:7])
        return mat.reshape(3, 3)

    def _probe(self) -> cl.SurfaceMap:
        """Servo deflection per normalised servo command over [-1, 1] (the
        trim command included), relative to the trimmed deflection."""
        axes = []
        for j, name in enumerate(cl.SURFACES):
            norms = np.unique(np.append(np.linspace(-1.0, 1.0, 9), self.trim_norm[j]))
            values = [self._servo_target(np.full(3, n))[j] for n in norms]
            axes.append(cl.probed_axis(name, norms, np.array(values) - self.trim_norm[j] * SERVO_LIMIT[j],
                                       trim_norm=self.trim_norm[j]))
        return cl.SurfaceMap(axes)

    def _identify(self) -> np.ndarray:
        """G at trim: central differences of the body angular acceleration
        (MuJoCo's qacc) per rad of deflection of each surface."""
        g = np.zeros((3, 3))
        for j in range(3):
            acc = []
            for sign in (1.0, -1.0):
                self.reset()
                self.delta = self.trim_norm * SERVO_LIMIT
                self.delta[j] += sign * 0.02
                self._apply_forces(np.zeros(3))
                mujoco.mj_forward(self.model, self.data)
                acc.append(self.data.qacc[3:6].copy())
            g[:, j] = (acc[0] - acc[1]) / 0.04
        self.reset()
        return g

    # -- dynamics ---------------------------------------------------------

    def _servo_target(self, norm: np.ndarray) -> np.ndarray:
        return SERVO_LIMIT * np.clip(norm, -1.0, 1.0)

    def _gust(self, t: float) -> np.ndarray:
        sc = self.scenario
        if sc is None or sc.gust is None or not (sc.gust_start <= t <= sc.gust_start + sc.gust_length):
            return np.zeros(3)
        ramp = 1.0  # 1 s rise, steady, 1 s fall (as JSBSim's cosine gust)
        tau = t - sc.gust_start
        if tau < 1.0:
            ramp = 0.5 * (1 - math.cos(math.pi * tau))
        elif tau > sc.gust_length - 1.0:
            ramp = 0.5 * (1 - math.cos(math.pi * (sc.gust_length - tau)))
        return sc.gust * ramp * np.array([0.0, 1.0, 1.0]) / math.sqrt(2.0)

    def _apply_forces(self, wind_body: np.ndarray) -> None:
        self.wind_body = wind_body  # the air's motion the truth's sideslip is relative to
        d = self.data
        rot = self._body_to_world()
        v_body = rot.T @ d.qvel[0:3] - wind_body
        force, moment = self.aero(v_body, d.qvel[3:6], self.delta)
        force = force + np.array([self.thrust, 0.0, 0.0])
        d.xfrc_applied[1, 0:3] = rot @ force
        d.xfrc_applied[1, 3:6] = rot @ moment

    def truth(self) -> cl.Truth:
        d = self.data
        v_body = self._body_to_world().T @ d.qvel[0:3]
        speed = float(np.linalg.norm(v_body))
        # The aerodynamic sideslip, as JSBSim's aero/beta-rad: the body's
        # velocity relative to the air (the gust and turbulence included).
        air = v_body - getattr(self, "wind_body", np.zeros(3))
        air_speed = float(np.linalg.norm(air))
        sideslip = float(np.arcsin(np.clip(air[1] / air_speed, -1.0, 1.0))) if air_speed > 0 else 0.0
        return cl.Truth(euler_from_quat(d.qpos[3:7]), d.qvel[3:6].copy(), speed, sideslip)

    def advance(self, command: np.ndarray, dt: float, t: float) -> None:
        target = self._servo_target(self.surfaces.to_norm(command))
        if self.autothrottle is not None:
            self.thrust = self.autothrottle(self.truth().airspeed, dt)
        k = self.sim_dt / SERVO_TAU
        for _ in range(self.substeps):
            self.delta = self.delta + k * (target - self.delta)
            wind = self._gust(self.time) + (self.turbulence.step() if self.turbulence else 0.0)
            self._apply_forces(wind)
            mujoco.mj_step(self.model, self.data)
            self.time += self.sim_dt

    def describe(self) -> dict:
        return {
            "simulator": f"MuJoCo {mujoco.__version__}",
            "airframe": str(self.airframe_path),
            "trim": "newton on the coefficient model (alpha, elevator, thrust)",
            "trim_airspeed_mps": self.airspeed,
            "trim_alpha_deg": round(math.degrees(self.trim_alpha), 3),
            "trim_elevator_deg": round(math.degrees(self.trim_elevator), 3),
            "trim_thrust_n": round(self.trim_thrust, 3),
            "simulator_dt_s": self.sim_dt,
            "surfaces": self.surfaces.describe(),
            "effectiveness_rad_s2_per_rad": np.round(self.effectiveness, 3).tolist(),
        }


class Template:
    def __init__(self, args: argparse.Namespace, scenario: cl.Scenario):
        self.args, self.scenario = args, scenario
        self.reference = MuJoCoUAV(Path(args.airframe), airspeed=args.airspeed, sim_hz=args.sim_rate, rate_hz=args.rate)
        # The sensor noise the composite is told (None: the server's default).
        self.noise: tuple[float, float] | None = None
        if scenario.turbulence > 0:
            self.noise = cl.measure_noise(self, scenario.dt)

    def __call__(self) -> MuJoCoUAV:
        a = self.args
        plant = MuJoCoUAV(Path(a.airframe), airspeed=a.airspeed, sim_hz=a.sim_rate, rate_hz=a.rate,
                          scenario=self.scenario, calibrate=False)
        plant.surfaces, plant.effectiveness = self.reference.surfaces, self.reference.effectiveness
        plant.noise = self.noise
        return plant


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--airframe", default=str(DEFAULT_AIRFRAME), help="airframe TOML (default airframes/aerosonde.toml)")
    p.add_argument("--airspeed", type=float, default=None, metavar="MPS", help="trim airspeed, m/s (default the TOML's)")
    p.add_argument("--sim-rate", type=float, default=1000.0, metavar="HZ", help="MuJoCo step rate (default 1000)")
    cl.add_scenario_arguments(p)
    return p


def main(argv: list[str] | None = None) -> dict:
    args = parser().parse_args(argv)
    scenario = cl.scenario_from_args(args)
    template = Template(args, scenario)
    title = (f"MuJoCo Aerosonde: turbulence {args.turbulence}, seed {args.seed}"
             f"{', gust' if args.gust else ''}{', fault' if args.fault is not None else ''}"
             f"{', clip' if args.clip else ''}{', no gyro' if not args.gyro else ''}")
    return cl.run(args, template, title)


if __name__ == "__main__":
    main()
