"""Rollout of every velocity sample over the prediction horizon, vectorised with numpy.

Reading of the paper's motion model (3.1): each sample ``(v, omega)`` is held constant over the
horizon (the window guarantees it is reached within one control period), and the unicycle is
integrated *exactly* (circular arcs, the limit of the paper's Euler step as ``dt -> 0``), which
matches the simulated robot:

    theta(t) = theta0 + omega t
    x(t) = x0 + v t sinc(omega t / 2) cos(theta0 + omega t / 2)   (likewise y with sin)

with ``sinc(u) = sin(u) / u`` (chord length of the arc), finite for ``omega = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .options import DWAOptions


@dataclass(frozen=True, slots=True)
class Rollouts:
    """``n`` sampled trajectories of ``T`` points at times ``t`` (``(T,)`` [s], first point one
    ``sim_step`` ahead): ``v``, ``w`` ``(n,)``; ``x``, ``y``, ``theta`` ``(n, T)``."""

    v: np.ndarray
    w: np.ndarray
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray

    @property
    def n(self) -> int:
        return int(self.v.size)

    def trajectory(self, i: int) -> np.ndarray:
        """Sample ``i`` as a ``(T, 3)`` array of ``x, y, theta``."""
        return np.column_stack((self.x[i], self.y[i], self.theta[i]))


def horizon_times(options: DWAOptions) -> np.ndarray:
    """Rollout times ``sim_step, 2 sim_step, ..., T sim_step`` [s]."""
    return options.sim_step * np.arange(1, options.horizon_steps + 1)


def rollout(x0: float, y0: float, theta0: float, v: np.ndarray, w: np.ndarray,
            t: np.ndarray) -> Rollouts:
    """Exact unicycle arcs of every ``(v[i], w[i])`` from the pose ``(x0, y0, theta0)``."""
    wt = w[:, None] * t[None, :]
    half = theta0 + 0.5 * wt
    chord = (v[:, None] * t[None, :]) * np.sinc(wt / (2.0 * np.pi))
    return Rollouts(v=v, w=w, t=t, x=x0 + chord * np.cos(half), y=y0 + chord * np.sin(half),
                    theta=theta0 + wt)
