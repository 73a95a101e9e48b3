"""Rollout of every velocity sample over the prediction horizon, vectorised with numpy.

Reading of the paper's motion model (3.1): each sample ``(v, omega)`` is held constant over the
horizon (the window guarantees it is reached within one control period), and the unicycle is
integrated *exactly* (circular arcs, the limit of the paper's Euler step as ``dt -> 0``), which
matches the simulated robot:

    theta(t) = theta0 + omega t
    x(t) = x0 + v t sinc(omega t / 2) cos(theta0 + omega t / 2)   (likewise y with sin)

with ``sinc(u) = sin(u) / u`` (chord length of the arc, ``t`` for ``omega = 0``). The samples
form a grid ``v_i x omega_j``, and everything but the factor ``v`` depends on ``omega`` only, so
the trigonometry is evaluated for the ``omega`` values once and the ``(n, T)`` arrays are one
outer product each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kernels import arcs
from .options import DWAOptions


@dataclass(frozen=True, slots=True)
class Rollouts:
    """The sample grid ``vs x ws`` (``n = vs.size * ws.size`` samples, ``v`` major) rolled out
    to ``T`` points at times ``t`` (``(T,)`` [s], the first one ``sim_step`` ahead) from the
    heading ``theta0`` [rad].

    ``v``, ``w`` ``(n,)``: each sample's velocities; ``x``, ``y`` ``(n, T)``; ``ux``, ``uy``
    ``(ws.size, T)``: the displacement at unit speed, so that sample ``(i, j)`` is at
    ``(x0 + vs[i] ux[j], y0 + vs[i] uy[j])`` (every ``omega`` column is a segment in ``v``).
    Headings ``theta0 + w t`` are computed on demand (:meth:`theta_at`)."""

    vs: np.ndarray
    ws: np.ndarray
    t: np.ndarray
    ux: np.ndarray
    uy: np.ndarray
    v: np.ndarray
    w: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta0: float

    @property
    def n(self) -> int:
        return int(self.v.size)

    def theta_at(self, k: np.ndarray) -> np.ndarray:
        """Heading [rad] of every sample at its rollout point ``k[i]`` (or ``k`` for all)."""
        return np.asarray(self.theta0 + self.w * self.t[k])

    def trajectory(self, i: int) -> np.ndarray:
        """Sample ``i`` as a ``(T, 3)`` array of ``x, y, theta``."""
        out = np.empty((self.t.size, 3))
        out[:, 0], out[:, 1], out[:, 2] = self.x[i], self.y[i], self.theta0 + self.w[i] * self.t
        return out


def horizon_times(options: DWAOptions) -> np.ndarray:
    """Rollout times ``sim_step, 2 sim_step, ..., T sim_step`` [s]."""
    return options.sim_step * np.arange(1, options.horizon_steps + 1)


def rollout(x0: float, y0: float, theta0: float, vs: np.ndarray, ws: np.ndarray,
            t: np.ndarray) -> Rollouts:
    """Exact unicycle arcs of the sample grid ``vs x ws`` (``v`` major) from the pose
    ``(x0, y0, theta0)``."""
    half = 0.5 * ws[:, None] * t  # (nw, T)
    # numpy's sin and cos (its own implementations), the rest in one loop (kernels.arcs): the
    # chord at unit speed, t sinc(w t / 2) = 2 sin(w t / 2) / w (t when w = 0), along the mean
    # heading theta0 + half by the sum formulas, times each v
    ux, uy, v, w, x, y = arcs(vs, ws, t, np.sin(half), np.cos(half), float(np.cos(theta0)),
                              float(np.sin(theta0)), float(x0), float(y0))
    return Rollouts(vs=vs, ws=ws, t=t, ux=ux, uy=uy, v=v, w=w, x=x, y=y, theta0=float(theta0))
