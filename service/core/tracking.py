"""Tracking moving obstacles in a stream of obstacle reports (points or small circles in the
map frame, e.g. the returns of a LiDAR), after the obstacle trackers Nav2 users add.

One :meth:`Tracker.update` per report, all in arrays:

1. Cluster: returns whose circles come within ``cluster_gap`` [m] of each other belong to one
   cluster (connected components by union-find over the pairs of a grid hash of cells as wide as
   the reach, one numba kernel). A cluster's measured position is the centre of the circle fitted
   to its returns (Kasa's algebraic least squares), which stays put as the robot walks round a
   round obstacle, where the centroid of the side it sees would follow it; when that fit is not a
   small circle seen well (fewer than ``fit_returns`` returns, a radius above ``max_mover_extent``,
   or returns less deep than ``fit_depth``: the standard deviation across the cluster's main axis,
   which a short or straight row of noisy returns lacks) the centroid is used instead. Its extent
   is the fitted radius, or the radius of the circle about the centroid that covers the returns'
   circles. A track measured by centroids whose cluster gets a fit is moved to the fitted centre,
   so the step between the two points is not taken for motion (a moving or fast track keeps its
   velocity, a slow one starts its velocity over: the centroid's drift as more of an obstacle came
   into view was no motion either). This is done at a track's first fit only: a mover seen head-on
   gets fits and centroids by turns, and starting over at each would never let it turn moving. A
   centroid is the less certain the less of the track's radius its cluster covers (partly hidden),
   and by half the radius more once the track has had fits (it lies on the side the sensor sees).
2. Associate: every track is predicted to the report's time and the clusters are assigned to the
   tracks by the smallest total centroid distance (the algorithm of
   ``scipy.optimize.linear_sum_assignment``), a pair farther apart than ``gate`` [m] (plus the
   distance the track's speed covers since it was last seen, at most ``gate`` more) being no match.
   An unmatched cluster starts a track; an unmatched track coasts on its prediction and is dropped
   after ``expire_after`` [s] unseen. Two tracks whose predictions both fall on one cluster (two
   movers passing close, a mover by a box) are merged there: neither takes that cluster's centroid,
   which is neither's, both coast through it (counted as seen) and each of its returns belongs to
   the nearer one.
3. Filter: a constant-velocity Kalman filter per track (state ``x, y, vx, vy``, white-noise
   acceleration of ``acceleration_std``). The measurement is the cluster's position, of standard
   deviation ``position_std`` plus (in quadrature) how much its extent changed since the track's
   last cluster (an obstacle coming into view or partly hidden shifts its centroid without moving)
   and, when the report carries velocities (any return with a non-zero ``vx, vy``: a report whose
   velocities are all zero is taken to be a plain scan that has none), also the mean velocity of
   the cluster's returns (``velocity_std``): a measurement like the position, weighed against the
   track's own motion, not copied. Each track also keeps a second filter on the positions alone; a
   reported velocity that disagrees with that one's (squared Mahalanobis distance above
   ``velocity_gate``) is left out of the update, so the positions overrule a report that lies.
4. Classify with hysteresis: a track turns *moving* once its estimated speed has stayed above
   ``moving_speed`` [m/s] (and above twice its standard deviation) for ``confirm_time`` [s] and its
   measured position has gone ``moving_distance`` [m] along its estimated velocity from where it
   was measured last slow (a standing obstacle's estimate wanders less: its visible side changes,
   it is partly hidden; and what it shows does not keep going one way). A static track re-acquired
   after more than ``confirm_time / 2`` unseen shows its motion anew from there (a pillar at the
   edge of the sensor's reach, seen again from another side, jumps without moving); a track seen
   at the previous update is re-acquired only when that update is more than ``confirm_time`` old
   (a late service that steps on its robots' latest reports only, 0.3 s apart, must still see a
   robot coming at it move; a stream that stopped for longer is a gap). A track turns
   *static* again once it has stayed below ``static_speed`` for ``release_time``. A track whose
   radius exceeds ``max_mover_extent`` [m] is a structure (a wall the map does not have, seen from
   another side as the robot moves) and is never moving.

Choices: an update is one numba kernel (:func:`_update`) over all returns and tracks (the
cluster statistics and fits, claims of merged clusters, the assignment,
:func:`service.core.assignment.assign`: scipy's, ported; the Kalman prediction and updates, the
hysteresis), no Python per track or cluster (``tests/test_tracking_reference.py`` holds it to
the earlier numpy version's outputs); ids are integers counting up from 0 per tracker; a
track's ``radius`` is the largest extent of its last ``extent_memory`` clusters (a mover seen
from one side shows a smaller arc than it is).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np
from numba import njit

from .assignment import assign
from .errors import InvalidOptions
from .options import check_numbers

_NO_MATCH = 1e9  # cost of a gated-out pair (the assignment needs finite costs)


@dataclass(frozen=True)
class TrackerOptions:
    """Options of :class:`Tracker` (see the module docstring for how they act).

    cluster_gap [m]: returns whose circles come this close join one cluster.
    gate [m]: largest distance between a track's predicted position and a cluster's centroid
        for them to match (grown by the track's speed times its time unseen, at most twice).
    position_std [m]: noise of a cluster centroid; velocity_std [m/s]: of a reported velocity.
    acceleration_std [m/s^2]: the process noise (how fast a tracked velocity may change).
        0.2 with ``position_std`` 0.02 m: on ``bench tracking`` the velocity error after 1 s at
        constant speed fell from p90 0.135 m/s (0.5 and 0.04 m) to 0.077 m/s, the errors being
        episodes where the centre measured from a changing or partly hidden arc wanders, which
        the stiffer filter follows less; a mover turning round (a pacer) still converges
        within the second the bench allows, and no static track turned moving.
    initial_speed_std [m/s]: velocity uncertainty of a new track without a reported velocity.
    velocity_gate: squared Mahalanobis distance beyond which a reported velocity is left out
        (9.21: the 99 % quantile of chi-square with 2 degrees of freedom).
    moving_speed / static_speed [m/s]: the hysteresis thresholds; confirm_time / release_time
        [s]: how long a speed must stay beyond them before the class changes; moving_distance
        [m]: how far a track must have gone to turn moving.
    max_mover_extent [m]: a cluster with a larger extent radius is a structure, never moving.
    fit_returns: the fewest returns a circle is fitted to; fit_depth [m]: the least depth.
    expire_after [s]: a track unseen this long is dropped.
    extent_memory: clusters over which a track's radius is the largest extent.
    """

    cluster_gap: float = 0.25
    gate: float = 0.6
    position_std: float = 0.02
    velocity_std: float = 0.15
    acceleration_std: float = 0.2
    initial_speed_std: float = 1.0
    velocity_gate: float = 9.21
    moving_speed: float = 0.2
    static_speed: float = 0.1
    confirm_time: float = 0.5
    moving_distance: float = 0.3
    release_time: float = 1.0
    max_mover_extent: float = 0.75
    fit_returns: int = 4
    fit_depth: float = 0.03
    expire_after: float = 1.0
    extent_memory: int = 10

    def __post_init__(self) -> None:
        counts = ("extent_memory", "fit_returns")
        check_numbers(self, positive=[f.name for f in fields(self) if f.name not in counts],
                      counts=counts)
        if not self.static_speed < self.moving_speed:
            raise InvalidOptions(f"static_speed ({self.static_speed} m/s) must be below "
                                 f"moving_speed ({self.moving_speed} m/s)",
                                 field="static_speed", value=self.static_speed)


@dataclass(frozen=True)
class Clusters:
    """The clusters of one report: ``label`` ``(N,)`` of every return, and per cluster its
    measured position ``centroid`` ``(K, 2)`` [m] (the fitted centre where ``fitted``),
    ``extent`` ``(K,)`` [m] and mean ``velocity`` ``(K, 2)`` [m/s]."""

    label: np.ndarray
    centroid: np.ndarray
    extent: np.ndarray
    velocity: np.ndarray
    fitted: np.ndarray


def cluster(returns: np.ndarray, gap: float, max_radius: float = math.inf,
            fit_returns: int = 4, fit_depth: float = 0.03) -> Clusters:
    """Cluster ``returns`` ``(N, 5)`` (``x, y, radius, vx, vy``) as the module docstring says
    (circles of at most ``max_radius`` [m] fitted to at least ``fit_returns`` returns at least
    ``fit_depth`` [m] deep)."""
    n = len(returns)
    if n == 0:
        return Clusters(np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros(0),
                        np.zeros((0, 2)), np.zeros(0, dtype=bool))
    x, y = np.ascontiguousarray(returns[:, 0]), np.ascontiguousarray(returns[:, 1])
    r = np.ascontiguousarray(returns[:, 2])
    k, label = _components(x, y, r, gap, gap + 2.0 * float(r.max()))
    centroid, extent, velocity, fitted = _cluster_stats(
        x, y, r, np.ascontiguousarray(returns[:, 3]), np.ascontiguousarray(returns[:, 4]), label,
        k, max_radius, fit_returns, fit_depth)
    return Clusters(label, centroid, extent, velocity, fitted)


@njit(cache=True)
def _cluster_stats(x: np.ndarray, y: np.ndarray, r: np.ndarray, vx: np.ndarray, vy: np.ndarray,
                   label: np.ndarray, k: int, max_radius: float, fewest: int, depth: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per cluster of the ``label``ed returns its measured position ``(k, 2)``, extent
    ``(k,)``, mean velocity ``(k, 2)`` and whether a circle was fitted (:func:`cluster`), in one
    pass over the returns for each sum (accumulated in the returns' order: the same sums as
    ``np.bincount``). Kasa's fit per cluster of the points relative to their cluster's centroid
    minimises ``sum (x^2 + y^2 + a x + b y + c)^2``; with centred points the normal equations
    are ``[[Sxx Sxy 0] [Sxy Syy 0] [0 0 n]] (a b c) = -(Sxz, Syz, Sz)``; the fit is rejected
    where it is not a small circle seen well (module docstring)."""
    n = x.size
    count = np.zeros(k)
    sums = np.zeros((k, 4))  # x, y, vx, vy
    for i in range(n):
        c = label[i]
        count[c] += 1.0
        sums[c, 0] += x[i]
        sums[c, 1] += y[i]
        sums[c, 2] += vx[i]
        sums[c, 3] += vy[i]
    centroid = np.empty((k, 2))
    velocity = np.empty((k, 2))
    for c in range(k):
        centroid[c, 0], centroid[c, 1] = sums[c, 0] / count[c], sums[c, 1] / count[c]
        velocity[c, 0], velocity[c, 1] = sums[c, 2] / count[c], sums[c, 3] / count[c]
    extent = np.full(k, -np.inf)
    moments = np.zeros((k, 6))  # Sxx, Syy, Sxy, Sxz, Syz, Sz
    for i in range(n):
        c = label[i]
        px, py = x[i] - centroid[c, 0], y[i] - centroid[c, 1]
        extent[c] = max(extent[c], math.hypot(px, py) + r[i])
        z = px * px + py * py
        moments[c, 0] += px * px
        moments[c, 1] += py * py
        moments[c, 2] += px * py
        moments[c, 3] += px * z
        moments[c, 4] += py * z
        moments[c, 5] += z
    fitted = np.zeros(k, dtype=np.bool_)
    for c in range(k):
        sxx, syy, sxy, sxz, syz, sz = moments[c]
        det = sxx * syy - sxy * sxy
        trace = sxx + syy
        minor = 0.5 * (trace - math.sqrt(max(trace * trace - 4.0 * det, 0.0)))  # eigenvalue
        if count[c] < fewest or minor < depth * depth * count[c] or not det > 0:
            continue
        a = -(syy * sxz - sxy * syz) / det
        b = -(sxx * syz - sxy * sxz) / det
        q = 0.25 * (a * a + b * b) + sz / count[c]
        if not q >= 0.0:
            continue
        radius = math.sqrt(q)
        if not (math.isfinite(radius) and radius <= max_radius):
            continue
        fitted[c] = True
        centroid[c, 0] += -0.5 * a
        centroid[c, 1] += -0.5 * b
        extent[c] = radius
    return centroid, extent, velocity, fitted


@njit(cache=True)
def _components(x: np.ndarray, y: np.ndarray, r: np.ndarray, gap: float,
                reach: float) -> tuple[int, np.ndarray]:
    """Connected components of the circles ``(x, y, r)`` joined where their surfaces come
    within ``gap`` [m] (``reach``: the largest centre distance that can, the cell size of the
    grid hash that finds the pairs; union-find with path halving): their number and each
    circle's label, numbered in order of first circle."""
    n = x.size
    cx = np.floor((x - x.min()) / reach).astype(np.int64)
    cy = np.floor((y - y.min()) / reach).astype(np.int64)
    rows = cy.max() + 3
    key = (cx + 1) * rows + cy + 1
    order = np.argsort(key)
    sorted_key = key[order]
    parent = np.arange(n)
    for a in range(n):
        for dx in (-1, 0, 1):  # the three cells of a column are consecutive keys
            cell = key[a] + dx * rows
            lo = np.searchsorted(sorted_key, cell - 1)
            hi = np.searchsorted(sorted_key, cell + 1, side="right")
            for s in range(lo, hi):
                b = order[s]
                if b <= a or math.hypot(x[a] - x[b], y[a] - y[b]) - r[a] - r[b] > gap:
                    continue
                u, v = a, b
                while parent[u] != u:
                    parent[u] = parent[parent[u]]
                    u = parent[u]
                while parent[v] != v:
                    parent[v] = parent[parent[v]]
                    v = parent[v]
                if u != v:
                    parent[max(u, v)] = min(u, v)
    label = np.empty(n, dtype=np.int64)
    k = 0
    for v in range(n):
        root = v
        while parent[root] != root:
            root = parent[root]
        if root == v:
            label[v] = k
            k += 1
        else:
            label[v] = label[root]
    return k, label


@dataclass(frozen=True)
class Tracks:
    """The tracks after an update, at the report's time ``t`` [s]: ``id`` ``(M,)``, estimated
    ``position`` ``(M, 2)`` [m] and ``velocity`` ``(M, 2)`` [m/s], ``speed_std`` ``(M,)`` [m/s],
    ``radius`` ``(M,)`` [m], ``moving`` ``(M,)``, ``seen`` ``(M,)`` (time last matched [s]) and,
    per return of the report, the index into these arrays of its track (``track_of``)."""

    t: float
    id: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    speed_std: np.ndarray
    radius: np.ndarray
    moving: np.ndarray
    seen: np.ndarray
    track_of: np.ndarray

    def __len__(self) -> int:
        return len(self.id)

    def circles_at(self, t: float, grow: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """``(M, 5)`` ``x, y, radius + grow, vx, vy`` of every track predicted to ``t`` [s],
        and the moving tracks' rows of it (one kernel, :func:`_circles`)."""
        return _circles(self.position, self.velocity, self.radius, self.moving, t - self.t,
                        grow)


@njit(cache=True)
def _circles(position: np.ndarray, velocity: np.ndarray, radius: np.ndarray,
             moving: np.ndarray, dt: float, grow: float) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`Tracks.circles_at`: each track moved ``dt`` [s] at its velocity."""
    every = np.empty((position.shape[0], 5))
    moved = np.empty((int(moving.sum()), 5))
    row = 0
    for i in range(position.shape[0]):
        every[i, 0] = position[i, 0] + velocity[i, 0] * dt
        every[i, 1] = position[i, 1] + velocity[i, 1] * dt
        every[i, 2] = radius[i] + grow
        every[i, 3], every[i, 4] = velocity[i, 0], velocity[i, 1]
        if moving[i]:
            moved[row] = every[i]
            row += 1
    return every, moved


def _q(dt: float, sigma: float) -> np.ndarray:
    """Process noise ``(4, 4)`` of white acceleration ``sigma`` over ``dt`` (state x, y, vx,
    vy)."""
    a, b, c = dt ** 4 / 4.0, dt ** 3 / 2.0, dt ** 2
    q = np.array([[a, 0, b, 0], [0, a, 0, b], [b, 0, c, 0], [0, b, 0, c]])
    return np.asarray(q * sigma * sigma)


@njit(cache=True)
def _correct_states(x: np.ndarray, p: np.ndarray, z: np.ndarray, var: np.ndarray,
                    velocity_var: float) -> tuple[np.ndarray, np.ndarray]:
    """The Kalman update of the states ``x`` ``(k, 4)`` and covariances ``p`` ``(k, 4, 4)``
    (in place, returned) with full-state measurements ``z`` ``(k, 4)`` (positions of variances
    ``var`` ``(k,)`` [m^2], velocities of ``velocity_var`` [m^2/s^2]): ``H = I``, the gain
    ``P S^-1`` is ``solve(S, P)^T`` (both symmetric)."""
    for k in range(x.shape[0]):
        s = p[k].copy()
        s[0, 0] += var[k]
        s[1, 1] += var[k]
        s[2, 2] += velocity_var
        s[3, 3] += velocity_var
        gain = np.linalg.solve(s, p[k]).T.copy()
        e = z[k] - x[k]
        x[k] += gain @ e
        p[k] -= gain @ p[k]
    return x, p


@njit(cache=True)
def _classify_tracks(x: np.ndarray, p: np.ndarray, radius: np.ndarray, moving: np.ndarray,
                     since: np.ndarray, anchor: np.ndarray, z: np.ndarray, matched: np.ndarray,
                     t: float, moving_speed: float, static_speed: float, confirm_time: float,
                     release_time: float, moving_distance: float, max_extent: float) -> None:
    """:meth:`Tracker._classify` per track, in place on ``moving``, ``since`` and ``anchor``
    (the states ``x``, covariances ``p``, radii, last measured positions ``z``)."""
    for k in range(x.shape[0]):
        speed = math.hypot(x[k, 2], x[k, 3])
        std = math.sqrt(max(0.5 * (p[k, 2, 2] + p[k, 3, 3]), 0.0))
        wide = radius[k] > max_extent
        fast = speed > moving_speed and speed > 2.0 * std and not wide and matched[k]
        slow = speed < static_speed or wide
        if (not slow) if moving[k] else (not fast):  # still on the side of the class
            since[k] = t
        held = t - since[k]
        if not moving[k] and not fast:
            anchor[k, 0], anchor[k, 1] = z[k, 0], z[k, 1]
        travelled = ((z[k, 0] - anchor[k, 0]) * x[k, 2] + (z[k, 1] - anchor[k, 1]) * x[k, 3]) \
            / max(speed, 1e-9)  # measured, along the estimated velocity
        was = moving[k]
        if was:
            now = not (slow and held >= release_time)
        else:
            now = fast and held >= confirm_time and travelled >= moving_distance
        moving[k] = now and not wide
        if was and not moving[k]:
            anchor[k, 0], anchor[k, 1] = z[k, 0], z[k, 1]


@njit(cache=True)
def _claims(tx: np.ndarray, ty: np.ndarray, reach: np.ndarray, x: np.ndarray, y: np.ndarray,
            r: np.ndarray, label: np.ndarray) -> np.ndarray:
    """The cluster each track at ``(tx, ty)`` claims (``-1``: none): the ``label`` of the
    return ``(x, y, r)`` nearest to it (the first of equals), when that return's circle comes
    within the track's ``reach`` [m]."""
    claim = np.full(tx.size, -1, dtype=np.int64)
    for i in range(tx.size):
        best, nearest = math.inf, 0
        for j in range(x.size):
            d = math.hypot(tx[i] - x[j], ty[i] - y[j])
            if d < best:
                best, nearest = d, j
        if best - r[nearest] <= reach[i]:
            claim[i] = label[nearest]
    return claim


@njit(cache=True)
def _predict_states(x: np.ndarray, p: np.ndarray, dt: float, q: np.ndarray) -> None:
    """The constant-velocity prediction over ``dt`` [s], in place: ``x = F x``,
    ``P = F P F^T + q`` with ``F = [[I, dt I], [0, I]]``."""
    for k in range(x.shape[0]):
        x[k, 0] += dt * x[k, 2]
        x[k, 1] += dt * x[k, 3]
        for i in range(2):  # F P: rows 0, 1 gain dt times rows 2, 3
            for j in range(4):
                p[k, i, j] += dt * p[k, i + 2, j]
        for j in range(2):  # (F P) F^T: columns 0, 1 gain dt times columns 2, 3
            for i in range(4):
                p[k, i, j] += dt * p[k, i, j + 2]
        for i in range(4):
            for j in range(4):
                p[k, i, j] += q[i, j]


@njit(cache=True)
def _correct_positions(x: np.ndarray, p: np.ndarray, z: np.ndarray, var: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The Kalman update of the states ``x`` ``(k, 4)`` and covariances ``p`` ``(k, 4, 4)``
    (updated in place and returned) with the positions ``z`` ``(k, 2)`` of variances ``var``
    ``(k,)`` [m^2]: ``H = [I 0]``, so ``S`` is the 2 x 2 corner of ``P`` plus ``R``, inverted in
    closed form, and the gain is ``P H^T S^-1``."""
    for k in range(x.shape[0]):
        s00, s01 = p[k, 0, 0] + var[k], p[k, 0, 1]
        s10, s11 = p[k, 1, 0], p[k, 1, 1] + var[k]
        det = s00 * s11 - s01 * s10
        i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
        e0, e1 = z[k, 0] - x[k, 0], z[k, 1] - x[k, 1]
        gain = np.empty((4, 2))
        for i in range(4):
            gain[i, 0] = p[k, i, 0] * i00 + p[k, i, 1] * i10
            gain[i, 1] = p[k, i, 0] * i01 + p[k, i, 1] * i11
        top = p[k, :2, :].copy()
        for i in range(4):
            x[k, i] += gain[i, 0] * e0 + gain[i, 1] * e1
            for j in range(4):
                p[k, i, j] -= gain[i, 0] * top[0, j] + gain[i, 1] * top[1, j]
    return x, p


@njit(cache=True)
def _update(returns: np.ndarray, t: float, previous: float, dt: float, q: np.ndarray,
            state: tuple[np.ndarray, ...], next_id: int, params: tuple[float, ...],
            fit_returns: int) -> tuple[tuple[np.ndarray, ...], int, np.ndarray]:
    """:meth:`Tracker.update` in one kernel (module docstring, steps 1-4): the tracker's
    ``state`` (its arrays, in :meth:`Tracker._state`'s order, updated in place where the
    tracks stay) after the report ``returns`` ``(N, 5)`` at ``t`` [s] (``previous``: the
    previous report's time, ``dt`` [s] since it, ``q`` the process noise over ``dt``), the next
    id and each return's track. The numpy version's operations per track and cluster, in its
    order (the Kalman updates of the tracks that take a reported velocity and of those that do
    not are the same kernels on the same gathered rows)."""
    ids, x, p, xp, pp, extents, moving, since, anchor, z, seen, fitted, ever = state
    (gap, gate, position_var, velocity_var, initial_var, velocity_gate, moving_speed,
     static_speed, confirm_time, moving_distance, release_time, max_extent, fit_depth,
     expire_after) = params
    m, n = ids.size, returns.shape[0]
    if dt != 0.0 and m > 0:
        _predict_states(x, p, dt, q)
        _predict_states(xp, pp, dt, q)
    rx, ry, rr = returns[:, 0].copy(), returns[:, 1].copy(), returns[:, 2].copy()
    k = 0
    label = np.zeros(n, dtype=np.int64)
    centroid, extent = np.zeros((0, 2)), np.zeros(0)
    velocity, cfit = np.zeros((0, 2)), np.zeros(0, dtype=np.bool_)
    if n > 0:
        k, label = _components(rx, ry, rr, gap, gap + 2.0 * rr.max())
        centroid, extent, velocity, cfit = _cluster_stats(
            rx, ry, rr, returns[:, 3].copy(), returns[:, 4].copy(), label, k, max_extent,
            fit_returns, fit_depth)
    has_velocity = False
    for i in range(n):
        if returns[i, 3] != 0.0 or returns[i, 4] != 0.0:
            has_velocity = True
            break
    # merged clusters: claimed by two tracks or more (their tracks coast)
    merged = np.zeros(k, dtype=np.bool_)
    claim = np.full(m, -1, dtype=np.int64)
    radius = np.empty(m)
    for i in range(m):
        radius[i] = extents[i].max()
    if m > 0 and n > 0:
        claim = _claims(x[:, 0].copy(), x[:, 1].copy(), radius + gap, rx, ry, rr, label)
        claims = np.zeros(k, dtype=np.int64)
        for i in range(m):
            if claim[i] >= 0:
                claims[claim[i]] += 1
        merged = claims >= 2
    coasting = np.zeros(m, dtype=np.bool_)
    for i in range(m):
        coasting[i] = claim[i] >= 0 and merged[claim[i]]
    # association: the gated minimal-sum assignment
    rows, cols = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if m > 0 and k > 0:
        d = np.empty((m, k))
        for i in range(m):
            reach = gate + min(np.hypot(x[i, 2], x[i, 3]) * (t - seen[i]), gate)
            for c in range(k):
                dist = np.hypot(x[i, 0] - centroid[c, 0], x[i, 1] - centroid[c, 1])
                d[i, c] = dist if dist <= reach and not merged[c] and not coasting[i] \
                    else _NO_MATCH
        pair_rows, pair_cols = assign(d)
        ok = np.zeros(pair_rows.size, dtype=np.bool_)
        for s in range(pair_rows.size):
            ok[s] = d[pair_rows[s], pair_cols[s]] < _NO_MATCH
        rows, cols = pair_rows[ok], pair_cols[ok]
    # the first fit after centroids: moved to the fitted centre (static ones start over)
    for s in range(rows.size):
        r, c = rows[s], cols[s]
        if ever[r] or not cfit[c]:
            continue
        anchor[r, 0] += centroid[c, 0] - z[r, 0]
        anchor[r, 1] += centroid[c, 1] - z[r, 1]
        z[r, 0], z[r, 1] = centroid[c, 0], centroid[c, 1]
        speed = np.hypot(x[r, 2], x[r, 3])
        x[r, 0], x[r, 1] = centroid[c, 0], centroid[c, 1]
        xp[r, 0], xp[r, 1] = centroid[c, 0], centroid[c, 1]
        if not moving[r] and speed <= moving_speed:
            for f in (x, xp):
                f[r, 2], f[r, 3] = 0.0, 0.0
            for cov in (p, pp):
                cov[r] = 0.0
                cov[r, 0, 0], cov[r, 1, 1] = position_var, position_var
                cov[r, 2, 2], cov[r, 3, 3] = initial_var, initial_var
            since[r] = t
            anchor[r, 0], anchor[r, 1] = centroid[c, 0], centroid[c, 1]
    # the measurements' variances; which reported velocities the positions-only filter passes
    h = rows.size
    agree = np.zeros(h, dtype=np.bool_)
    var = np.empty(h)
    for s in range(h):
        r, c = rows[s], cols[s]
        if has_velocity:
            e0, e1 = velocity[c, 0] - xp[r, 2], velocity[c, 1] - xp[r, 3]
            s00, s01 = pp[r, 2, 2] + velocity_var, pp[r, 2, 3] + 0.0
            s10, s11 = pp[r, 3, 2] + 0.0, pp[r, 3, 3] + velocity_var
            det = s00 * s11 - s01 * s10
            agree[s] = (e0 * (s11 * e0 - s01 * e1) + e1 * (s00 * e1 - s10 * e0)) / det \
                <= velocity_gate
        change = extent[c] - extents[r, -1]
        var[s] = position_var + change * change
        if not cfit[c]:
            hidden = max(radius[r] - extent[c], 0.0)
            side = 0.5 * radius[r]
            var[s] += hidden * hidden + (side * side if ever[r] else 0.0)
        ever[r] = ever[r] or cfit[c]
        fitted[r] = cfit[c]
    for with_velocity in (True, False):
        use = agree if with_velocity else ~agree
        some_rows, some_cols = rows[use], cols[use]
        zs = np.empty((some_rows.size, 4))
        for s in range(some_rows.size):
            zs[s, 0], zs[s, 1] = centroid[some_cols[s], 0], centroid[some_cols[s], 1]
            zs[s, 2], zs[s, 3] = velocity[some_cols[s], 0], velocity[some_cols[s], 1]
        xs, ps = x[some_rows], p[some_rows]
        if with_velocity:
            _correct_states(xs, ps, zs, var[use], velocity_var)
        else:
            _correct_positions(xs, ps, zs[:, :2].copy(), var[use])
        x[some_rows], p[some_rows] = xs, ps
    zs = np.empty((h, 2))
    for s in range(h):
        zs[s, 0], zs[s, 1] = centroid[cols[s], 0], centroid[cols[s], 1]
    xs, ps = xp[rows], pp[rows]
    _correct_positions(xs, ps, zs, var)
    xp[rows], pp[rows] = xs, ps
    for s in range(h):
        r, c = rows[s], cols[s]
        extents[r, :-1] = extents[r, 1:].copy()
        extents[r, -1] = extent[c]
        if not moving[r] and t - seen[r] > (0.5 if seen[r] < previous else 1.0) * confirm_time:
            since[r] = t  # re-acquired after a gap: its motion must show anew
            anchor[r, 0], anchor[r, 1] = centroid[c, 0], centroid[c, 1]
        seen[r] = t
        z[r, 0], z[r, 1] = centroid[c, 0], centroid[c, 1]
    for i in range(m):
        if coasting[i]:
            seen[i] = t
    # new tracks: the clusters neither merged nor matched
    free = ~merged
    free[cols] = False
    new = np.flatnonzero(free)
    b, total = new.size, m + new.size
    track_of_cluster = np.full(k, -1, dtype=np.int64)
    track_of_cluster[cols] = rows
    track_of_cluster[new] = m + np.arange(b)
    if b > 0:
        ids = np.concatenate((ids, next_id + np.arange(b)))
        next_id += b
        x, p, xp, pp = _grown(x, b), _grown(p, b), _grown(xp, b), _grown(pp, b)
        extents, anchor, z = _grown(extents, b), _grown(anchor, b), _grown(z, b)
        moving, since, seen = _grown(moving, b), _grown(since, b), _grown(seen, b)
        fitted, ever = _grown(fitted, b), _grown(ever, b)
        speed_var = velocity_var if has_velocity else initial_var
        for s in range(b):
            i, c = m + s, new[s]
            x[i, 0], x[i, 1] = centroid[c, 0], centroid[c, 1]
            x[i, 2], x[i, 3] = (velocity[c, 0], velocity[c, 1]) if has_velocity else (0.0, 0.0)
            xp[i, 0], xp[i, 1], xp[i, 2], xp[i, 3] = centroid[c, 0], centroid[c, 1], 0.0, 0.0
            p[i], pp[i] = 0.0, 0.0
            p[i, 0, 0], p[i, 1, 1], p[i, 2, 2], p[i, 3, 3] = \
                position_var, position_var, speed_var, speed_var
            pp[i, 0, 0], pp[i, 1, 1], pp[i, 2, 2], pp[i, 3, 3] = \
                position_var, position_var, initial_var, initial_var
            extents[i] = 0.0
            extents[i, -1] = extent[c]
            moving[i], since[i], seen[i] = False, t, t
            anchor[i, 0], anchor[i, 1] = centroid[c, 0], centroid[c, 1]
            z[i, 0], z[i, 1] = centroid[c, 0], centroid[c, 1]
            fitted[i], ever[i] = cfit[c], cfit[c]
    matched = np.zeros(total, dtype=np.bool_)
    matched[rows] = True
    matched[m:] = True  # the new tracks: measured now
    widest = np.empty(total)
    for i in range(total):
        widest[i] = extents[i].max()
    _classify_tracks(x, p, widest, moving, since, anchor, z, matched, t, moving_speed,
                     static_speed, confirm_time, release_time, moving_distance, max_extent)
    track_of = track_of_cluster[label]
    for i in range(n):  # each return of a merged cluster to the nearest track claiming it
        if not merged[label[i]]:
            continue
        best, nearest = np.inf, -1
        for j in range(m):
            if claim[j] < 0:
                continue
            if nearest < 0:
                nearest = j  # argmin's first when none is nearer than infinity
            if claim[j] != label[i]:
                continue
            dist = np.hypot(returns[i, 0] - x[j, 0], returns[i, 1] - x[j, 1])
            if dist < best:
                best, nearest = dist, j
        track_of[i] = nearest
    keep = t - seen <= expire_after
    if not keep.all():
        index = np.cumsum(keep) - 1
        for i in range(n):
            track_of[i] = index[track_of[i]]
        ids, x, p, xp, pp = ids[keep], x[keep], p[keep], xp[keep], pp[keep]
        extents, moving, since, seen = extents[keep], moving[keep], since[keep], seen[keep]
        anchor, z, fitted, ever = anchor[keep], z[keep], fitted[keep], ever[keep]
    return (ids, x, p, xp, pp, extents, moving, since, anchor, z, seen, fitted, ever), \
        next_id, track_of


@njit(cache=True)
def _grown(a: np.ndarray, extra: int) -> np.ndarray:
    """``a`` with ``extra`` rows more (left as they come) at its end."""
    out = np.empty((a.shape[0] + extra, *a.shape[1:]), dtype=a.dtype)
    out[:a.shape[0]] = a
    return out


class Tracker:
    """Tracks the obstacles of successive reports (module docstring); one per obstacle stream."""

    def __init__(self, options: TrackerOptions | None = None) -> None:
        self.options = o = options or TrackerOptions()
        self._params = tuple(float(v) for v in (
            o.cluster_gap, o.gate, o.position_std ** 2, o.velocity_std ** 2,
            o.initial_speed_std ** 2, o.velocity_gate, o.moving_speed, o.static_speed,
            o.confirm_time, o.moving_distance, o.release_time, o.max_mover_extent, o.fit_depth,
            o.expire_after))  # floats (one compiled kernel whatever the options' types)
        self._next_id = 0
        self._t: float | None = None
        self._state: tuple[np.ndarray, ...] = (
            np.zeros(0, dtype=np.int64),  # id
            np.zeros((0, 4)), np.zeros((0, 4, 4)),  # the filter's states and covariances
            np.zeros((0, 4)), np.zeros((0, 4, 4)),  # the positions-only filter's (the check
            np.zeros((0, o.extent_memory)),  # of reported velocities); the last extents
            np.zeros(0, dtype=bool),  # moving
            np.zeros(0),  # since: when the speed last crossed to the other side of the class
            np.zeros((0, 2)),  # anchor: a static track's measured position when last slow
            np.zeros((0, 2)),  # each track's last measured position
            np.zeros(0),  # seen: the time last matched
            np.zeros(0, dtype=bool),  # whether the last measurement was a fitted centre
            np.zeros(0, dtype=bool),  # whether any was
        )
        self.tracks = self._tracks(np.zeros(0, dtype=np.int64))

    def update(self, returns: np.ndarray, t: float) -> Tracks:
        """Take the report ``returns`` ``(N, 5)`` (``x, y, radius, vx, vy`` [m, m/s], finite)
        sensed at ``t`` [s] (not before the previous report's time) and return the tracks
        (one kernel, :func:`_update`)."""
        returns = np.ascontiguousarray(np.asarray(returns, dtype=float).reshape(-1, 5))
        if len(returns) == 0 and len(self._state[0]) == 0:  # nothing seen, nothing tracked:
            self._t = t  # the same (empty) tracks at the new time
            self.tracks = replace(self.tracks, t=t)
            return self.tracks
        previous = -math.inf if self._t is None else self._t
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t
        q = _q(dt, self.options.acceleration_std) if dt else np.zeros((4, 4))
        self._state, self._next_id, track_of = _update(
            returns, float(t), float(previous), float(dt), q, self._state, self._next_id,
            self._params, int(self.options.fit_returns))
        self.tracks = self._tracks(track_of)
        return self.tracks

    def _tracks(self, track_of: np.ndarray) -> Tracks:
        ids, x, p, _, _, extents, moving, _, _, _, seen, _, _ = self._state
        std = np.sqrt(np.maximum(0.5 * (p[:, 2, 2] + p[:, 3, 3]), 0.0))
        return Tracks(t=-math.inf if self._t is None else self._t, id=ids.copy(),
                      position=x[:, :2].copy(), velocity=x[:, 2:].copy(), speed_std=std,
                      radius=extents.max(axis=1), moving=moving.copy(), seen=seen.copy(),
                      track_of=track_of)
