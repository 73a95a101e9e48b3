"""One DWA control step in one kernel call on buffers the controller keeps (numba).

:func:`command` runs the step's numeric work, in order: the trigonometry of the half angles,
the arcs and the static bound with its near-wall test (:func:`rollout_static`); then
(:func:`admissible_pick`) ``Va`` against the static bound alone, which only lowers once the
sensed circles are in (a sample it rules out stays out: the first contact can only come
sooner), the sensed circles that reach the horizon for the other samples, in one pass per
sample the half steps, ``Va`` and the clearance critic's score, the other critics' scores of
the admissible samples, their normalisation and the pick (or, with no admissible sample, the
maximal braking), the diagnostics' trajectory and smallest clearance. Beside a wall it stops
after the static bound (:data:`REFINE`): the controller refines it
(:meth:`~.controller.DWAController._refine`) and calls :func:`admissible_pick` itself.

The kernels run the floating-point operations the numpy step ran, in the same order, so the
values are the same bit for bit (``tests/test_dwa_recorded.py``). ``math.sin``, ``cos`` and
``atan2`` here are libm's, which numpy's loops equal on this project's hosts (x86-64 without
AVX-512, where numpy's float64 loops call libm; checked on 8 million arguments); a score
computed on a host whose numpy has its own loops may differ in the last bit (the recorded
test's ``SCORE_TOLERANCE``). What went against the three kernel calls before: their numba
dispatches and the numpy calls between them, the circles and critics of the samples the
static bound already rules out, the moving circles' pass when none reaches the horizon.
Against the one call (round 15): the static lookups of points that a few block minima bound
above the band plus the clearance cap (no decision tells their values apart, :func:`command`),
and the heading critic's nearest-point search on yaw rates that pass nowhere near the key point
(:func:`_near_columns`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .costmap import BLOCK
from .kernels import (
    any_near,
    arc_into,
    arc_units_into,
    choose,
    circles_in_reach,
    clearance_score_of,
    heading_finish_into,
    heading_points_into,
    lookup_into,
    lower_to_circles_kept,
    path_scores_into,
)
from .options import DWAOptions

HEADING, CLEARANCE, VELOCITY, PATH_ALIGN = 0, 1, 2, 3  # the default critics' codes
REFINE = -2  # :func:`command`: the static bound has points to refine (beside a wall)
ASKED = -1  # :func:`admissible_pick` without codes: the critics are asked by the controller
FAR_MARGIN = 1e-6  # [m] more than the rounding of any rollout point's distance from the robot
CHUNK = 6  # rollout points: :func:`rollout_static` bounds the lookup of this many at a time


@dataclass(frozen=True, slots=True)
class StepBuffers:
    """The arrays one controller's steps write (``n`` samples of ``T`` points, ``nw`` yaw
    rates, ``k`` critics), allocated once and overwritten at every step: whatever outlives a
    step (:class:`~.controller.DWADiagnostics`) is copied out of them."""

    units: np.ndarray  # (6, nw, T): sin and cos of omega t / 2, ux, uy, |u|^2 and its inverse
    samples: np.ndarray  # (n, 2): every sample's v, omega
    points: np.ndarray  # (4, n, T): x, y, the clearance, the moving circles' clearance
    cells: np.ndarray  # (T,): the static lookup's cell indices of a row (floats)
    admissible: np.ndarray  # (n,) bool
    active: np.ndarray  # (n,) bool: the samples the static bound does not rule out
    skipped: np.ndarray  # (n,) bool: the rows with points whose lookup was skipped
    bounds: np.ndarray  # (nw, ceil(T / CHUNK)): the bound of each yaw rate's chunk of points
    kept: np.ndarray  # (m,) bool: the circles in reach, grown with the obstacles
    k: np.ndarray  # (n,) int64, and the three below: the heading critic's points
    heading: np.ndarray  # (3, n): dy, dx, weight
    raw: np.ndarray  # (k, n): every critic's scores
    track: np.ndarray  # (T, 3): the chosen trajectory
    out: np.ndarray  # (2,): admissible samples, the chosen one's smallest clearance
    v: np.ndarray  # views: the samples' v and omega, the points' x, y and clearance
    w: np.ndarray
    x: np.ndarray
    y: np.ndarray
    clearance: np.ndarray

    @classmethod
    def of(cls, options: DWAOptions, critics: int) -> StepBuffers:
        nw, n, t = options.w_samples, options.n_samples, options.horizon_steps
        samples, points = np.empty((n, 2)), np.empty((4, n, t))
        return cls(units=np.empty((6, nw, t)), samples=samples, points=points,
                   cells=np.empty(t), admissible=np.empty(n, dtype=np.bool_),
                   active=np.empty(n, dtype=np.bool_), skipped=np.zeros(n, dtype=np.bool_),
                   bounds=np.empty((nw, -(-t // CHUNK))),
                   kept=np.empty(0, dtype=np.bool_),
                   k=np.empty(n, dtype=np.int64), heading=np.empty((3, n)),
                   raw=np.empty((critics, n)), track=np.empty((t, 3)), out=np.empty(2),
                   v=samples[:, 0], w=samples[:, 1], x=points[0, :, :], y=points[1, :, :],
                   clearance=points[2, :, :])

    def with_circles(self, m: int) -> StepBuffers:
        """These buffers with room for ``m`` sensed circles' flags (the same when there is)."""
        if self.kept.size >= m:
            return self
        return StepBuffers(**{name: getattr(self, name) for name in self.__slots__
                              if name != "kept"}, kept=np.empty(2 * m, dtype=np.bool_))


