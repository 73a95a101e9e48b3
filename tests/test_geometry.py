"""Exact line of sight (supercover) and path metrics against brute-force references."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.core.grid import GridMap
from service.core.lineofsight import (
    orient_sign,
    polyline_is_free,
    segment_is_free,
    segments_are_free,
)
from service.core.metrics import PathMeter, Polylines, path_stats

SETTINGS = settings(max_examples=300, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


# ----------------------------------------------------------------- references (exact rationals)
def _touches(a: tuple[Fraction, Fraction], b: tuple[Fraction, Fraction], cx: int, cy: int) -> bool:
    """Liang-Barsky clipping of the closed segment a-b against the closed square of cell (cx, cy),
    in exact rational arithmetic."""
    t0, t1 = Fraction(0), Fraction(1)
    d = (b[0] - a[0], b[1] - a[1])
    half = Fraction(1, 2)
    for axis, centre in ((0, cx), (1, cy)):
        lo, hi = centre - half, centre + half
        for p, q in ((-d[axis], a[axis] - lo), (d[axis], hi - a[axis])):
            if p == 0:
                if q < 0:
                    return False
                continue
            t = q / p
            if p < 0:
                t0 = max(t0, t)
            else:
                t1 = min(t1, t)
    return t0 <= t1


def reference_free(blocked: np.ndarray, a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Brute force: test every cell around the segment, outside the map counting as blocked."""
    h, w = blocked.shape
    fa = (Fraction(a[0]), Fraction(a[1]))
    fb = (Fraction(b[0]), Fraction(b[1]))
    xs = range(math.floor(min(a[0], b[0])) - 1, math.ceil(max(a[0], b[0])) + 2)
    ys = range(math.floor(min(a[1], b[1])) - 1, math.ceil(max(a[1], b[1])) + 2)
    for cy in ys:
        for cx in xs:
            bad = not (0 <= cx < w and 0 <= cy < h) or blocked[cy, cx]
            if bad and _touches(fa, fb, cx, cy):
                return False
    return True


def _sign(v: Fraction) -> int:
    return (v > 0) - (v < 0)


# ----------------------------------------------------------------- strategies
@st.composite
def grids(draw: st.DrawFn, max_side: int = 8) -> np.ndarray:
    h = draw(st.integers(1, max_side))
    w = draw(st.integers(1, max_side))
    density = draw(st.sampled_from([0.0, 0.1, 0.3, 0.6]))
    seed = draw(st.integers(0, 2**32 - 1))
    return np.random.default_rng(seed).random((h, w)) < density


def coords(limit: int) -> st.SearchStrategy[float]:
    """Cell centres, cell edges/corners, arbitrary rationals and raw floats, some just off a
    boundary (one ulp)."""
    centre = st.integers(-1, limit).map(float)
    edge = st.integers(-2, 2 * limit).map(lambda k: k / 2)
    third = st.integers(-3, 3 * limit).map(lambda k: k / 3)
    ulp = st.tuples(st.integers(-2, 2 * limit), st.sampled_from([-1.0, 1.0])).map(
        lambda t: math.nextafter(t[0] / 2, t[1] * math.inf))
    raw = st.floats(-1.5, limit + 0.5, allow_nan=False)
    return st.one_of(centre, edge, third, ulp, raw)


@st.composite
def grid_and_segment(draw: st.DrawFn) -> tuple[np.ndarray, tuple, tuple]:
    grid = draw(grids())
    h, w = grid.shape
    c = coords(max(h, w))
    return grid, (draw(c), draw(c)), (draw(c), draw(c))


# ----------------------------------------------------------------- line of sight
@SETTINGS
@given(grid_and_segment())
def test_segment_is_free_matches_brute_force(case: tuple) -> None:
    grid, a, b = case
    expected = reference_free(grid, a, b)
    assert segment_is_free(grid, a, b) == expected
    assert segment_is_free(grid, b, a) == expected


@settings(max_examples=100, deadline=None)
@given(st.lists(grid_and_segment(), min_size=1, max_size=1), st.integers(1, 20))
def test_batch_matches_scalar(cases: list, n: int) -> None:
    grid, _, _ = cases[0]
    rng = np.random.default_rng(n)
    h, w = grid.shape
    a = rng.uniform(-1, max(h, w), size=(n, 2)).round(1)
    b = rng.uniform(-1, max(h, w), size=(n, 2)).round(1)
    batch = segments_are_free(grid, a, b)
    assert batch.tolist() == [segment_is_free(grid, p, q) for p, q in zip(a, b, strict=True)]


