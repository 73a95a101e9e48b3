"""One DWA control step in three kernel calls on buffers the controller keeps (numba).

The step's numeric work, in order: the arcs and the static bound with its near-wall test
(:func:`rollout_bounds`); the sensed circles, the half steps, ``Va`` and the heading critic's
points (:func:`bounds_heading`); the critics' scores, their normalisation and the pick
(:func:`score_pick`). Between them stay numpy's ``sin`` and ``cos`` of the half angles and its
``arctan2`` of the bearings (numba's differ from numpy's in the last bits), and, beside a wall,
the controller's refinement (:meth:`~.controller.DWAController._refine`). Each kernel runs the
loops of :mod:`.kernels` that the step ran one call at a time before, so the values are the same
bit for bit (``tests/test_dwa_recorded.py``); what went is a dozen numba dispatches, the numpy
calls around them, and the allocation of every ``(n, T)`` array at every step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .kernels import (
    admissible_into,
    any_near,
    arcs_into,
    choose,
    circle_clearance,
    clearance_score,
    heading_finish_into,
    heading_points_into,
    lookup_into,
    path_scores_into,
    settle,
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
        return cls(*(np.empty((nw, t)) for _ in range(5)), np.empty(n), np.empty(n),
                   *(np.empty((n, t)) for _ in range(4)), np.empty(n * t, dtype=np.int64),
                   np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.int64),
                   *(np.empty(n) for _ in range(3)), np.empty((critics, n)))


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
                   k: np.ndarray, dy: np.ndarray, dx: np.ndarray, weight: np.ndarray) -> int:
    """The sensed circles of ``obs`` ``(m, 5)`` into ``clearance`` (the still ones, when some
    move: those go into ``movers``, :func:`~.kernels.circle_clearance`), the half steps
    (:func:`~.kernels.settle`) and ``Va`` into ``admissible``
    (:func:`~.kernels.admissible_into`); then, with some sample admissible and ``heading``,
    the heading critic's points towards ``(gx, gy)`` into ``k`` .. ``weight``
    (:func:`~.kernels.heading_points_into`). Returns how many samples are admissible."""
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
    settle(clearance, movers, has_movers, v, 0.5 * sim_step)
    admissible_into(clearance, movers, has_movers, v, w, radius, sim_step, decel, yaw_decel,
                    admissible)
    n_adm = int(np.count_nonzero(admissible))
    if n_adm and heading:
        heading_points_into(x, y, gx, gy, scale, k, dy, dx, weight)
    return n_adm


@njit(cache=True)
def score_pick(codes: np.ndarray, weights: np.ndarray, raw: np.ndarray, admissible: np.ndarray,
               bearing: np.ndarray, k: np.ndarray, weight: np.ndarray, w: np.ndarray,
               t: np.ndarray, theta0: float, clearance: np.ndarray, full: float, cap: float,
               lowered: float, error: float, v: np.ndarray, max_speed: float, x: np.ndarray,
               y: np.ndarray, ax: float, ay: float, gx: float, gy: float, path_cap: float
               ) -> int:
    """Row ``i`` of ``raw`` the scores of the critic ``codes[i]`` (:mod:`.critics`: the heading
    from the ``bearing`` of its points, the clearance over the band ``full`` [m], or
    ``lowered`` for the rows that end no nearer than they start less ``error`` when ``lowered <
    full``, the velocity, the path alignment with the segment ``a -> g``); then
    :func:`~.kernels.choose` with ``weights`` over the ``admissible`` samples."""
    n = v.size
    for c in range(codes.size):
        out = raw[c]
        code = codes[c]
        if code == HEADING:
            heading_finish_into(bearing, k, weight, w, t, theta0, out)
        elif code == CLEARANCE:
            last = clearance.shape[1] - 1
            for i in range(n):
                along = lowered < full and clearance[i, last] >= clearance[i, 0] - error
                out[i] = clearance_score(clearance, i, lowered if along else full, cap)
        elif code == VELOCITY:
            for i in range(n):
                out[i] = min(max(v[i] / max_speed, 0.0), 1.0)
        else:
            path_scores_into(x, y, ax, ay, gx, gy, path_cap, out)
    return choose(raw, weights, admissible)
