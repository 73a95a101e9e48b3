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
   tracks by the smallest total centroid distance (``scipy.optimize.linear_sum_assignment``), a
   pair farther apart than ``gate`` [m] (plus the distance the track's speed covers since it was
   last seen, at most ``gate`` more) being no match. An unmatched cluster starts a track; an
   unmatched track coasts on its prediction and is dropped after ``expire_after`` [s] unseen. Two
   tracks whose predictions both fall on one cluster (two movers passing close, a mover by a box)
   are merged there: neither takes that cluster's centroid, which is neither's, both coast through
   it (counted as seen) and each of its returns belongs to the nearer one.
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

Choices: the loops over returns and tracks (cluster statistics and fits, claims of merged
clusters, the Kalman prediction and updates, the hysteresis) are numba kernels, the rest numpy
over all tracks at once (``tests/test_tracking_reference.py`` holds them to the earlier numpy
version's outputs); ids are integers counting up from 0 per tracker; a track's ``radius`` is
the largest extent of its last ``extent_memory`` clusters (a mover seen from one side shows a
smaller arc than it is).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np
from numba import njit
from scipy.optimize import linear_sum_assignment

from .errors import InvalidOptions
from .options import check_numbers

_NO_MATCH = 1e9  # cost of a gated-out pair (linear_sum_assignment needs finite costs)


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

    def circles_at(self, t: float, moving_only: bool = True) -> np.ndarray:
        """``(K, 5)`` ``x, y, radius, vx, vy`` of the (moving) tracks predicted to ``t`` [s]."""
        keep = self.moving if moving_only else np.ones(len(self), dtype=bool)
        p = self.position[keep] + self.velocity[keep] * (t - self.t)
        return np.column_stack([p, self.radius[keep], self.velocity[keep]])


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


class Tracker:
    """Tracks the obstacles of successive reports (module docstring); one per obstacle stream."""

    def __init__(self, options: TrackerOptions | None = None) -> None:
        self.options = o = options or TrackerOptions()
        self._next_id = 0
        self._t: float | None = None
        self._id = np.zeros(0, dtype=np.int64)
        self._x = np.zeros((0, 4))
        self._p = np.zeros((0, 4, 4))
        self._xp = np.zeros((0, 4))  # the positions-only filter (the check of reported velocities)
        self._pp = np.zeros((0, 4, 4))
        self._extents = np.zeros((0, o.extent_memory))
        self._moving = np.zeros(0, dtype=bool)
        self._since = np.zeros(0)  # when the speed last crossed to the other side of the class
        self._anchor = np.zeros((0, 2))  # a static track's measured position when last slow
        self._z = np.zeros((0, 2))  # each track's last measured position
        self._seen = np.zeros(0)
        self._fitted = np.zeros(0, dtype=bool)  # whether the last measurement was a fitted centre
        self._ever_fitted = np.zeros(0, dtype=bool)
        self.tracks = self._tracks(np.zeros(0, dtype=np.int64))

    def update(self, returns: np.ndarray, t: float) -> Tracks:
        """Take the report ``returns`` ``(N, 5)`` (``x, y, radius, vx, vy`` [m, m/s], finite)
        sensed at ``t`` [s] (not before the previous report's time) and return the tracks."""
        o = self.options
        returns = np.asarray(returns, dtype=float).reshape(-1, 5)
        if len(returns) == 0 and len(self._id) == 0:  # nothing seen, nothing tracked: the
            self._t = t  # same (empty) tracks at the new time, without the two dozen array
            self.tracks = replace(self.tracks, t=t)  # calls of the full update
            return self.tracks
        previous = -math.inf if self._t is None else self._t
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t
        self._predict(dt)
        c = cluster(returns, o.cluster_gap, o.max_mover_extent, o.fit_returns, o.fit_depth)
        has_velocity = bool(np.any(returns[:, 3:5] != 0.0))
        merged, claim = self._merges(returns, c)
        coasting = claim >= 0  # the tracks in a merged cluster
        coasting[coasting] = merged[claim[coasting]]
        rows, cols = self._associate(c.centroid, t, merged, coasting)
        better = ~self._ever_fitted[rows] & c.fitted[cols]  # the first fit after centroids
        self._reanchor(rows[better], c.centroid[cols[better]])
        agree = self._agrees(rows, c.velocity[cols]) if has_velocity else np.zeros(len(rows), bool)
        var = o.position_std ** 2 + (c.extent[cols] - self._extents[rows, -1]) ** 2
        radius = self._extents[rows].max(axis=1)
        unseen = np.maximum(radius - c.extent[cols], 0.0) ** 2 \
            + np.where(self._ever_fitted[rows], (0.5 * radius) ** 2, 0.0)
        var += np.where(c.fitted[cols], 0.0, unseen)
        self._ever_fitted[rows] |= c.fitted[cols]
        self._fitted[rows] = c.fitted[cols]
        for use, vel in ((agree, c.velocity[cols]), (~agree, None)):
            r = rows[use]
            self._x[r], self._p[r] = self._correct(self._x[r], self._p[r], c.centroid[cols[use]],
                                                   var[use], None if vel is None else vel[use])
        self._xp[rows], self._pp[rows] = self._correct(self._xp[rows], self._pp[rows],
                                                       c.centroid[cols], var, None)
        self._extents[rows] = np.column_stack([self._extents[rows, 1:], c.extent[cols]])
        missed = self._seen[rows] < previous  # missing from the previous update
        gap = ~self._moving[rows] & \
            (t - self._seen[rows] > np.where(missed, 0.5, 1.0) * o.confirm_time)
        self._since[rows[gap]] = t  # re-acquired after a gap: its motion must show anew
        self._anchor[rows[gap]] = c.centroid[cols[gap]]
        self._seen[rows] = t
        self._z[rows] = c.centroid[cols]
        self._seen[coasting] = t
        free = ~merged
        free[cols] = False
        new = np.flatnonzero(free)
        track_of_cluster = np.full(len(c.extent), -1, dtype=np.int64)
        track_of_cluster[cols] = rows
        track_of_cluster[new] = len(self._id) + np.arange(len(new))
        self._birth(c.centroid[new], c.velocity[new] if has_velocity else None, c.extent[new], t)
        self._fitted = np.concatenate([self._fitted, c.fitted[new]])
        self._ever_fitted = np.concatenate([self._ever_fitted, c.fitted[new]])
        matched = np.zeros(len(self._id), dtype=bool)
        matched[rows] = True
        matched[len(matched) - len(new):] = True  # the new tracks: measured now
        self._classify(t, matched)
        track_of = track_of_cluster[c.label]
        inside = merged[c.label]
        if inside.any():  # each return of a merged cluster to the nearest track claiming it
            mine = np.flatnonzero(claim >= 0)
            d = np.hypot(*(returns[inside, None, :2] - self._x[None, mine, :2]).transpose(2, 0, 1))
            d[claim[mine][None, :] != c.label[inside][:, None]] = np.inf
            track_of[inside] = mine[np.argmin(d, axis=1)]
        keep = t - self._seen <= o.expire_after
        if not keep.all():
            index = np.cumsum(keep) - 1
            track_of = index[track_of]
            self._drop(keep)
        self.tracks = self._tracks(track_of)
        return self.tracks

    # ------------------------------------------------------------ filter
    def _predict(self, dt: float) -> None:
        if dt == 0.0 or len(self._id) == 0:
            return
        q = _q(dt, self.options.acceleration_std)
        for x, p in ((self._x, self._p), (self._xp, self._pp)):
            _predict_states(x, p, dt, q)

    def _merges(self, returns: np.ndarray, c: Clusters) -> tuple[np.ndarray, np.ndarray]:
        """Which clusters ``(K,)`` are merged (claimed by two tracks or more), and the cluster
        each track claims ``(M,)`` (``-1``: none): the one of the return nearest to its
        predicted position, when that return is within the track's radius plus
        ``cluster_gap``."""
        merged = np.zeros(len(c.extent), dtype=bool)
        claim = np.full(len(self._id), -1, dtype=np.int64)
        if len(self._id) == 0 or len(returns) == 0:
            return merged, claim
        claim = _claims(np.ascontiguousarray(self._x[:, 0]), np.ascontiguousarray(self._x[:, 1]),
                        self._extents.max(axis=1) + self.options.cluster_gap,
                        np.ascontiguousarray(returns[:, 0]), np.ascontiguousarray(returns[:, 1]),
                        np.ascontiguousarray(returns[:, 2]), c.label)
        merged = np.bincount(claim[claim >= 0], minlength=len(c.extent)) >= 2
        return merged, claim

    def _associate(self, centroid: np.ndarray, t: float, merged: np.ndarray,
                   coasting: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Matched track rows and cluster columns (gated minimal-sum assignment); the
        ``merged`` clusters and the ``coasting`` tracks that claim them are left out."""
        if len(self._id) == 0 or len(centroid) == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        d = np.hypot(self._x[:, None, 0] - centroid[None, :, 0],
                     self._x[:, None, 1] - centroid[None, :, 1])
        speed = np.hypot(self._x[:, 2], self._x[:, 3])
        base = self.options.gate
        gate = base + np.minimum(speed * (t - self._seen), base)
        d = np.where(d <= gate[:, None], d, _NO_MATCH)
        d[:, merged] = _NO_MATCH
        d[coasting] = _NO_MATCH
        rows, cols = linear_sum_assignment(d)
        ok = d[rows, cols] < _NO_MATCH
        return rows[ok], cols[ok]

    def _reanchor(self, rows: np.ndarray, z: np.ndarray) -> None:
        """Move the tracks ``rows`` to the positions ``z`` ``(k, 2)`` (a measurement that
        changed kind, see the module docstring); the static ones start their velocity over."""
        if len(rows) == 0:
            return
        o = self.options
        self._anchor[rows] += z - self._z[rows]  # the change of kind is no travel
        self._z[rows] = z
        speed = np.hypot(self._x[rows, 2], self._x[rows, 3])
        self._x[rows, :2] = z
        self._xp[rows, :2] = z
        restart = rows[~self._moving[rows] & (speed <= o.moving_speed)]
        p = np.diag([o.position_std ** 2] * 2 + [o.initial_speed_std ** 2] * 2)
        for x, cov in ((self._x, self._p), (self._xp, self._pp)):
            x[restart, 2:] = 0.0
            cov[restart] = p
        self._since[restart] = self._t
        self._anchor[restart] = z[~self._moving[rows] & (speed <= o.moving_speed)]

    def _agrees(self, rows: np.ndarray, z_vel: np.ndarray) -> np.ndarray:
        """Whether each reported velocity passes the ``velocity_gate`` of its track's
        positions-only filter."""
        innovation = z_vel - self._xp[rows, 2:]
        s = self._pp[rows, 2:, 2:] + np.eye(2) * self.options.velocity_std ** 2
        det = s[:, 0, 0] * s[:, 1, 1] - s[:, 0, 1] * s[:, 1, 0]
        e0, e1 = innovation[:, 0], innovation[:, 1]  # S^-1 in closed form
        d2 = (e0 * (s[:, 1, 1] * e0 - s[:, 0, 1] * e1) + e1 * (s[:, 0, 0] * e1 - s[:, 1, 0] * e0)) \
            / det
        return np.asarray(d2 <= self.options.velocity_gate)

    def _correct(self, x: np.ndarray, p: np.ndarray, z_pos: np.ndarray, var: np.ndarray,
                 z_vel: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """The Kalman update of states ``x`` ``(k, 4)``, covariances ``p`` ``(k, 4, 4)`` with
        the positions ``z_pos`` of variances ``var`` ``(k,)`` [m^2] and, if given, the
        velocities ``z_vel``."""
        if len(x) == 0:
            return x, p
        o = self.options
        if z_vel is None:
            return _correct_positions(np.ascontiguousarray(x), np.ascontiguousarray(p),
                                      np.ascontiguousarray(z_pos), np.ascontiguousarray(var))
        return _correct_states(np.ascontiguousarray(x), np.ascontiguousarray(p),
                               np.column_stack([z_pos, z_vel]), np.ascontiguousarray(var),
                               o.velocity_std ** 2)

    def _birth(self, centroid: np.ndarray, velocity: np.ndarray | None, extent: np.ndarray,
               t: float) -> None:
        o = self.options
        k = len(centroid)
        if k == 0:
            return
        v = np.zeros((k, 2)) if velocity is None else velocity
        v_std = o.initial_speed_std if velocity is None else o.velocity_std
        p = np.diag([o.position_std ** 2] * 2 + [v_std ** 2] * 2)
        self._id = np.concatenate([self._id, self._next_id + np.arange(k)])
        self._next_id += k
        self._x = np.vstack([self._x, np.column_stack([centroid, v])])
        self._p = np.concatenate([self._p, np.broadcast_to(p, (k, 4, 4))])
        self._xp = np.vstack([self._xp, np.column_stack([centroid, np.zeros((k, 2))])])
        pp = np.diag([o.position_std ** 2] * 2 + [o.initial_speed_std ** 2] * 2)
        self._pp = np.concatenate([self._pp, np.broadcast_to(pp, (k, 4, 4))])
        extents = np.zeros((k, o.extent_memory))
        extents[:, -1] = extent
        self._extents = np.vstack([self._extents, extents])
        self._moving = np.concatenate([self._moving, np.zeros(k, dtype=bool)])
        self._since = np.concatenate([self._since, np.full(k, t)])
        self._anchor = np.vstack([self._anchor, centroid])
        self._z = np.vstack([self._z, centroid])
        self._seen = np.concatenate([self._seen, np.full(k, t)])

    def _classify(self, t: float, matched: np.ndarray) -> None:
        """The hysteresis of the module docstring, for every track; only a track ``matched``
        in this report can turn moving (a coasting one moves by its own estimate alone)."""
        o = self.options
        _classify_tracks(self._x, self._p, self._extents.max(axis=1), self._moving, self._since,
                         self._anchor, self._z, matched, t, o.moving_speed, o.static_speed,
                         o.confirm_time, o.release_time, o.moving_distance, o.max_mover_extent)

    def _drop(self, keep: np.ndarray) -> None:
        self._id, self._x, self._p = self._id[keep], self._x[keep], self._p[keep]
        self._xp, self._pp = self._xp[keep], self._pp[keep]
        self._extents, self._moving = self._extents[keep], self._moving[keep]
        self._since, self._seen = self._since[keep], self._seen[keep]
        self._anchor, self._z = self._anchor[keep], self._z[keep]
        self._fitted, self._ever_fitted = self._fitted[keep], self._ever_fitted[keep]

    def _tracks(self, track_of: np.ndarray) -> Tracks:
        std = np.sqrt(np.maximum(0.5 * (self._p[:, 2, 2] + self._p[:, 3, 3]), 0.0))
        return Tracks(t=-math.inf if self._t is None else self._t, id=self._id.copy(),
                      position=self._x[:, :2].copy(), velocity=self._x[:, 2:].copy(),
                      speed_std=std, radius=self._extents.max(axis=1), moving=self._moving.copy(),
                      seen=self._seen.copy(), track_of=track_of)