NO_UNDERFLOW = st.floats(-1e6, 1e6, allow_nan=False).filter(lambda x: x == 0 or abs(x) > 1e-30)


@SETTINGS
@given(st.lists(NO_UNDERFLOW, min_size=6, max_size=6), st.floats(0, 1))
def test_orient_sign_is_exact(v: list[float], t: float) -> None:
    ax, ay, bx, by, cx, cy = v
    # also a point rounded onto the line a-b: the near-degenerate case a float filter gets wrong
    for px, py in ((cx, cy), (ax + t * (bx - ax), ay + t * (by - ay))):
        exact = ((Fraction(bx) - Fraction(ax)) * (Fraction(py) - Fraction(ay))
                 - (Fraction(by) - Fraction(ay)) * (Fraction(px) - Fraction(ax)))
        assert orient_sign(ax, ay, bx, by, px, py) == _sign(exact)


def test_diagonal_through_a_corner_is_blocked() -> None:
    grid = np.zeros((3, 3), dtype=bool)
    grid[0, 1] = True  # cell (1, 0): its corner (0.5, 0.5) lies on the diagonal (0,0)-(1,1)
    assert not segment_is_free(grid, (0, 0), (1, 1))
    assert not segment_is_free(grid, (0, 0), (2, 2))
    assert segment_is_free(grid, (0, 1), (1, 2))
    grid = np.zeros((3, 3), dtype=bool)
    grid[1, 1] = True
    assert not segment_is_free(grid, (0, 0), (2, 2))


def test_axis_aligned_segments_on_and_off_cell_edges() -> None:
    grid = np.zeros((3, 4), dtype=bool)
    grid[2, 2] = True
    assert segment_is_free(grid, (0, 1), (3, 1))  # through centres of row 1 only
    assert not segment_is_free(grid, (0, 1.5), (3, 1.5))  # along the edge between rows 1 and 2
    assert not segment_is_free(grid, (0, 1.5), (1.5, 1.5))  # ends on the corner of (2, 2)
    assert segment_is_free(grid, (0, 1.5), (np.nextafter(1.5, 0), 1.5))
    assert not segment_is_free(grid, (2, 0), (2, 1.5))  # endpoint on the edge of (2, 2)
    assert segment_is_free(grid, (2, 0), (2, np.nextafter(1.5, 0)))


def test_outside_the_map_is_blocked() -> None:
    grid = np.zeros((2, 2), dtype=bool)
    assert segment_is_free(grid, (0, 0), (1, 1))
    assert not segment_is_free(grid, (-0.5, 0), (1, 0))  # endpoint on the map border
    assert not segment_is_free(grid, (0, 0), (2, 0))
    assert not segment_is_free(grid, (np.nan, 0), (1, 0))
    assert segment_is_free(grid, (np.nextafter(-0.5, 0), 0), (1.4, 1.4))


def test_point_segment_checks_every_cell_at_the_point() -> None:
    grid = np.zeros((2, 2), dtype=bool)
    grid[1, 1] = True
    assert segment_is_free(grid, (0, 0), (0, 0))
    assert not segment_is_free(grid, (0.5, 0.5), (0.5, 0.5))  # the shared corner of 4 cells
    assert polyline_is_free(grid, np.array([[0.0, 0.4]]))


@settings(max_examples=100, deadline=None)
@given(grids())
def test_no_corner_cutting_steps_are_free(grid: np.ndarray) -> None:
    h, w = grid.shape
    for cy in range(h):
        for cx in range(w):
            for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
                nx, ny = cx + dx, cy + dy
                if not (0 <= nx < w and 0 <= ny < h):
                    continue
                cells = {(cx, cy), (nx, ny), (nx, cy), (cx, ny)}
                legal = not any(grid[y, x] for x, y in cells)
                assert segment_is_free(grid, (cx, cy), (nx, ny)) == legal