@njit(cache=True, inline="always")
def _box(x: np.ndarray, y: np.ndarray, row: int, k0: int, k1: int
         ) -> tuple[float, float, float, float]:
    """The bounding box ``xlo, xhi, ylo, yhi`` of points ``k0 .. k1 - 1`` of ``row``."""
    xlo = xhi = x[row, k0]
    ylo = yhi = y[row, k0]
    for k in range(k0 + 1, k1):
        xlo, xhi = min(xlo, x[row, k]), max(xhi, x[row, k])
        ylo, yhi = min(ylo, y[row, k]), max(yhi, y[row, k])
    return xlo, xhi, ylo, yhi


@njit(cache=True, inline="always")
def _bound(blocks: np.ndarray, stride: int, height: int, ox: float, oy: float,
           res: float, xlo: float, xhi: float, ylo: float, yhi: float, floor: float) -> float:
    """A lower bound of :func:`~.kernels.lookup` at every point of the box ``[xlo, xhi] x
    [ylo, yhi]``, or ``-inf`` once it is below ``floor``: the nearest cell centres of the
    box's points (the lookup's own rounding and clipping, monotone in ``x`` and ``y``) lie in
    the box's corner cells' range, each value there is no less than the minimum of its
    ``blocks`` (:attr:`~.costmap.StaticClearance.blocks`) and a point is within ``res /
    sqrt(2)`` of its centre."""
    hi_x, hi_y = stride - 2.0, float(height)
    c0 = int(min(max(np.rint((xlo - ox) / res - 0.5), -1.0), hi_x) + 1.0) // BLOCK
    c1 = int(min(max(np.rint((xhi - ox) / res - 0.5), -1.0), hi_x) + 1.0) // BLOCK
    r0 = int(min(max(np.rint((ylo - oy) / res - 0.5), -1.0), hi_y) + 1.0) // BLOCK
    r1 = int(min(max(np.rint((yhi - oy) / res - 0.5), -1.0), hi_y) + 1.0) // BLOCK
    low = np.inf
    for r in range(r0, r1 + 1):
        for c in range(c0, c1 + 1):
            low = min(low, blocks[r, c])
        if low - res < floor:
            return -np.inf
    return low - res


