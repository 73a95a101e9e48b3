"""The dynamic window ``Vm ∩ Vd`` (paper 3.2) and its velocity samples.

``Vd`` is exact under the two-sided limits: a velocity ``c`` can reach, within ``dt``, any value
between braking towards zero at the deceleration limit (and, once at zero, accelerating the
other way for the rest of ``dt``) and speeding up away from zero at the acceleration limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .options import DWAOptions


@dataclass(frozen=True, slots=True)
class DynamicWindow:
    """Velocities reachable within one control period and inside the robot limits:
    ``v`` in ``[v_lo, v_hi]`` [m/s], ``omega`` in ``[w_lo, w_hi]`` [rad/s]."""

    v_lo: float
    v_hi: float
    w_lo: float
    w_hi: float

    def as_tuple(self) -> tuple[float, float, float, float]:
        return self.v_lo, self.v_hi, self.w_lo, self.w_hi

    def contains(self, v: float, w: float, tol: float = 1e-9) -> bool:
        return (self.v_lo - tol <= v <= self.v_hi + tol
                and self.w_lo - tol <= w <= self.w_hi + tol)

    def braking(self) -> tuple[float, float]:
        """Maximal braking: ``v`` and ``omega`` as close to zero as the window allows."""
        return min(max(0.0, self.v_lo), self.v_hi), min(max(0.0, self.w_lo), self.w_hi)


def reachable(c: float, accel: float, decel: float, dt: float) -> tuple[float, float]:
    """Interval a velocity ``c`` can reach within ``dt`` when growing ``|c|`` is limited by
    ``accel`` and shrinking it by ``decel`` (crossing zero switches from one to the other)."""
    def towards_zero_then_beyond(magnitude: float) -> float:
        t_zero = magnitude / decel
        return magnitude - decel * dt if t_zero >= dt else -accel * (dt - t_zero)

    if c >= 0:
        return towards_zero_then_beyond(c), c + accel * dt
    return c - accel * dt, -towards_zero_then_beyond(-c)


def _intersect(lo: float, hi: float, lim_lo: float, lim_hi: float) -> tuple[float, float]:
    """``[lo, hi] ∩ [lim_lo, lim_hi]``; when they are disjoint (a state already outside the
    limits by more than one period can make up), the reachable end nearest to the limits."""
    a, b = max(lo, lim_lo), min(hi, lim_hi)
    if a <= b:
        return a, b
    end = hi if hi < lim_lo else lo
    return end, end


def dynamic_window(v: float, w: float, options: DWAOptions) -> DynamicWindow:
    """``Vm ∩ Vd`` for the current velocities ``v`` [m/s], ``w`` [rad/s]."""
    o = options
    v_lo, v_hi = _intersect(*reachable(v, o.max_accel, o.max_decel, o.dt), o.min_speed, o.max_speed)
    w_lo, w_hi = _intersect(*reachable(w, o.max_yaw_accel, o.max_yaw_decel, o.dt),
                            -o.max_yaw_rate, o.max_yaw_rate)
    return DynamicWindow(v_lo, v_hi, w_lo, w_hi)


def _axis(lo: float, hi: float, n: int) -> np.ndarray:
    """``n`` evenly spaced values over ``[lo, hi]``, the one nearest to zero snapped to exactly
    zero when zero lies inside (straight driving, stopping); with ``n == 1`` the value nearest
    to zero. Either way the braking value ``clip(0, lo, hi)`` is a sample."""
    if n == 1:
        return np.array([min(max(0.0, lo), hi)])
    step = (hi - lo) / (n - 1)
    if step == 0.0:  # (denormal widths: linspace's own handling)
        values = np.linspace(lo, hi, n)
    else:  # what np.linspace computes, without its ~8 us of argument handling per call
        values = np.arange(n, dtype=np.float64) * step + lo
        values[-1] = hi
    if lo <= 0.0 <= hi:
        values[np.abs(values).argmin()] = 0.0
    return values


@njit(cache=True)
def _axes(v_lo: float, v_hi: float, nv: int, w_lo: float, w_hi: float, nw: int
          ) -> tuple[np.ndarray, np.ndarray]:
    """Both :func:`_axis` in one call, for ``n >= 2`` values with a step that is not zero
    (the values of its numpy operations: ``arange * step + lo``, the first nearest to zero)."""
    out = (np.empty(nv), np.empty(nw))
    for values, lo, hi in ((out[0], v_lo, v_hi), (out[1], w_lo, w_hi)):
        n = values.size
        step = (hi - lo) / (n - 1)
        for i in range(n):
            values[i] = float(i) * step + lo
        values[n - 1] = hi
        if lo <= 0.0 <= hi:
            values[np.abs(values).argmin()] = 0.0
    return out


def sample_velocities(window: DynamicWindow, options: DWAOptions) -> tuple[np.ndarray, np.ndarray]:
    """The sample axes: ``v_samples`` speeds and ``w_samples`` yaw rates, ascending (the samples
    are their grid, ``v`` major)."""
    w, nv, nw = window, options.v_samples, options.w_samples
    if nv > 1 and nw > 1 and (w.v_hi - w.v_lo) / (nv - 1) != 0.0 \
            and (w.w_hi - w.w_lo) / (nw - 1) != 0.0:
        return _axes(w.v_lo, w.v_hi, nv, w.w_lo, w.w_hi, nw)
    return _axis(w.v_lo, w.v_hi, nv), _axis(w.w_lo, w.w_hi, nw)
