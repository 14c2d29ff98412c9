"""The surface mapping, found by probing a model: each surface's deflection
per normalised command around trim, and the sign that puts it in the
server's convention."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# The server's surface convention (its presets, Beard & McLain's): positive
# aileron rolls right, positive elevator pitches the nose down, positive
# rudder yaws the nose left; the sign of G's diagonal (p/aileron, q/elevator,
# r/rudder). The cascade's default `control_signs` are the same.
CONVENTION = np.array([1.0, -1.0, -1.0])


@dataclass
class SurfaceAxis:
    """One surface: the deflection (model rad, relative to trim) the model
    produced for each probed normalised command, and the sign that turns a
    deflection into the controller's convention (`CONVENTION`)."""

    name: str
    norms: np.ndarray
    deflections: np.ndarray
    sign: float = 1.0

    def controller_table(self) -> tuple[np.ndarray, np.ndarray]:
        u = self.sign * self.deflections
        order = np.argsort(u)
        return u[order], self.norms[order]

    @property
    def limits(self) -> tuple[float, float]:
        u, _ = self.controller_table()
        return float(u[0]), float(u[-1])

    def to_norm(self, u: float) -> float:
        table_u, table_n = self.controller_table()
        return float(np.interp(u, table_u, table_n))


@dataclass
class SurfaceMap:
    axes: list

    @property
    def limits(self) -> list:
        return [a.limits for a in self.axes]

    def to_norm(self, command: np.ndarray) -> np.ndarray:
        return np.array([a.to_norm(float(u)) for a, u in zip(self.axes, command)])

    def describe(self) -> dict:
        return {
            a.name: {
                "sign": a.sign,
                "limits_rad": list(a.limits),
                "probe": [[float(n), float(d)] for n, d in zip(a.norms, a.deflections)],
            }
            for a in self.axes
        }


def probed_axis(name: str, norms: np.ndarray, deflections: np.ndarray, trim_norm: float = 0.0) -> SurfaceAxis:
    """The strictly monotonic part of a probed deflection(norm) table around
    the trim point (the probed command `trim_norm`), deflections relative to
    it: where the deflection stops moving (a clip downstream of the trim sum,
    an actuator limit) the surface is at its limit."""
    norms, d = np.asarray(norms, dtype=float), np.asarray(deflections, dtype=float)
    i0 = int(np.argmin(np.abs(norms - trim_norm)))
    sign = np.sign(d[-1] - d[0])
    if sign == 0:
        raise RuntimeError(f"{name}: the surface does not move with its command (probe {np.round(d, 4).tolist()} rad)")
    eps = 1e-5
    hi = i0
    while hi + 1 < len(d) and sign * (d[hi + 1] - d[hi]) > eps:
        hi += 1
    lo = i0
    while lo > 0 and sign * (d[lo] - d[lo - 1]) > eps:
        lo -= 1
    if hi == lo:
        raise RuntimeError(f"{name}: no travel around trim (probe {np.round(d, 4).tolist()} rad)")
    return SurfaceAxis(name, norms[lo:hi + 1].copy(), d[lo:hi + 1] - d[i0])


def assign_signs(surfaces: SurfaceMap, g_model: np.ndarray) -> np.ndarray:
    """Chooses each surface's sign so that the controller's effectiveness
    has the diagonal signs of `CONVENTION`; returns G in that convention."""
    g = np.array(g_model, dtype=float)
    for j, axis in enumerate(surfaces.axes):
        if g[j, j] == 0.0 or not np.isfinite(g[j, j]):
            raise RuntimeError(f"{axis.name}: no moment about its own axis was identified (G[{j},{j}] = {g[j, j]})")
        axis.sign = float(CONVENTION[j] * np.sign(g[j, j]))
        g[:, j] *= axis.sign
    return g