@njit(cache=True)
def rollout_static(vs: np.ndarray, ws: np.ndarray, t: np.ndarray, x0: float, y0: float,
                   theta0: float, values: np.ndarray, stride: int, height: int, ox: float,
                   oy: float, res: float, refined: int, radius: float, half: float,
                   units: np.ndarray, samples: np.ndarray, points: np.ndarray,
                   cells: np.ndarray, blocks: np.ndarray, floor: float,
                   bounds: np.ndarray, skipped: np.ndarray) -> bool:
    """The sin and cos of ``omega t / 2`` into ``units`` (numpy's ``0.5 omega`` times ``t``),
    :func:`~.kernels.arcs` into ``units``, ``samples`` and ``points`` (``x``, ``y``), the
    static bound of the points into ``points[2]`` (:func:`~.kernels.lookup`, the flat padded
    lookup ``values``), and whether any of the first ``refined`` points of a row is below
    ``radius + half |v|`` (:func:`~.kernels.any_near`: the near-wall test).

    The lookup is skipped where ``blocks`` (:func:`_bound`) bound it at ``floor`` or more,
    ``CHUNK`` points at a time (one box for the points of every ``v`` of a yaw rate, else
    one per row): those points get the bound instead, and their row is flagged in
    ``skipped``. A caller whose decision does not tell values above ``floor`` apart passes
    it (:func:`command`), others ``inf`` (every point looked up); with points to refine,
    every point is looked up (the controller's refinement reads them)."""
    sin_h, cos_h = units[0], units[1]
    for j in range(ws.size):
        h = 0.5 * ws[j]
        for k in range(t.size):
            sin_h[j, k] = math.sin(h * t[k])
            cos_h[j, k] = math.cos(h * t[k])
    v, w = samples[:, 0], samples[:, 1]
    x, y, clearance = points[0], points[1], points[2]
    ux, uy = units[2], units[3]
    arc_units_into(ws, t, sin_h, cos_h, math.cos(theta0), math.sin(theta0), ux, uy)
    nv, nw, nt = vs.size, ws.size, t.size
    skipped[:] = False
    if floor == np.inf:
        for i in range(nv):  # row by row: the row's points stay in the first-level cache
            for j in range(nw):
                row = arc_into(vs, ws, i, j, ux, uy, x0, y0, v, w, x, y)
                lookup_into(values, stride, height, ox, oy, res, x[row], y[row],
                            clearance[row], cells)
        return any_near(clearance, refined, radius, half, v)
    for j in range(nw):  # the bound of each CHUNK of a yaw rate's points, every v
        first = arc_into(vs, ws, 0, j, ux, uy, x0, y0, v, w, x, y)  # the box's corners
        last = arc_into(vs, ws, nv - 1, j, ux, uy, x0, y0, v, w, x, y)
        for c in range(bounds.shape[1]):
            k0, k1 = c * CHUNK, min((c + 1) * CHUNK, nt)
            xlo, xhi, ylo, yhi = _box(x, y, first, k0, k1)
            xlo2, xhi2, ylo2, yhi2 = _box(x, y, last, k0, k1)
            bounds[j, c] = _bound(blocks, stride, height, ox, oy, res, min(xlo, xlo2),
                                  max(xhi, xhi2), min(ylo, ylo2), max(yhi, yhi2), floor)
    for i in range(nv):  # row by row: the row's points stay in the first-level cache
        for j in range(nw):
            row = arc_into(vs, ws, i, j, ux, uy, x0, y0, v, w, x, y)
            start = 0  # the first point of the run of chunks still to look up
            for c in range(bounds.shape[1]):
                k0, k1 = c * CHUNK, min((c + 1) * CHUNK, nt)
                here = bounds[j, c]
                if here >= floor:
                    if start < k0:
                        lookup_into(values, stride, height, ox, oy, res, x[row, start:k0],
                                    y[row, start:k0], clearance[row, start:k0], cells)
                    for k in range(k0, k1):
                        clearance[row, k] = here
                    skipped[row] = True
                    start = k1
            if start < nt:
                lookup_into(values, stride, height, ox, oy, res, x[row, start:],
                            y[row, start:], clearance[row, start:], cells)
    if not any_near(clearance, refined, radius, half, v):
        return False
    for row in range(skipped.size):  # the refinement reads every point
        if skipped[row]:
            lookup_into(values, stride, height, ox, oy, res, x[row], y[row], clearance[row], cells)
            skipped[row] = False
    return True