def test_long_segment_on_a_large_grid() -> None:
    grid = np.zeros((1000, 1000), dtype=bool)
    assert segment_is_free(grid, (0, 0), (999, 998))
    grid[499, 499] = True
    assert not segment_is_free(grid, (0, 0), (999, 999))
    assert not segment_is_free(grid, (0, 1), (998, 999))  # meets its corner (498.5, 499.5)
    assert segment_is_free(grid, (0, 2), (997, 999))
    assert segment_is_free(grid, (0, np.nextafter(1, 2)), (998, 999))


# ----------------------------------------------------------------- metrics
def reference_clearance(occupied: np.ndarray, pts: np.ndarray) -> float:
    """Brute force over every obstacle square (grid coordinates, cell units): exact intersection
    by rational clipping, else the vertex-to-edge distances of the two convex sets."""
    ys, xs = np.nonzero(occupied)
    if len(xs) == 0:
        return math.inf
    segs = list(zip(pts[:-1], pts[1:], strict=True)) if len(pts) > 1 else [(pts[0], pts[0])]
    best = math.inf
    for a, b in segs:
        fa = (Fraction(a[0]), Fraction(a[1]))
        fb = (Fraction(b[0]), Fraction(b[1]))
        for cx, cy in zip(xs, ys, strict=True):
            if _touches(fa, fb, int(cx), int(cy)):
                return 0.0
            corners = [(cx + sx, cy + sy) for sx in (-0.5, 0.5) for sy in (-0.5, 0.5)]
            d = min(_point_square(p, cx, cy) for p in (a, b))
            d = min(d, min(_point_seg(q, a, b) for q in corners))
            best = min(best, d)
    return best


def _point_square(p: np.ndarray, cx: float, cy: float) -> float:
    return math.hypot(max(abs(p[0] - cx) - 0.5, 0.0), max(abs(p[1] - cy) - 0.5, 0.0))


