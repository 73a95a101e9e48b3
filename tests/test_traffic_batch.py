"""The traffic rule's batched geometry (:mod:`service.core.traffic_kernels`: every stretch of an
update resampled at once, the conflicts and hold distances of all pairs in one kernel call each)
against the per-pair numpy code it replaced, kept here as the reference: the same stretches, the
same conflict of every pair (kind and first conflicting points) and the same hold distances, to
the last bit, on robots of mixed radii and speeds crossing, meeting head-on and sharing aisles
on the warehouse map."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from bench.simfleet import warehouse
from service.core import traffic_kernels as kernels
from service.core.dwa.costmap import PointClearance
from service.core.traffic import (
    CROSSING,
    HEAD_ON,
    PASSAGE,
    Agent,
    Clearance,
    Geometry,
    Stretch,
    TrafficOptions,
    candidate_pairs,
    find_conflict,
    hold_distance,
    stretch,
    stretches,
)

OPTIONS = TrafficOptions()


# --- the reference: the per-pair numpy code of the rule before the kernels -------------------

def ref_resample(polyline: np.ndarray, spacing: float, length: float
                 ) -> tuple[np.ndarray, ...]:
    seg = np.diff(polyline, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = seg_len > 1e-9
    seg, seg_len = seg[keep], seg_len[keep]
    starts = np.concatenate([[0.0], np.cumsum(seg_len)])
    total = min(length, float(starts[-1]))
    s = np.arange(0.0, total + 1e-9, spacing)
    if seg_len.size == 0:
        return polyline[:1].copy(), np.zeros(1), np.array([[1.0, 0.0]])
    i = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, seg_len.size - 1)
    u = seg / seg_len[:, None]
    points = polyline[:-1][keep][i] + u[i] * (s - starts[i])[:, None]
    return points, s, u[i]


def ref_polyline(agent: Agent) -> np.ndarray:
    return np.vstack([[agent.x, agent.y], np.asarray(agent.path, dtype=float)])


def ref_narrow(points: np.ndarray, tangent: np.ndarray, radius: float, other_radius: float,
               clearance: Clearance, margin: float, goal: np.ndarray) -> np.ndarray:
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    close = clearance(points) < radius + 2.0 * other_radius + margin
    side = radius + other_radius + margin
    near_goal = np.hypot(points[:, 0] - goal[0], points[:, 1] - goal[1]) < 2.0 * side
    if not (close & near_goal).any():
        return close
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]]) * side
    both = (clearance(points + normal) >= other_radius) & \
        (clearance(points - normal) >= other_radius)
    return np.asarray(close & ~(both & near_goal))


def ref_stretch(agent: Agent, clearance: Clearance, other_radius: float,
                options: TrafficOptions) -> Stretch:
    polyline = ref_polyline(agent)
    speed = max(agent.speed, 1e-3)
    reach = options.lookahead * speed
    points, s, tangent = ref_resample(polyline, options.spacing, reach + options.max_passage)
    end = max(int(np.searchsorted(s, reach, side="right")), 1)
    goal = polyline[-1]
    narrow = ref_narrow(points[:end], tangent[:end], agent.radius, other_radius, clearance,
                        options.margin, goal)
    if narrow[-1] and end < s.size:
        rest = ref_narrow(points[end:], tangent[end:], agent.radius, other_radius, clearance,
                          options.margin, goal)
        wide = np.flatnonzero(~rest)
        more = int(wide[0]) + 1 if wide.size else rest.size
        narrow = np.concatenate([narrow, rest[:more]])
        end += more
    return Stretch(points[:end], s[:end], s[:end] / speed, tangent[:end], narrow)


def ref_conflict(a: Agent, b: Agent, clearance: Clearance, options: TrafficOptions
                 ) -> tuple[str, float, float] | None:
    sa, sb = ref_stretch(a, clearance, b.radius, options), ref_stretch(b, clearance, a.radius,
                                                                         options)
    gap = a.radius + b.radius + options.margin
    if math.hypot(a.x - b.x, a.y - b.y) >= sa.s[-1] + sb.s[-1] + gap:
        return None
    close = cdist(sa.points, sb.points) < gap
    if not close.any():
        return None
    ia, ib = np.nonzero(close)
    cos = np.einsum("ij,ij->i", sa.tangent[ia], sb.tangent[ib])
    passage = sa.narrow[ia] & (cos < 0.0)
    if passage.any():
        k = np.flatnonzero(passage)
        return PASSAGE, float(sa.s[ia[k]].min()), float(sb.s[ib[k]].min())
    dt = np.abs(sa.t[ia] - sb.t[ib])
    window = np.where(cos > 0.7, 0.5 * gap / max(a.speed, b.speed, 1e-3),
                      options.crossing_window)
    k = np.flatnonzero(dt <= window)
    if k.size == 0:
        return None
    kind = HEAD_ON if (cos[k] < -0.95).all() else CROSSING
    return kind, float(sa.s[ia[k]].min()), float(sb.s[ib[k]].min())


def ref_hold(loser: Agent, winner: Agent, clearance: Clearance, options: TrafficOptions
             ) -> float:
    sa = ref_stretch(loser, clearance, winner.radius, options)
    route = ref_resample(ref_polyline(winner), options.spacing, options.max_passage)[0]
    gap = loser.radius + winner.radius + options.margin
    lo, hi = sa.points.min(axis=0) - gap, sa.points.max(axis=0) + gap
    route = route[((route >= lo) & (route <= hi)).all(axis=1)]
    if len(route) == 0:
        return float(sa.s[-1])
    if np.hypot(*(route - sa.points[0]).T).min() < gap:
        return 0.0
    d = cdist(sa.points, route).min(axis=1)
    touch = np.flatnonzero(d < gap)
    return float(sa.s[touch[0]]) if touch.size else float(sa.s[-1])


# --- the robots ---------------------------------------------------------------------------------

def robots(seed: int, count: int) -> list[Agent]:
    """``count`` robots on the warehouse map: a quarter along an aisle, a quarter along a cross
    aisle (either way, so that they meet in passages and head-on), half on random polylines
    (with a repeated waypoint: a segment of length 0); radii 0.2 or 0.3 m, nominal speeds 0.3
    or 0.5 m/s."""
    rng = np.random.default_rng(seed)
    aisles_y = [2.0, 5.0, 8.0, 11.0, 14.0, 17.0]
    cross_x = [2.0, 15.0, 28.0]
    out = []
    for i in range(count):
        if i % 4 == 0:
            y = float(rng.choice(aisles_y)) + float(rng.uniform(-0.1, 0.1))
            x0, x1 = rng.permutation(rng.uniform(1.0, 29.0, 2))
            start, path = (x0, y), np.array([[x1, y]])
        elif i % 4 == 2:
            x = float(rng.choice(cross_x)) + float(rng.uniform(-0.1, 0.1))
            y0, y1 = rng.permutation(rng.uniform(1.0, 19.0, 2))
            start, path = (x, y0), np.array([[x, y1]])
        else:
            start = tuple(rng.uniform([1.0, 1.0], [29.0, 19.0]))
            path = rng.uniform([1.0, 1.0], [29.0, 19.0], size=(int(rng.integers(1, 4)), 2))
            path = np.vstack([path[:1], path])  # a repeated waypoint
        theta = math.atan2(path[0, 1] - start[1], path[0, 0] - start[0])
        remaining = float(np.hypot(*np.diff(np.vstack([start, path]), axis=0).T).sum())
        out.append(Agent(f"r{i:02d}", float(start[0]), float(start[1]), theta,
                         float(rng.choice([0.0, 0.4])), float(rng.choice([0.2, 0.3])), path,
                         float(rng.choice([0.3, 0.5])), round(remaining)))
    return out


@pytest.fixture(scope="module")
def clearance() -> PointClearance:
    return PointClearance(warehouse())


@pytest.mark.parametrize("seed", range(3))
def test_stretches_equal_the_per_robot_reference(seed: int, clearance: PointClearance) -> None:
    agents = robots(seed, 30)
    packed = stretches(agents, clearance, [0.2, 0.3], OPTIONS)
    for i, a in enumerate(agents):
        route = ref_resample(ref_polyline(a), OPTIONS.spacing, OPTIONS.max_passage)[0]
        assert np.array_equal(packed.route_points(i), route)
        for r, other in enumerate((0.2, 0.3)):
            got, want = packed.stretch(i, r), ref_stretch(a, clearance, other, OPTIONS)
            for field in ("points", "s", "t", "tangent", "narrow"):
                assert np.array_equal(getattr(got, field), getattr(want, field)), field
            single = stretch(a, clearance, other, OPTIONS)
            assert np.array_equal(single.narrow, want.narrow)


@pytest.mark.parametrize("seed", range(3))
def test_batched_conflicts_and_holds_equal_the_per_pair_reference(
        seed: int, clearance: PointClearance) -> None:
    agents = robots(seed, 40)
    geometry = Geometry(clearance, OPTIONS)
    candidates = set(candidate_pairs(agents, geometry, OPTIONS))
    packed = stretches(agents, clearance, sorted({a.radius for a in agents}), OPTIONS)
    pairs = np.array([(i, j) for i in range(len(agents)) for j in range(i + 1, len(agents))])
    kind, s_a, s_b = kernels.conflicts(
        np.array([(a.x, a.y) for a in agents]), packed.radius,
        np.array([a.speed for a in agents]), packed.rank, packed.off, packed.points, packed.s,
        packed.t, packed.tangent, packed.narrow, packed.length, pairs, OPTIONS.margin,
        OPTIONS.crossing_window)
    names = {kernels.PASSAGE_K: PASSAGE, kernels.CROSSING_K: CROSSING,
             kernels.HEAD_ON_K: HEAD_ON}
    found = []
    for q, (i, j) in enumerate(pairs.tolist()):
        a, b = agents[i], agents[j]
        want = ref_conflict(a, b, clearance, OPTIONS)
        batched = None if kind[q] == kernels.NONE else (names[kind[q]], s_a[q], s_b[q])
        single = find_conflict(a, b, clearance, OPTIONS, geometry)
        assert batched == want
        assert (None if single is None else (single.kind, single.s_a, single.s_b)) == want
        if want is not None:
            assert (i, j) in candidates
            found.append((i, j, want[0]))
    assert {k for _, _, k in found} == {PASSAGE, CROSSING, HEAD_ON}
    losers = np.array([x for i, j, _ in found for x in (i, j)])
    winners = np.array([x for i, j, _ in found for x in (j, i)])
    holds = kernels.holds(packed.radius, packed.rank, packed.off, packed.points, packed.s,
                          packed.length, packed.route, losers, winners, OPTIONS.margin)
    for h, loser, winner in zip(holds.tolist(), losers.tolist(), winners.tolist(), strict=True):
        want_hold = ref_hold(agents[loser], agents[winner], clearance, OPTIONS)
        assert h == want_hold
        assert hold_distance(agents[loser], agents[winner], clearance, OPTIONS) == want_hold


@pytest.mark.parametrize("seed", range(3))
def test_batched_obstructions_equal_the_per_pair_reference(
        seed: int, clearance: PointClearance) -> None:
    navigating = robots(seed, 40)
    rng = np.random.default_rng(seed)
    idle = [Agent(f"s{k:02d}", *rng.uniform([1.0, 1.0], [29.0, 19.0]).tolist(),
                  radius=float(rng.choice([0.2, 0.3]))) for k in range(20)]
    on_ways = [Agent(f"w{k:02d}", float(p[0]), float(p[1]), radius=0.2)  # on someone's way
               for k, p in enumerate(a.path[0] for a in navigating[:10])]
    agents = [*navigating, *idle, *on_ways]
    packed = stretches(navigating, clearance, sorted({a.radius for a in agents}), OPTIONS)
    still = np.arange(len(navigating))
    radius = np.array([b.radius for b in agents])
    self_index = np.array([k if k < len(navigating) else -1 for k in range(len(agents))])
    on = kernels.obstructions(still, np.array([(b.x, b.y) for b in agents]), radius,
                              np.searchsorted(packed.radii, radius), packed.radius, packed.off,
                              packed.points, packed.length, self_index, OPTIONS.margin)
    for a, row in zip(navigating, on, strict=True):  # the per-pair reference
        want = {b.robot_id for b in agents if b.robot_id != a.robot_id and (np.hypot(
            *(ref_stretch(a, clearance, b.radius, OPTIONS).points - (b.x, b.y)).T)
            < a.radius + b.radius + OPTIONS.margin).any()}
        assert {agents[k].robot_id for k in np.flatnonzero(row)} == want
    assert on.any() and not on.all()


def test_the_kernels_release_the_gil() -> None:
    """Every kernel the rule's update calls beside the control loop lets the loop run meanwhile
    (``nogil``); the helpers inlined into them need not."""
    from numba.core.registry import CPUDispatcher

    dispatchers = {name: f for name, f in vars(kernels).items() if isinstance(f, CPUDispatcher)}
    assert {"conflicts", "holds", "resample", "narrow_flags", "obstructions"} <= set(dispatchers)
    held = [name for name, f in dispatchers.items()
            if not f.targetoptions.get("nogil") and f.targetoptions.get("inline") != "always"]
    assert held == []