@njit(cache=True, inline="always")
def _settle(clearance: np.ndarray, movers: np.ndarray, i: int, has_movers: bool, h: float,
            radius: float) -> tuple[bool, int, float]:
    """Row ``i``'s half steps ``h`` in place (``movers -= h``, ``clearance = min(clearance,
    movers + h)`` when some move, then ``clearance -= h``) and, of the result, whether a
    moving circle's point is nearer than ``radius``, the first point of the clearance nearer
    than ``radius`` (``T``: none) and its smallest value."""
    nt = clearance.shape[1]
    moving_hit = False
    if has_movers:
        for p in range(nt):
            m = movers[i, p] - h
            movers[i, p] = m
            moving_hit = moving_hit or m < radius
            clearance[i, p] = min(clearance[i, p], m + h)
    hit = nt
    low = clearance[i, 0] - h
    for p in range(nt):
        c = clearance[i, p] - h
        clearance[i, p] = c
        low = min(low, c)
        if c < radius and hit == nt:
            hit = p
    return moving_hit, hit, low


@njit(cache=True, inline="always")
def _stops(hit: int, nt: int, speed: float, turn: float, sim_step: float, decel: float,
           yaw_decel: float) -> bool:
    """``Va`` of a row whose first point nearer than the robot is ``hit`` (``nt``: none)."""
    if hit >= nt:
        return True
    t_c = hit * sim_step
    return (speed <= math.sqrt(2.0 * speed * t_c * decel)
            and turn <= math.sqrt(2.0 * turn * t_c * yaw_decel))


@njit(cache=True)
def _circles_and_rows(obs: np.ndarray, kept: np.ndarray, vs: np.ndarray, t: np.ndarray,
                      units: np.ndarray, x0: float, y0: float, band: float,
                      points: np.ndarray, samples: np.ndarray, rows: np.ndarray,
                      radius: float, sim_step: float, decel: float, yaw_decel: float,
                      admissible: np.ndarray, scores: np.ndarray, full: float,
                      lowered: float, error: float, cap: float) -> int:
    """The kept circles (:func:`~.kernels.circles_in_reach`: the still ones into the
    clearance, when some move those into ``points[3]``) lowered on the ``rows``, then per row
    of ``rows``: the half steps (:func:`_settle`), ``Va`` into ``admissible`` (no point nearer
    than ``radius`` or able to stop before the first one, :func:`_stops`; and no point of the
    moving circles nearer than ``radius``) and the clearance critic's score into ``scores``
    (``(n,)``, or empty: not asked; its band ``full``, or ``lowered`` for a row that ends no
    nearer than it starts less ``error`` when ``lowered < full``: :mod:`.critics`). Returns
    how many of ``rows`` are admissible."""
    clearance, movers = points[2], points[3]
    has_movers = False
    for c in range(obs.shape[0]):
        if kept[c] and (obs[c, 3] != 0.0 or obs[c, 4] != 0.0):
            has_movers = True
    n, nt = clearance.shape
    ux, uy, uu, inv_uu = units[2], units[3], units[4], units[5]
    if has_movers:
        for i in range(n):
            if rows[i]:
                movers[i, :] = np.inf
        still = kept.copy()
        moving = kept.copy()
        for c in range(obs.shape[0]):
            is_moving = obs[c, 3] != 0.0 or obs[c, 4] != 0.0
            still[c] = kept[c] and not is_moving
            moving[c] = kept[c] and is_moving
        lower_to_circles_kept(obs, still, vs, t, ux, uy, x0, y0, band, uu, inv_uu, rows,
                              clearance)
        lower_to_circles_kept(obs, moving, vs, t, ux, uy, x0, y0, band, uu, inv_uu, rows,
                              movers)
    else:
        lower_to_circles_kept(obs, kept, vs, t, ux, uy, x0, y0, band, uu, inv_uu, rows,
                              clearance)
    half = 0.5 * sim_step
    n_adm = 0
    for i in range(n):
        if not rows[i]:
            continue
        speed, turn = abs(samples[i, 0]), abs(samples[i, 1])
        moving_hit, hit, low = _settle(clearance, movers, i, has_movers, half * speed, radius)
        ok = _stops(hit, nt, speed, turn, sim_step, decel, yaw_decel) and not moving_hit
        admissible[i] = ok
        n_adm += ok
        if scores.size:
            along = lowered < full and clearance[i, nt - 1] >= clearance[i, 0] - error
            scores[i] = clearance_score_of(clearance, i, lowered if along else full, cap, low)
    return n_adm


