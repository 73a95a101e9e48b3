"""One DWA control step in three kernel calls on buffers the controller keeps (numba).

The step's numeric work, in order: the arcs and the static bound with its near-wall test
(:func:`rollout_bounds`); the sensed circles, then in one pass per sample the half steps,
``Va`` and the clearance critic's score, and the heading critic's points
(:func:`bounds_heading`); the other critics' scores, their normalisation and the pick
(:func:`score_pick`). Between them stay numpy's ``sin`` and ``cos`` of the half angles and its
``arctan2`` of the bearings (numba's differ from numpy's in the last bits), and, beside a wall,
the controller's refinement (:meth:`~.controller.DWAController._refine`). The kernels run the
floating-point operations the step ran one kernel call at a time before, in the same order, so
the values are the same bit for bit (``tests/test_dwa_recorded.py``); what went is a dozen
numba dispatches, the numpy calls around them, three passes over the ``(n, T)`` clearance, and
the allocation of every ``(n, T)`` array at every step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .kernels import (
    any_near,
    arcs_into,
    choose,
    circle_clearance,
    clearance_score,
    first_below,
    heading_finish_into,
    heading_points_into,
    lookup_into,
    path_scores_into,
)
from .options import DWAOptions

HEADING, CLEARANCE, VELOCITY, PATH_ALIGN = 0, 1, 2, 3  # the default critics' codes


@dataclass(frozen=True, slots=True)
class StepBuffers:
    """The arrays one controller's steps write (``n`` samples of ``T`` points, ``nw`` yaw
    rates, ``k`` critics), allocated once and overwritten at every step: whatever outlives a
    step (:class:`~.controller.DWADiagnostics`) is copied out of them."""

    half: np.ndarray  # (nw, T): omega t / 2, then its sin and cos
    sin_h: np.ndarray
    cos_h: np.ndarray
    ux: np.ndarray  # (nw, T)
    uy: np.ndarray
    v: np.ndarray  # (n,)
    w: np.ndarray
    x: np.ndarray  # (n, T)
    y: np.ndarray
    clearance: np.ndarray
    movers: np.ndarray
    cells: np.ndarray  # (n T,) int64: the static lookup's cell indices
    admissible: np.ndarray  # (n,) bool
    k: np.ndarray  # (n,) int64, and the three below: the heading critic's points
    dy: np.ndarray
    dx: np.ndarray
    weight: np.ndarray
    raw: np.ndarray  # (k, n): every critic's scores

    @classmethod
    def of(cls, options: DWAOptions, critics: int) -> StepBuffers:
        nw, n, t = options.w_samples, options.n_samples, options.horizon_steps
        return cls(half=np.empty((nw, t)), sin_h=np.empty((nw, t)), cos_h=np.empty((nw, t)),
                   ux=np.empty((nw, t)), uy=np.empty((nw, t)), v=np.empty(n), w=np.empty(n),
                   x=np.empty((n, t)), y=np.empty((n, t)), clearance=np.empty((n, t)),
                   movers=np.empty((n, t)), cells=np.empty(n * t, dtype=np.int64),
                   admissible=np.empty(n, dtype=np.bool_), k=np.empty(n, dtype=np.int64),
                   dy=np.empty(n), dx=np.empty(n), weight=np.empty(n),
                   raw=np.empty((critics, n)))


@njit(cache=True)
def rollout_bounds(vs: np.ndarray, ws: np.ndarray, t: np.ndarray, sin_h: np.ndarray,
                   cos_h: np.ndarray, c0: float, s0: float, x0: float, y0: float,
                   values: np.ndarray, stride: int, height: int, ox: float, oy: float,
                   res: float, points: int, radius: float, half: float, ux: np.ndarray,
                   uy: np.ndarray, v: np.ndarray, w: np.ndarray, x: np.ndarray, y: np.ndarray,
                   clearance: np.ndarray, cells: np.ndarray) -> bool:
    """:func:`~.kernels.arcs` into ``ux`` .. ``y``, the static bound of their points into
    ``clearance`` (:func:`~.kernels.lookup`, the flat padded lookup ``values``), and whether
    any of the first ``points`` of a row is below ``radius + half |v|``
    (:func:`~.kernels.any_near`: the near-wall test)."""
    arcs_into(vs, ws, t, sin_h, cos_h, c0, s0, x0, y0, ux, uy, v, w, x, y)
    lookup_into(values, stride, height, ox, oy, res, x.reshape(x.size), y.reshape(y.size),
                clearance.reshape(clearance.size), cells)
    return any_near(clearance, points, radius, half, v)


@njit(cache=True)
def bounds_heading(clearance: np.ndarray, movers: np.ndarray, obs: np.ndarray, vs: np.ndarray,
                   t: np.ndarray, ux: np.ndarray, uy: np.ndarray, x0: float, y0: float,
                   band: float, v: np.ndarray, w: np.ndarray, radius: float, sim_step: float,
                   decel: float, yaw_decel: float, admissible: np.ndarray, heading: bool,
                   x: np.ndarray, y: np.ndarray, gx: float, gy: float, scale: float,
                   k: np.ndarray, dy: np.ndarray, dx: np.ndarray, weight: np.ndarray,
                   scores: np.ndarray, full: float, lowered: float, error: float, cap: float
                   ) -> int:
    """The sensed circles of ``obs`` ``(m, 5)`` into ``clearance`` (the still ones, when some
    move: those go into ``movers``, :func:`~.kernels.circle_clearance`), then per row in one
    pass: the half steps (with ``h = half |v|``: ``movers -= h``, ``clearance = min(clearance,
    movers + h)`` when some move, then ``clearance -= h``), ``Va`` into ``admissible`` (no point
    nearer than ``radius`` or able to stop before the first one: ``|v| <= sqrt(2 |v| t_c
    decel)`` and likewise ``omega``; and no point of ``movers`` nearer than ``radius``) and the
    clearance critic's score into ``scores`` (``(n,)``, or empty: not asked; its band ``full``,
    or ``lowered`` for a row that ends no nearer than it starts less ``error`` when ``lowered <
    full``: :mod:`.critics`). Then, with some sample admissible and ``heading``, the heading
    critic's points towards ``(gx, gy)`` into ``k`` .. ``weight``
    (:func:`~.kernels.heading_points_into`). The numpy version's operations, in its order.
    Returns how many samples are admissible."""
    has_movers = False
    for c in range(obs.shape[0]):
        if obs[c, 3] != 0.0 or obs[c, 4] != 0.0:
            has_movers = True
            break
    if has_movers:
        movers[:] = np.inf
    if obs.shape[0]:
        circle_clearance(obs, vs, t, ux, uy, x0, y0, band, 1 if has_movers else 0, clearance)
        if has_movers:
            circle_clearance(obs, vs, t, ux, uy, x0, y0, band, 2, movers)
    n, nt = clearance.shape
    half = 0.5 * sim_step
    n_adm = 0
    for i in range(n):
        h = half * abs(v[i])
        moving_hit = False
        if has_movers:
            for p in range(nt):
                m = movers[i, p] - h
                movers[i, p] = m
                clearance[i, p] = min(clearance[i, p], m + h)
            for p in range(nt):
                if movers[i, p] < radius:
                    moving_hit = True
                    break
        for p in range(nt):
            clearance[i, p] -= h
        hit = first_below(clearance, i, radius)
        ok = True
        if hit < nt:
            t_c = hit * sim_step
            speed, turn = abs(v[i]), abs(w[i])
            ok = (speed <= math.sqrt(2.0 * speed * t_c * decel)
                  and turn <= math.sqrt(2.0 * turn * t_c * yaw_decel))
        ok = ok and not moving_hit
        admissible[i] = ok
        n_adm += ok
        if scores.size:
            along = lowered < full and clearance[i, nt - 1] >= clearance[i, 0] - error
            scores[i] = clearance_score(clearance, i, lowered if along else full, cap)
    if n_adm and heading:
        heading_points_into(x, y, gx, gy, scale, k, dy, dx, weight)
    return n_adm


@njit(cache=True)
def score_pick(codes: np.ndarray, weights: np.ndarray, raw: np.ndarray, admissible: np.ndarray,
               bearing: np.ndarray, k: np.ndarray, weight: np.ndarray, w: np.ndarray,
               t: np.ndarray, theta0: float, v: np.ndarray, max_speed: float, x: np.ndarray,
               y: np.ndarray, ax: float, ay: float, gx: float, gy: float, path_cap: float
               ) -> int:
    """Row ``i`` of ``raw`` the scores of the critic ``codes[i]`` (:mod:`.critics`: the heading
    from the ``bearing`` of its points, the velocity, the path alignment with the segment ``a
    -> g``; the clearance critic's row is :func:`bounds_heading`'s); then
    :func:`~.kernels.choose` with ``weights`` over the ``admissible`` samples."""
    n = v.size
    for c in range(codes.size):
        out = raw[c]
        code = codes[c]
        if code == HEADING:
            heading_finish_into(bearing, k, weight, w, t, theta0, out)
        elif code == VELOCITY:
            for i in range(n):
                out[i] = min(max(v[i] / max_speed, 0.0), 1.0)
        elif code == PATH_ALIGN:
            path_scores_into(x, y, ax, ay, gx, gy, path_cap, out)
    return choose(raw, weights, admissible)