def _point_seg(q: tuple[float, float], a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    den = float(d @ d)
    t = 0.0 if den == 0 else min(1.0, max(0.0, float((np.asarray(q) - a) @ d) / den))
    return math.hypot(q[0] - a[0] - t * d[0], q[1] - a[1] - t * d[1])


@settings(max_examples=150, deadline=None)
@given(grids(max_side=10), st.integers(1, 6), st.integers(0, 2**32 - 1),
       st.sampled_from([1.0, 0.05, 0.25]))
def test_min_clearance_matches_brute_force(occ: np.ndarray, n: int, seed: int,
                                           res: float) -> None:
    rng = np.random.default_rng(seed)
    h, w = occ.shape
    grid = GridMap(np.where(occ, 100, 0).astype(np.int8), resolution=res, origin=(-1.0, 2.0, 0.0))
    pts_grid = rng.uniform(-2, max(h, w) + 1, size=(n, 2))
    on_lattice = rng.random(n) < 0.5  # centres, edges and corners: the touching cases
    pts_grid[on_lattice] = np.round(pts_grid[on_lattice] * 2) / 2
    world = grid.cells_to_world(pts_grid)
    stats = path_stats(grid, world)
    expected = reference_clearance(grid.occupied, grid.world_to_grid(world)) * res
    assert stats.min_clearance == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_min_clearance_of_long_segments_in_a_large_open_map() -> None:
    data = np.zeros((300, 400), dtype=np.int8)
    data[150, 200] = 100
    data[0, 399] = 100
    grid = GridMap(data, resolution=0.1)
    world = grid.cells_to_world(np.array([[0.0, 140.0], [399.0, 145.0], [399.0, 299.0]]))
    expected = reference_clearance(grid.occupied, grid.world_to_grid(world)) * 0.1
    assert path_stats(grid, world).min_clearance == pytest.approx(expected, rel=1e-9)
    assert path_stats(GridMap(np.zeros((5, 5), np.int8)), world[:1]).min_clearance == math.inf


@pytest.mark.parametrize("seed", range(3))
def test_min_clearance_of_long_staircases_and_straight_runs(seed: int) -> None:
    rng = np.random.default_rng(seed)
    occ = rng.random((40, 40)) < 0.05
    occ[:, 0] = True  # a wall the straight run below is parallel to
    grid = GridMap(np.where(occ, 100, 0).astype(np.int8), resolution=0.1)
    steps = rng.choice([[1, 0], [1, 1], [0, 1]], size=40)
    cells = np.vstack([[[8, 0]], [8, 0] + np.cumsum(steps, axis=0) % 38])  # wraps: long jumps
    straight = np.column_stack([np.full(30, 20.0), np.arange(5.0, 35.0)])
    for pts in (cells, straight):
        world = grid.cells_to_world(pts)
        expected = reference_clearance(grid.occupied, grid.world_to_grid(world)) * 0.1
        assert path_stats(grid, world).min_clearance == pytest.approx(expected, rel=1e-9,
                                                                      abs=1e-12)


@pytest.mark.parametrize("free", [False, True])
def test_a_plans_polylines_measured_at_once_as_one_by_one(free: bool) -> None:
    rng = np.random.default_rng(7)
    occ = np.zeros((30, 30), bool) if free else rng.random((30, 30)) < 0.1
    grid = GridMap(np.where(occ, 100, 0).astype(np.int8), resolution=0.05, origin=(1.0, -2.0, 0.0))
    raw = np.cumsum(rng.choice([[1, 0], [1, 1], [0, 1]], size=20), axis=0).astype(float)
    key = raw[::4] + rng.uniform(-0.4, 0.4, size=(5, 2))
    lines = Polylines.of(grid, (raw, key, key.copy(), raw[:1]))  # a repeat, a single point
    meter = PathMeter(grid)
    got = meter.measure(lines)
    for part, on_grid, stats in zip(lines.parts(), (raw, key, key, raw[:1]), got, strict=True):
        assert part.tobytes() == grid.cells_to_world(on_grid).tobytes()
        assert stats == meter.stats(grid.cells_to_world(on_grid), on_grid)
    assert got[1] == got[2] and (got[0].min_clearance == math.inf) == free


def test_min_clearance_is_zero_when_touching_a_face_or_corner() -> None:
    data = np.zeros((4, 4), dtype=np.int8)
    data[2, 2] = 100
    grid = GridMap(data)  # obstacle square [2, 3] x [2, 3] in world metres
    assert path_stats(grid, np.array([[0.0, 2.0], [4.0, 2.0]])).min_clearance == 0.0
    assert path_stats(grid, np.array([[1.0, 1.0], [2.0, 2.0]])).min_clearance == 0.0
    assert path_stats(grid, np.array([[0.5, 0.5], [1.5, 1.5]])).min_clearance == pytest.approx(
        math.sqrt(2) / 2)


def test_lengths_turns_and_angles_by_hand() -> None:
    grid = GridMap(np.zeros((10, 10), dtype=np.int8))
    square = path_stats(grid, np.array([[0, 0], [3, 0], [3, 4], [0, 4]], dtype=float))
    assert square.length == pytest.approx(10.0)
    assert square.turns == 2
    assert square.turning_angle == pytest.approx(math.pi)
    straight = path_stats(grid, np.array([[0, 0], [1, 1], [1, 1], [2, 2], [5, 5]], dtype=float))
    assert straight.length == pytest.approx(5 * math.sqrt(2))
    assert (straight.turns, straight.turning_angle) == (0, 0.0)
    zigzag = path_stats(grid, np.array([[0, 0], [1, 1], [2, 0], [3, 1]], dtype=float))
    assert zigzag.turns == 2
    assert zigzag.turning_angle == pytest.approx(math.pi)
    back = path_stats(grid, np.array([[0, 0], [2, 0], [1, 0]], dtype=float))
    assert (back.turns, back.length) == (1, 3.0)
    assert back.turning_angle == pytest.approx(math.pi)
    single = path_stats(grid, np.array([[1.0, 2.0]]))
    assert (single.length, single.turns, single.turning_angle) == (0.0, 0, 0.0)
    assert single.min_clearance == math.inf


def test_tiny_heading_changes_are_not_turns() -> None:
    grid = GridMap(np.zeros((4, 4), dtype=np.int8))
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1e-11]])
    assert path_stats(grid, pts).turns == 0
    pts[2, 1] = 1e-8
    assert path_stats(grid, pts).turns == 1


def test_path_stats_rejects_an_empty_path() -> None:
    with pytest.raises(ValueError, match="at least one point"):
        path_stats(GridMap(np.zeros((2, 2), np.int8)), np.zeros((0, 2)))