@njit(cache=True)
def admissible_pick(obs: np.ndarray, kept: np.ndarray, vs: np.ndarray, t: np.ndarray,
                    units: np.ndarray, x0: float, y0: float, theta0: float, band: float,
                    points: np.ndarray, samples: np.ndarray, active: np.ndarray,
                    radius: float, sim_step: float, decel: float, yaw_decel: float,
                    admissible: np.ndarray, codes: np.ndarray, weights: np.ndarray,
                    raw: np.ndarray, clearance_row: int, k: np.ndarray, heading: np.ndarray,
                    gx: float, gy: float, scale: float, full: float, lowered: float,
                    error: float, cap: float, max_speed: float, ax: float, ay: float,
                    path_cap: float, v_brake: float, w_brake: float, track: np.ndarray,
                    out: np.ndarray) -> int:
    """From the static bound in ``points[2]`` (:func:`rollout_static`, refined beside a wall):
    the samples ``Va`` rules out on it alone, the circles of ``obs`` ``(m, 5)`` within reach
    (``band``) of the others (:func:`_circles_and_rows`), the default critics ``codes`` (row
    ``i`` of ``raw`` the scores of critic ``codes[i]``, ``clearance_row`` the clearance
    critic's or -1) of the admissible samples only (the others are never chosen), and the pick
    (:func:`~.kernels.choose` with ``weights``); with no admissible sample, the circles of the
    samples ruled out too and the first sample ``(v_brake, w_brake)``. ``out``: how many are
    admissible and the chosen sample's smallest clearance; ``track`` its trajectory. Returns
    the chosen sample, or :data:`ASKED` when ``codes`` is empty (the controller asks the
    critics; every sample's clearance is in then)."""
    clearance = points[2]
    n, nt = clearance.shape
    half = 0.5 * sim_step
    asked = codes.size == 0
    for i in range(n):  # Va on the static bound alone (circles only lower it)
        h = half * abs(samples[i, 0])
        hit = nt
        for p in range(nt):
            if clearance[i, p] - h < radius:
                hit = p
                break
        active[i] = asked or _stops(hit, nt, abs(samples[i, 0]), abs(samples[i, 1]),
                                    sim_step, decel, yaw_decel)
        if not active[i]:
            admissible[i] = False
    circles_in_reach(obs, vs, t, units[2], units[3], x0, y0, band, units[4], units[5], kept)
    scores = raw[clearance_row] if clearance_row >= 0 else raw[0, :0]
    n_adm = _circles_and_rows(obs, kept, vs, t, units, x0, y0, band, points, samples, active,
                              radius, sim_step, decel, yaw_decel, admissible, scores, full,
                              lowered, error, cap)
    out[0] = n_adm
    if asked:
        return ASKED
    if n_adm == 0:  # the braking sample's clearance is reported: every row's circles then
        for i in range(n):
            active[i] = not active[i]
        _circles_and_rows(obs, kept, vs, t, units, x0, y0, band, points, samples, active,
                          radius, sim_step, decel, yaw_decel, admissible, scores, full,
                          lowered, error, cap)
        best = 0
        while samples[best, 0] != v_brake or samples[best, 1] != w_brake:
            best += 1
    else:
        reach = max(abs(vs[0]), abs(vs[vs.size - 1])) * math.sqrt(units[4].max())
        far = math.hypot(gx - x0, gy - y0) - reach > scale + FAR_MARGIN
        best = _score_pick(codes, weights, raw, admissible, k, heading, samples, t, theta0,
                           points, gx, gy, scale, far, max_speed, ax, ay, path_cap,
                           units.shape[1])
    low = clearance[best, 0]
    for p in range(nt):
        track[p, 0] = points[0, best, p]
        track[p, 1] = points[1, best, p]
        track[p, 2] = theta0 + samples[best, 1] * t[p]
        low = min(low, clearance[best, p])
    out[1] = low
    return best


