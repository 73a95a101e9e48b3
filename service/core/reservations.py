"""Timed reservations along routes: each robot's timing along its own path, planned in priority
order against the space-time reservations of the robots before it.

The method, named here *timed reservations along routes*, follows

* prioritized planning (Erdmann & Lozano-Perez 1987; Silver 2005, cooperative A*): the robots
  plan one after another in a total priority order; each avoids the space-time reservations of
  those before it and then reserves its own;
* safe-interval path planning, SIPP (Phillips & Likhachev, ICRA 2011): at each place the time
  axis splits into *safe intervals* between the others' reservations; the search keeps the
  earliest arrival per (place, safe interval), and a robot waits only where the whole wait is
  safe;
* path-velocity decomposition (Kant & Zucker 1986): a robot keeps the path its global planner
  gave it and only its timing is planned (when it is where along the path; waits at samples);
* priority inheritance from PIBT (Okumura et al., IJCAI 2019 / AIJ 2022): a robot whose timing
  would wait where a higher robot passes it head-on (it would stand in that robot's way)
  inherits that robot's priority: it moves up right after it in the order and the plans from
  there on are made again (once per robot and update, and within ``replan_budget`` timings
  per robot in all, which bounds the backtracking), so the two pass each other together.

Where it departs from them:

* Continuous space: the places are samples every ``spacing`` along each route; two samples
  conflict when closer than ``r_a + r_b + margin``. A reservation is the time window a robot's
  centre spends at a sample, widened by ``time_margin + time_growth * t`` (the robots follow
  their timing only approximately: the DWA drives them).
* Meeting head-on (directions within about 18 degrees of opposite) where both samples have room
  for two footprints side by side is no conflict while both drive: the DWA passes the two side
  by side, paths are not lanes (waiting there is: see priority inheritance). In a narrow
  place (the caller marks a standoff before one narrow too) it is, so a one-lane aisle is
  used by one direction at a time and the others wait before its ends. Where two routes
  cross at an angle the gap is ``crossing_margin`` wider, so that a robot waiting there
  leaves room to those passing.
* Where a robot stands now is reserved (its footprint) until it has planned; a robot that
  finds no safe timing holds where it got to and reserves that place for ever.
* Standing for ever at a goal, or without a route, counts only in narrow places: in open space
  the DWA drives around a robot standing there.
* Receding horizon, as windowed MAPF (Li et al., AAAI 2021): the plan covers the routes as
  far as the caller samples them (a lookahead), is made again at every update from where the
  robots stand, and only its first wait is executed (the robot holds before it).
* Speed modulation instead of a stop, as in the velocity-tuning half of path-velocity
  decomposition (Kant & Zucker 1986): SIPP's earliest-arrival timing drives to the last safe
  sample before a conflict and waits there; where every sample on the way there stays safe
  when the robot arrives later and the way is neither narrow nor a place it must not wait,
  the wait is spread over the way (constant speed, ``Timing.release`` the time it reaches
  the wait sample) and the reservations are those of the slower drive. Robots reach a
  crossing rolling instead of from a standstill, so a crossing is passed by robots one
  right after another at speed (measured in ``bench fleet-traffic``: the 8-robot circle
  1.38x -> 1.19x solo time, its deadlocks 3 -> 0).
* Not complete: a robot can end without a safe timing (it then holds and names the robot in
  the way); the caller's deadlock breaker and, below it, the DWA and the collision guard stay
  the last line of safety.

Deterministic: the result is a function of the routes and their order only (no clocks, no
randomness), so two processes given the same routes reserve the same space-time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

_SAME_WAY = 0.7  # cosine between two directions above which they go the same way
_HEAD_ON = -0.95  # cosine between two directions below which they meet head-on (~18 degrees)


@dataclass(frozen=True, slots=True)
class Route:
    """One robot's route ahead: ``points`` ``(k, 2)`` sampled along its path from where it
    stands, their distance ``s`` [m] along it, unit ``tangent`` ``(k, 2)``, ``narrow``: no room
    there to pass another robot side by side; ``radius`` [m], nominal ``speed`` [m/s],
    ``delay`` [s] before it can start (turning towards its path), ``brake`` [m] it needs to
    stop, ``ends``: the last point is its goal (it stays there), ``parked``: it does not move
    (a robot without a route: one point, reserved for ever); ``no_wait``: samples it may pass
    but not wait at (the standoff before a narrow passage, out of the way of those coming
    out)."""

    robot_id: str
    points: np.ndarray
    s: np.ndarray
    tangent: np.ndarray
    narrow: np.ndarray
    radius: float
    speed: float = 0.5
    delay: float = 0.0
    brake: float = 0.0
    ends: bool = True
    parked: bool = False
    no_wait: np.ndarray | None = None


@dataclass(frozen=True, slots=True)
class Timing:
    """A robot's planned timing: ``arrive``/``leave`` [s from now] at each sample of its route
    up to ``reach`` (the last sample planned; ``leave`` is infinite where it stays), the first
    sample it ``wait``\\ s at (``None``: it drives through), the robot it waits for there
    (``blocker``) and whether that wait is before a narrow place (``passage``); ``feasible``:
    it found a timing that never enters a reservation (else it holds at ``reach``: ``blocker``
    is in its way); ``promoted``: it inherited a higher robot's priority; ``release`` [s from
    now]: its wait is spread over the way there (speed modulation): it reaches ``wait`` then,
    without stopping (0: it stops there, if it waits)."""

    robot_id: str
    arrive: np.ndarray
    leave: np.ndarray
    reach: int
    wait: int | None
    blocker: str | None
    passage: bool
    feasible: bool = True
    promoted: bool = False
    release: float = 0.0


@dataclass(frozen=True, slots=True)
class ReservationOptions:
    """margin: gap kept between two footprints [m]; time_margin: each reservation widened by
    this [s] on both sides, plus time_growth [s per s ahead]; wait_min: shorter waits are no
    wait [s]; crossing_margin: more gap [m] where two routes cross (neither the same way nor
    head-on): a robot waiting there leaves room to the robot passing, and to the robots it
    dodges (two meeting head-on pass side by side beside it); replan_budget: priority
    inheritance plans at most this many timings per moving robot in one plan (a promotion
    that would exceed it is not made: the cost of one plan stays linear in the robots)."""

    margin: float = 0.15
    time_margin: float = 0.3
    time_growth: float = 0.03
    wait_min: float = 0.3
    crossing_margin: float = 0.3
    replan_budget: float = 2.0


@dataclass(frozen=True, slots=True)
class _Conflicts:
    """Every pair of samples of two robots that must not be occupied at once: ``mine`` and
    ``other`` (global sample indices), sorted by the owner of ``mine``; ``start[i]:start[i+1]``
    is route ``i``'s share; ``close``: nearer than the footprints and ``margin`` (without the
    crossing margin); ``passable``: head-on where both have room (passing is no conflict,
    waiting there is)."""

    mine: np.ndarray
    other: np.ndarray
    start: np.ndarray
    close: np.ndarray
    passable: np.ndarray


def plan(routes: Sequence[Route], options: ReservationOptions = ReservationOptions()
         ) -> dict[str, Timing]:
    """Every moving route's timing, planned in the order of ``routes`` (highest priority
    first; parked routes are reservations only), with priority inheritance (module
    docstring); the result lists them in the order finally planned."""
    if not routes:
        return {}
    owner = np.concatenate([np.full(len(r.points), i) for i, r in enumerate(routes)])
    offset = np.concatenate([[0], np.cumsum([len(r.points) for r in routes])])
    conflicts = _conflicts(routes, owner, options.margin, options.crossing_margin)
    arrive = np.full(len(owner), np.nan)  # reservations of the routes planned so far
    leave = np.full(len(owner), np.nan)
    parked = np.isin(owner, [i for i, r in enumerate(routes) if r.parked])
    goals = np.array([offset[i + 1] - 1 for i, r in enumerate(routes) if r.ends], dtype=int)
    for i, r in enumerate(routes):
        sl = slice(offset[i], offset[i + 1])
        arrive[sl], leave[sl] = (-math.inf, math.inf) if r.parked else (np.nan, np.nan)
        if not r.parked:  # where it stands (a footprint), until it has planned
            arrive[offset[i]], leave[offset[i]] = -math.inf, r.delay
    order = [i for i, r in enumerate(routes) if not r.parked]
    promoted: set[int] = set()
    timings: dict[int, Timing] = {}
    budget = options.replan_budget * len(order)  # timings planned at most, promotions included
    at = 0
    while at < len(order):
        i = order[at]
        timing, pushed_by = _timing(routes, i, conflicts, owner, offset, arrive, leave,
                                    parked, goals, options)
        budget -= 1
        ahead = [j for j in order[:at] if j in pushed_by]
        if ahead and i not in promoted and order.index(ahead[0]) + 1 < at and \
                budget >= len(order) - order.index(ahead[0]) - 1:
            promoted.add(i)  # it waits where a higher robot passes: it goes right after it
            back = order.index(ahead[0]) + 1
            order.remove(i)
            order.insert(back, i)
            for j in order[back:]:
                timings.pop(j, None)
                arrive[offset[j]:offset[j + 1]] = leave[offset[j]:offset[j + 1]] = np.nan
                arrive[offset[j]], leave[offset[j]] = -math.inf, routes[j].delay
            at = back
            continue
        timings[i] = replace(timing, promoted=i in promoted)
        sl = slice(offset[i], offset[i] + timing.reach + 1)
        arrive[sl], leave[sl] = timing.arrive[:timing.reach + 1], timing.leave[:timing.reach + 1]
        at += 1
    return {routes[i].robot_id: t for i, t in timings.items()}


def _conflicts(routes: Sequence[Route], owner: np.ndarray, margin: float,
               crossing_margin: float) -> _Conflicts:
    points = np.vstack([r.points for r in routes])
    radius = np.array([r.radius for r in routes])
    tangent = np.vstack([r.tangent for r in routes])
    narrow = np.concatenate([r.narrow for r in routes])
    pairs = cKDTree(points).query_pairs(2.0 * float(radius.max()) + margin + crossing_margin,
                                        output_type="ndarray")
    u, v = pairs[:, 0], pairs[:, 1]
    ou, ov = owner[u], owner[v]
    cos = np.einsum("ij,ij->i", tangent[u], tangent[v])
    crossing = (cos < _SAME_WAY) & (cos > _HEAD_ON)
    gap = np.linalg.norm(points[u] - points[v], axis=1)
    close = gap < radius[ou] + radius[ov] + margin
    keep = (ou != ov) & (gap < radius[ou] + radius[ov] + margin + crossing * crossing_margin)
    passable = (cos < _HEAD_ON) & ~narrow[u] & ~narrow[v]  # head-on with room: the DWA passes
    parked = np.array([r.parked for r in routes])
    keep &= ~(parked[ou] & parked[ov])
    mine = np.concatenate([u[keep], v[keep]])
    other = np.concatenate([v[keep], u[keep]])
    near = np.concatenate([close[keep], close[keep]])
    pass_by = np.concatenate([passable[keep], passable[keep]])
    by = np.argsort(owner[mine], kind="stable")
    mine, other, near, pass_by = mine[by], other[by], near[by], pass_by[by]
    start = np.searchsorted(owner[mine], np.arange(len(routes) + 1))
    return _Conflicts(mine, other, start, near, pass_by)


def _timing(routes: Sequence[Route], i: int, conflicts: _Conflicts, owner: np.ndarray,
            offset: np.ndarray, arrive: np.ndarray, leave: np.ndarray, parked: np.ndarray,
            goals: np.ndarray, options: ReservationOptions) -> tuple[Timing, set[int]]:
    """Route ``i``'s earliest timing through the safe intervals its samples leave between the
    reservations ``arrive``/``leave`` (NaN: not reserved) of the others, and the routes it
    would wait in the way of (where they pass it head-on: no conflict while both drive)."""
    route = routes[i]
    sl = slice(conflicts.start[i], conflicts.start[i + 1])
    mine, other = conflicts.mine[sl] - offset[i], conflicts.other[sl]
    lo, hi = arrive[other], leave[other]
    standing = np.isneginf(lo) & ~np.isinf(hi)  # where a robot still to plan stands now
    close = conflicts.close[sl]
    reserved = ~np.isnan(lo) & (close | ~standing) & (close | (mine != 0))
    passable = conflicts.passable[sl][reserved]
    mine, other, lo, hi = mine[reserved], other[reserved], lo[reserved], hi[reserved]
    at_rest = parked[other] | np.isin(other, goals)  # at a goal, or without a route
    for_ever = np.isinf(hi) & at_rest & ~route.narrow[mine]  # in open space: driven around
    keep = ~for_ever
    mine, other, lo, hi, passable = mine[keep], other[keep], lo[keep], hi[keep], passable[keep]
    lo = lo - (options.time_margin + options.time_growth * np.maximum(lo, 0.0))
    hi = hi + options.time_margin + options.time_growth * np.maximum(hi, 0.0)
    names = [routes[o].robot_id for o in owner[other]]
    unsafe: list[list[tuple[float, float, str]]] = [[] for _ in route.points]
    for k, a, b, name, p in zip(mine.tolist(), lo.tolist(), hi.tolist(), names,
                                passable.tolist(), strict=True):
        if not p and not (k == 0 and a <= 0.0):  # where it stands now: it can only leave
            unsafe[k].append((a, b, name))
    timing = _search(route, [_safe_intervals(u) for u in unsafe], unsafe, options.wait_min)
    n = timing.reach + 1
    ready = np.where(np.arange(n) == 0, np.maximum(timing.arrive[:n], route.delay),
                     timing.arrive[:n])
    waiting = timing.leave[:n] - ready > options.wait_min
    k = np.minimum(mine, n - 1)
    pushed = passable & (mine < n) & waiting[k] & (lo <= timing.leave[k]) & (hi >= ready[k])
    return timing, set(owner[other[pushed]].tolist())


def _safe_intervals(unsafe: list[tuple[float, float, str]]
                    ) -> list[tuple[float, float, str | None, str | None]]:
    """The safe intervals ``(start, end, opened_by, ended_by)`` of ``[0, inf)`` between the
    ``unsafe`` windows ``(start, end, robot)``: who reserved the time just before and after."""
    out: list[tuple[float, float, str | None, str | None]] = []
    t, opened = 0.0, None
    for a, b, name in sorted(unsafe):
        if a > t:
            out.append((t, a, opened, name))
        if b >= t:
            t, opened = b, name
    if math.isfinite(t):
        out.append((t, math.inf, opened, None))
    return out


def _search(route: Route, safe: list[list[tuple[float, float, str | None, str | None]]],
            unsafe: list[list[tuple[float, float, str]]], wait_min: float) -> Timing:
    """SIPP along one route: the earliest arrival in each safe interval of each sample."""
    n = len(route.points)
    speed = max(route.speed, 1e-3)
    step = np.diff(route.s) / speed
    waitable = route.s >= route.brake - 1e-9
    if route.no_wait is not None:
        waitable &= ~route.no_wait
    best: list[list[float]] = [[math.inf] * len(iv) for iv in safe]
    parent: list[list[tuple[int, float]]] = [[(-1, 0.0)] * len(iv) for iv in safe]
    best[0][0] = 0.0  # safe[0] starts at 0: the windows holding where it stands were dropped
    last = 0
    for k in range(n - 1):
        reached = False
        for a_idx, (_, end, _, _) in enumerate(safe[k]):
            e = best[k][a_idx]
            if not math.isfinite(e):
                continue
            start = max(e, route.delay) if k == 0 else e
            latest = end if waitable[k] else start
            for b_idx, (c, d, _, _) in enumerate(safe[k + 1]):
                t = max(start + step[k], c)
                if t - step[k] > latest or t > d or t >= best[k + 1][b_idx]:
                    continue
                best[k + 1][b_idx], parent[k + 1][b_idx] = t, (a_idx, t - step[k])
                reached = True
        if not reached:
            break
        last = k + 1
    k_end, j_end, feasible = _end_state(safe, best, waitable, last, n)
    arrive = np.full(n, np.nan)
    leave = np.full(n, np.nan)
    arrive[k_end] = best[k_end][j_end]
    leave[k_end] = math.inf if (k_end < n - 1 or route.ends) else arrive[k_end]
    j = j_end
    for k in range(k_end, 0, -1):
        j, depart = parent[k][j]
        arrive[k - 1], leave[k - 1] = best[k - 1][j], depart
    stops = k_end + 1 if k_end < n - 1 else k_end  # staying at its goal is no wait
    ready = np.maximum(arrive[:stops], np.where(np.arange(stops) == 0, route.delay, 0.0))
    waits = np.flatnonzero(leave[:stops] - ready > wait_min)
    wait = int(waits[0]) if waits.size else (None if feasible else k_end)
    release = 0.0
    if wait is not None and wait > 0 and math.isfinite(leave[wait]) and \
            _modulate(route, safe, arrive, leave, wait):
        release = float(leave[wait])
    blocker = None
    if wait is not None:
        blocker = _blocker(unsafe, safe, wait, k_end, j_end, feasible, arrive)
    elif not feasible:
        blocker = safe[k_end][j_end][3]
    before = route.narrow if route.no_wait is None else route.narrow | route.no_wait
    passage = wait is not None and wait + 1 < n and bool(before[wait + 1])
    return Timing(route.robot_id, arrive, leave, k_end, wait, blocker, passage, feasible,
                  release=release)


def _modulate(route: Route, safe: list[list[tuple[float, float, str | None, str | None]]],
              arrive: np.ndarray, leave: np.ndarray, wait: int) -> bool:
    """Speed modulation: the wait at sample ``wait`` spread over the way there, in place of
    ``arrive``/``leave`` (the robot drives at the constant speed that gets it to ``wait`` when
    the plan had it leave, instead of standing there), where every sample on the way is safe
    for that long and the way there is neither narrow nor a place it must not wait; else the
    timing keeps its stop (``False``)."""
    if route.narrow[:wait + 1].any() or (route.no_wait is not None
                                         and route.no_wait[:wait + 1].any()):
        return False
    start = min(route.delay, leave[wait])
    rate = (leave[wait] - start) / max(float(route.s[wait]), 1e-9)  # [s per m]
    slow_arrive = start + route.s[:wait + 1] * rate
    slow_arrive[0] = 0.0
    slow_leave = np.append(slow_arrive[1:], leave[wait])
    for k in range(wait + 1):
        if not any(c <= slow_arrive[k] + 1e-9 and slow_leave[k] <= d + 1e-9
                   for c, d, _, _ in safe[k]):
            return False
    arrive[:wait + 1], leave[:wait + 1] = slow_arrive, slow_leave
    return True


def _blocker(unsafe: list[list[tuple[float, float, str]]],
             safe: list[list[tuple[float, float, str | None, str | None]]], wait: int,
             k_end: int, j_end: int, feasible: bool, arrive: np.ndarray) -> str | None:
    """The robot a wait at sample ``wait`` is for: of the first sample after it that others
    reserve, the one whose reservation ends last before the robot gets there (any, when it
    stays); not feasible: the one whose reservation ends its stay."""
    if not feasible and wait == k_end:
        return safe[k_end][j_end][3]
    for nxt in range(wait + 1, len(unsafe)):
        if not unsafe[nxt]:
            continue
        t = arrive[nxt]
        before = [(b, name) for _, b, name in unsafe[nxt] if not math.isnan(t) and b <= t + 1e-9]
        return max(before or [(b, name) for _, b, name in unsafe[nxt]])[1]
    return None


def _end_state(safe: list[list[tuple[float, float, str | None, str | None]]],
               best: list[list[float]], waitable: np.ndarray, last: int, n: int
               ) -> tuple[int, int, bool]:
    """Where the timing ends ``(sample, safe interval, feasible)``: the route's last sample
    when reached (earliest), else the furthest sample it can stay at for ever, else (it is in
    someone's way) where it stands."""
    def reached(k: int) -> list[int]:
        return [j for j in range(len(safe[k])) if math.isfinite(best[k][j])]

    if last == n - 1:
        return last, min(reached(last), key=lambda j: best[last][j]), True
    for k in range(last, -1, -1):
        ok = [j for j in reached(k) if safe[k][j][1] == math.inf and (waitable[k] or k == 0)]
        if ok:
            return k, min(ok, key=lambda j: best[k][j]), True
    return 0, 0, False  # in someone's way wherever it goes: it holds where it stands