@njit(cache=True)
def _score_pick(codes: np.ndarray, weights: np.ndarray, raw: np.ndarray,
                admissible: np.ndarray, k: np.ndarray, heading: np.ndarray,
                samples: np.ndarray, t: np.ndarray, theta0: float, points: np.ndarray,
                gx: float, gy: float, scale: float, far: bool, max_speed: float, ax: float,
                ay: float, path_cap: float, nw: int) -> int:
    """Row ``i`` of ``raw`` the scores of the critic ``codes[i]`` of the ``admissible``
    samples (:mod:`.critics`: the heading towards ``(gx, gy)``, its points and their bearing
    ``atan2(dy, dx)``, searched only on the yaw rates :func:`_near_columns` finds near:
    :func:`~.kernels.heading_points_into`; the
    velocity, the path alignment with the segment ``a -> g``; the
    clearance critic's row is :func:`_circles_and_rows`'s); then :func:`~.kernels.choose` with
    ``weights`` over the ``admissible`` samples."""
    rows = np.flatnonzero(admissible)
    x, y = points[0], points[1]
    v, w = samples[:, 0], samples[:, 1]
    dy, dx, weight = heading[0], heading[1], heading[2]
    for c in range(codes.size):
        out = raw[c]
        code = codes[c]
        if code == HEADING:
            near = _near_columns(x, y, nw, gx, gy, scale, far)
            heading_points_into(x, y, gx, gy, scale, rows, near, k, dy, dx, weight)
            for i in rows:
                dy[i] = math.atan2(dy[i], dx[i])  # the bearing
            heading_finish_into(dy, k, weight, w, t, theta0, rows, out)
        elif code == VELOCITY:
            for i in rows:
                out[i] = min(max(v[i] / max_speed, 0.0), 1.0)
        elif code == PATH_ALIGN:
            path_scores_into(x, y, ax, ay, gx, gy, path_cap, rows, out)
    return choose(raw, weights, admissible)


@njit(cache=True)
def _near_columns(x: np.ndarray, y: np.ndarray, nw: int, gx: float, gy: float, scale: float,
                  far: bool) -> np.ndarray:
    """Per yaw rate ``j`` (rows ``i nw + j`` of ``x``, ``y``), whether a point of its rows may
    come within ``scale`` of the key point ``(gx, gy)`` (none when ``far``): at each time the
    rows' points lie on the segment from the slowest row's to the fastest's (``v`` times the
    same unit displacement, plus the start), and one is near only where that segment is
    within ``scale + FAR_MARGIN``."""
    near = np.zeros(nw, dtype=np.bool_)
    if far:
        return near
    n, nt = x.shape
    reach = scale + FAR_MARGIN
    for j in range(nw):
        a, b = j, n - nw + j
        for p in range(nt):
            ax, ay = x[a, p], y[a, p]
            dx, dy = x[b, p] - ax, y[b, p] - ay
            rx, ry = gx - ax, gy - ay
            dd = dx * dx + dy * dy
            s = min(max((rx * dx + ry * dy) / (dd if dd > 0 else 1.0), 0.0), 1.0)
            ex, ey = rx - s * dx, ry - s * dy
            if ex * ex + ey * ey < reach * reach:
                near[j] = True
                break
    return near


@njit(cache=True)
def command(ws: np.ndarray, values: np.ndarray, stride: int, height: int, ox: float, oy: float,
            res: float, refined: int, cells: np.ndarray, blocks: np.ndarray,
            bounds: np.ndarray, skipped: np.ndarray, obs: np.ndarray, kept: np.ndarray,
            vs: np.ndarray, t: np.ndarray, units: np.ndarray, x0: float, y0: float,
            theta0: float, band: float, points: np.ndarray, samples: np.ndarray,
            active: np.ndarray, radius: float, sim_step: float, decel: float,
            yaw_decel: float, admissible: np.ndarray, codes: np.ndarray, weights: np.ndarray,
            raw: np.ndarray, clearance_row: int, k: np.ndarray, heading: np.ndarray,
            gx: float, gy: float, scale: float, full: float, lowered: float, error: float,
            cap: float, max_speed: float, ax: float, ay: float, path_cap: float,
            v_brake: float, w_brake: float, track: np.ndarray, out: np.ndarray) -> int:
    """The whole step: :func:`rollout_static` (the yaw rates ``ws``, the lookup ``values`` ..
    ``skipped``), then, unless it finds points to refine (then :data:`REFINE`),
    :func:`admissible_pick` with the arguments from ``obs`` on (its result).

    With the default critics and the full band, the static bound is looked up only where it
    may be below ``full + cap`` once the half step is off: above that a point is no contact
    and its value changes no score (the clearance critic's first point below the band, its
    smallest value capped at the band plus ``cap``); the rows the bound stands in for are
    looked up anew if chosen and its smallest clearance may be one of the bounds (a value
    below ``floor`` less its half step is none: :func:`_exact_row`), so the reported smallest
    clearance is the exact one. Beside a wall, with the band relieved (its test compares a
    row's first and last points) or asked critics, every point is looked up."""
    skip = codes.size > 0 and lowered >= full
    speed = max(abs(vs[0]), abs(vs[vs.size - 1]))
    floor = full + cap + 0.5 * sim_step * speed + FAR_MARGIN if skip else np.inf
    if rollout_static(vs, ws, t, x0, y0, theta0, values, stride, height, ox, oy, res,
                      refined, radius, 0.5 * sim_step, units, samples, points, cells, blocks,
                      floor, bounds, skipped):
        return REFINE
    best = admissible_pick(obs, kept, vs, t, units, x0, y0, theta0, band, points, samples,
                           active, radius, sim_step, decel, yaw_decel, admissible, codes,
                           weights, raw, clearance_row, k, heading, gx, gy, scale, full,
                           lowered, error, cap, max_speed, ax, ay, path_cap, v_brake, w_brake,
                           track, out)
    if best >= 0 and skipped[best] and out[1] >= floor - 0.5 * sim_step * abs(samples[best, 0]):
        _exact_row(best, values, stride, height, ox, oy, res, cells, obs, kept, vs, t, units,
                   x0, y0, band, points, samples, active, radius, sim_step, decel, yaw_decel,
                   admissible, raw, clearance_row, full, lowered, error, cap, out)
    return best


@njit(cache=True)
def _exact_row(best: int, values: np.ndarray, stride: int, height: int, ox: float, oy: float,
               res: float, cells: np.ndarray, obs: np.ndarray, kept: np.ndarray,
               vs: np.ndarray, t: np.ndarray, units: np.ndarray, x0: float, y0: float,
               band: float, points: np.ndarray, samples: np.ndarray, active: np.ndarray,
               radius: float, sim_step: float, decel: float, yaw_decel: float,
               admissible: np.ndarray, raw: np.ndarray, clearance_row: int, full: float,
               lowered: float, error: float, cap: float, out: np.ndarray) -> None:
    """The chosen row ``best`` as :func:`command` computes it with every point looked up:
    its static bound, circles and half steps (:func:`_circles_and_rows` on that row alone,
    which rewrites its ``Va`` and clearance score with the same values) and its smallest
    clearance into ``out[1]``."""
    clearance = points[2]
    lookup_into(values, stride, height, ox, oy, res, points[0, best], points[1, best],
                clearance[best], cells)
    active[:] = False
    active[best] = True
    scores = raw[clearance_row] if clearance_row >= 0 else raw[0, :0]
    _circles_and_rows(obs, kept, vs, t, units, x0, y0, band, points, samples, active, radius,
                      sim_step, decel, yaw_decel, admissible, scores, full, lowered, error, cap)
    out[1] = clearance[best].min()
