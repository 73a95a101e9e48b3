"""Global planner benchmark: ``python -m bench planners``.

Maps (fixed seeds): random grids with 30 % blocked cells and room-like grids (square rooms with
one-cell walls and random doors) at 100, 500, 1000 and 2000 cells a side, start and goal the free
cells of the largest component nearest the lower-left and upper-right corners (so always
connected), plus six scenarios of every shipped MovingAI map: the two longest (every peer runs
on them) and four more spread over the longer half of the file (ours and pyastar2d only).

Planners on the same maps and endpoints: ours through ``service.core.plan`` (``astar``: classic
exact A*, key points + Floyd, the reference; ``improved_astar``: the paper's pipeline, 5
directions and the adaptive weight k = 1; ``improved_astar/3``: 3 directions; ``jps``: the
service default, jump point search with its default weight and the any-angle shortening;
``jps w=1``: exact jump point search, which runs classic A* on a scattered map,
:func:`service.core.jps.scattered`), ``pyastar2d`` (C++), ``pathfinding`` (pure Python, the
same move model), scikit-image ``MCP_Geometric`` (Cython Dijkstra) and a plain-Python heapq A*
written here. Our times are ``PlanResult.search_time`` (inflation lookup, endpoint checks and the
search); ``post %`` is ``postprocess_time`` (key points, Floyd and, for jps, the any-angle
shortening) as a percentage of it. ``sm/A*F``: smoothed length / that of classic A* + key points
+ Floyd; ``sm/aa``: smoothed length / the exact any-angle optimum
(:func:`service.core.anyangle.any_angle_length`), computed where the map has at most
``AA_CORNERS`` convex corners. Wall-clock medians of >= 5 runs, the planners taking turns run by
run so that a shared machine disturbs them alike; a planner whose first run exceeds 1 s runs only
once (marked ``1x``; in practice the pure-Python peers and MCP_Geometric on the largest maps).

Every map's ``GridMap`` builds its JPS+ jump table (:mod:`service.core.jumptable`) when the
problem is made, outside the timings, as a stored map keeps it (a plan on it reuses the table);
the build times are printed per map, and beside the exact rows. So are the dead ends of the
scattered maps (:meth:`GridMap.dead_ends <service.core.grid.GridMap.dead_ends>`, which the
default's weighted A* skips there; not printed).

Then: one summary row per map class and planner (medians over the class's problems); exact A*
and exact jps against pyastar2d on random-1000 and ``EXACT_SEEDS`` more random 1000x1000 maps;
the JIT compile time (cold numba cache, in a subprocess) and the cache-hit start-up, once;
classic A* and exact jps (scanning, as on a re-plan's grid, and on the jump table) on every
MovingAI scenario (lengths against the files' optimal lengths); every target with met / NOT MET
(the default planner's: its median and worst MovingAI class against classic A*).
``BENCH_MOVINGAI_DIR`` points the MovingAI part at another folder of maps. ``main`` returns
False when a target is missed (``python -m bench`` then exits with status 1).
"""

from __future__ import annotations

import heapq
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import ndimage

from bench.targets import Targets
from service.core import GridMap, plan
from service.core.anyangle import any_angle_length, convex_corners
from service.core.jps import jps_grid
from service.core.jumptable import jump_table
from service.core.mapfiles import load_map, read_scen
from service.core.search import SearchOutcome, astar_grid

SIZES = (100, 500, 1000, 2000)
SEED = 20240
MOVINGAI_DIR = Path(os.environ.get("BENCH_MOVINGAI_DIR") or
                    Path(__file__).resolve().parent.parent / "tests" / "data" / "movingai")
"""The MovingAI maps (``*.map`` beside ``*.map.scen``); ``BENCH_MOVINGAI_DIR`` names others."""
EXACT_SEEDS = (1, 2, 3)  # more random 1000x1000 maps for the exact-search rows
EXACT_GOAL = 0.5         # the exact searches' goal against pyastar2d (the target is 1.0)
DEFAULT_MEDIAN_TARGET, DEFAULT_WORST_TARGET = 0.33, 0.8  # default / classic A*, MovingAI classes
REPS = 5
MAX_REPS = 15        # fast planners repeat until ~REP_BUDGET seconds, at most this often
REP_BUDGET = 0.6     # [s] per planner and map
SLOW_RUN = 1.0       # [s] a planner whose first run is slower than this runs once
PATHFINDING_LIMIT = 20.0  # [s] estimated run time above which pathfinding is skipped
AA_CORNERS = 10_000  # the any-angle reference only on maps with at most this many corners
MOVINGAI_EXTRA = 4   # scenarios per MovingAI map beyond the two longest (ours + pyastar2d)
SQRT2 = math.sqrt(2.0)
Cells = np.ndarray  # (N, 2) int (x, y)


# ------------------------------------------------------------------------------ maps
def random_map(n: int, seed: int, density: float = 0.3) -> np.ndarray:
    """``blocked[y, x]``: each cell blocked with probability ``density``."""
    return np.random.default_rng(seed).random((n, n)) < density


def rooms_map(n: int, seed: int) -> np.ndarray:
    """Square rooms of ``n // 10`` cells (at least 8) with one-cell walls; each wall between
    two rooms has a door (a fifth of the room wide) with probability 0.8."""
    rng = np.random.default_rng(seed)
    r = max(8, n // 10)
    door = max(2, r // 5)
    b = np.zeros((n, n), dtype=bool)
    b[r::r, :] = True
    b[:, r::r] = True
    for wall in range(r, n, r):
        for lo in range(0, n, r):
            hi = min(lo + r, n)
            for vertical in (True, False):
                if hi - lo - 1 < door or rng.random() >= 0.8:
                    continue
                d = int(rng.integers(lo + 1, hi - door + 1))
                if vertical:
                    b[d:d + door, wall] = False
                else:
                    b[wall, d:d + door] = False
    return b


def corner_endpoints(blocked: np.ndarray) -> tuple[tuple[int, int], tuple[int, int]]:
    """Free cells of the largest 4-connected component (= reachability without corner cutting)
    nearest the lower-left and the upper-right corners."""
    labels, _ = ndimage.label(~blocked)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    ys, xs = np.nonzero(labels == sizes.argmax())
    lo, hi = np.argmin(xs + ys), np.argmax(xs + ys)
    return (int(xs[lo]), int(ys[lo])), (int(xs[hi]), int(ys[hi]))


@dataclass
class Problem:
    name: str
    blocked: np.ndarray
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal: float | None = None  # [cells]; from the .scen file or our exact A*
    full: bool = True  # every peer runs (else ours and pyastar2d only)
    any_angle: float | None = None  # [cells] the exact any-angle optimum, where computed
    grid: GridMap = field(init=False)
    table_time: float = field(init=False)  # [s] the JPS+ jump table's one-off build
    _inputs: dict[str, object] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.grid = GridMap(np.where(self.blocked, 100, 0).astype(np.int8))
        t0 = time.perf_counter()
        self.grid.jump_table(0.0)  # once per stored map, as the service keeps it: not timed
        self.table_time = time.perf_counter() - t0
        self.grid.dead_ends(0.0)  # the same (scattered maps only)

    @property
    def map_class(self) -> str:
        """``random``, ``rooms`` or the MovingAI map's name."""
        return self.name.split("#")[0] if "#" in self.name else self.name.split("-")[0]

    def prepared(self, key: str, make: Callable[[], object]) -> object:
        """A peer's input built once per map (outside its timing), like our ``GridMap``."""
        if key not in self._inputs:
            self._inputs[key] = make()
        return self._inputs[key]


def problems() -> list[Problem]:
    out = []
    for kind, make in (("random", random_map), ("rooms", rooms_map)):
        for n in SIZES:
            blocked = make(n, SEED + n)
            out.append(Problem(f"{kind}-{n}", blocked, *corner_endpoints(blocked)))
    for map_path in sorted(MOVINGAI_DIR.glob("*.map")):
        grid = load_map(map_path)
        scenarios = sorted(read_scen(map_path.with_name(map_path.name + ".scen")),
                           key=lambda s: s.optimal_length)
        n = len(scenarios)
        extra = np.linspace(n // 2, n - 3, MOVINGAI_EXTRA).round().astype(int).tolist()
        for k in sorted(set(extra)) + [n - 2, n - 1]:
            sc = scenarios[k]
            out.append(Problem(f"{map_path.stem}#{k}", grid.occupied, sc.start_cell,
                               sc.goal_cell, sc.optimal_length, full=k >= n - 2))
    return out


# -------------------------------------------------------------------------- planners
@dataclass
class Run:
    cells: Cells
    expanded: int | None
    search: float            # [s]
    post: float | None = None  # [s] key points + Floyd (+ any-angle shortening)
    smoothed: float | None = None  # [cells] length of the smoothed path


def length_of(cells: Cells) -> float:
    """Length [cells] of an 8-connected cell path (steps 1 or sqrt 2)."""
    steps = np.abs(np.diff(np.asarray(cells, dtype=np.int64), axis=0)).sum(axis=1)
    return float(np.where(steps == 2, SQRT2, 1.0).sum())


def ours(planner: str, **options: object) -> Callable[[Problem], Run]:
    def run(p: Problem) -> Run:
        g = p.grid
        res = plan(g, g.cell_to_world(*p.start), g.cell_to_world(*p.goal), planner=planner,
                   **options)
        return Run(res.cells, res.expanded, res.search_time, res.postprocess_time,
                   res.smoothed_stats.length / g.resolution)
    return run


def pyastar2d_run(p: Problem) -> Run:
    import pyastar2d

    weights = p.prepared("pyastar2d", lambda: np.where(p.blocked, np.inf, 1).astype(np.float32))
    t0 = time.perf_counter()
    path = pyastar2d.astar_path(weights, (p.start[1], p.start[0]), (p.goal[1], p.goal[0]),
                                allow_diagonal=True)
    t = time.perf_counter() - t0
    return Run(path[:, ::-1], None, t)


def mcp_run(p: Problem) -> Run:
    from skimage.graph import MCP_Geometric

    costs = p.prepared("mcp", lambda: np.where(p.blocked, np.inf, 1.0))
    t0 = time.perf_counter()
    mcp = MCP_Geometric(costs, fully_connected=True)
    mcp.find_costs([(p.start[1], p.start[0])], [(p.goal[1], p.goal[0])])
    path = mcp.traceback((p.goal[1], p.goal[0]))
    t = time.perf_counter() - t0
    return Run(np.asarray(path)[:, ::-1], None, t)


def pathfinding_grid(p: Problem) -> object:
    from pathfinding.core.grid import Grid

    return p.prepared("pathfinding", lambda: Grid(matrix=(~p.blocked).astype(int).tolist()))


def pathfinding_run(p: Problem) -> Run:
    from pathfinding.core.diagonal_movement import DiagonalMovement
    from pathfinding.finder.a_star import AStarFinder

    grid = pathfinding_grid(p)
    finder = AStarFinder(diagonal_movement=DiagonalMovement.only_when_no_obstacle,
                         time_limit=math.inf)
    t0 = time.perf_counter()
    path, runs = finder.find_path(grid.node(*p.start), grid.node(*p.goal), grid)
    t = time.perf_counter() - t0
    return Run(np.array([(n.x, n.y) for n in path]), runs, t)


def heapq_astar(blocked: np.ndarray, start: tuple[int, int],
                goal: tuple[int, int]) -> tuple[list[tuple[int, int]], int]:
    """Plain-Python A*: 8-connected, no corner cutting, octile heuristic, flat lists."""
    h, w = blocked.shape
    wp = w + 2
    free = bytearray(np.pad(~blocked, 1).astype(np.uint8).tobytes())
    n = len(free)
    s = (start[1] + 1) * wp + start[0] + 1
    t = (goal[1] + 1) * wp + goal[0] + 1
    gx, gy = goal[0] + 1, goal[1] + 1
    moves = []
    for dx, dy in ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)):
        sides = (dy * wp, dx) if dx and dy else None
        moves.append((dy * wp + dx, SQRT2 if dx and dy else 1.0, sides))
    g = [math.inf] * n
    parent = [-1] * n
    closed = bytearray(n)
    g[s] = 0.0
    heap = [(0.0, s)]
    expanded = 0
    k = SQRT2 - 1.0
    while heap:
        _, i = heapq.heappop(heap)
        if closed[i]:
            continue
        closed[i] = 1
        expanded += 1
        if i == t:
            break
        gi = g[i]
        for off, cost, sides in moves:
            j = i + off
            if not free[j] or closed[j]:
                continue
            if sides and not (free[i + sides[0]] and free[i + sides[1]]):
                continue
            ng = gi + cost
            if ng < g[j]:
                g[j] = ng
                parent[j] = i
                y, x = divmod(j, wp)
                ax, ay = abs(x - gx), abs(y - gy)
                heapq.heappush(heap, (ng + (ax + k * ay if ax > ay else ay + k * ax), j))
    path = []
    i = t
    while i != -1:
        y, x = divmod(i, wp)
        path.append((x - 1, y - 1))
        i = parent[i]
    return path[::-1], expanded


def heapq_run(p: Problem) -> Run:
    t0 = time.perf_counter()
    path, expanded = heapq_astar(p.blocked, p.start, p.goal)
    return Run(np.array(path), expanded, time.perf_counter() - t0)


PLANNERS: dict[str, Callable[[Problem], Run]] = {
    "astar": ours("astar"),
    "improved_astar": ours("improved_astar"),
    "improved_astar/3": ours("improved_astar", direction_mode=3),
    "jps": ours("jps"),
    "jps w=1": ours("jps", weight=1.0),
    "pyastar2d": pyastar2d_run,
    "MCP_Geometric": mcp_run,
    "pathfinding": pathfinding_run,
    "heapq A*": heapq_run,
}
OURS = ("astar", "improved_astar", "improved_astar/3", "jps", "jps w=1")
LIGHT = OURS + ("pyastar2d",)  # the planners of the problems that are not ``full``
NOTES = {
    "pyastar2d": "a",
    "MCP_Geometric": "b",
    "pathfinding": "c",
}


# ---------------------------------------------------------------------------- timing
@dataclass
class Result:
    planner: str
    runs: list[Run]
    note: str = ""

    @property
    def time(self) -> float:
        return statistics.median(r.search for r in self.runs)

    @property
    def post(self) -> float | None:
        posts = [r.post for r in self.runs if r.post is not None]
        return statistics.median(posts) if posts else None


@dataclass(frozen=True)
class PathfindingCost:
    """pathfinding's speed on a small map, to skip the maps where it would take too long."""

    per_cell: float       # [s] to build its Grid, per cell
    per_expansion: float  # [s] per expansion (including its per-run grid clean-up)

    @classmethod
    def probe(cls, p: Problem) -> PathfindingCost:
        t0 = time.perf_counter()
        pathfinding_grid(p)
        build = time.perf_counter() - t0
        run = pathfinding_run(p)
        return cls(build / p.blocked.size, run.search / max(1, run.expanded or 0))

    def estimate(self, p: Problem, expansions: int) -> float:
        return self.per_cell * p.blocked.size + self.per_expansion * expansions


def bench_problem(p: Problem, pathfinding: PathfindingCost) -> dict[str, Result]:
    """Every planner on ``p``, taking turns run by run. A planner stops once it has >= REPS runs
    and spent REP_BUDGET seconds (at most MAX_REPS runs), or after a first run slower than
    SLOW_RUN. Classic A* runs first: the optimum and the pathfinding estimate need it."""
    names = list(PLANNERS) if p.full else list(LIGHT)
    results = {name: Result(name, []) for name in names}
    spent = dict.fromkeys(names, 0.0)

    def run_once(name: str) -> bool:
        """One more run; True when the planner is done."""
        res = results[name]
        t0 = time.perf_counter()
        res.runs.append(PLANNERS[name](p))
        dt = time.perf_counter() - t0
        spent[name] += dt
        if len(res.runs) == 1 and dt > SLOW_RUN:
            res.note = "1x"
            return True
        return len(res.runs) >= MAX_REPS or (len(res.runs) >= REPS and spent[name] >= REP_BUDGET)

    active = [name for name in names if name != "astar"]
    if not run_once("astar"):
        active.insert(0, "astar")
    classic = results["astar"].runs[0]
    if p.optimal is None:
        p.optimal = length_of(classic.cells)
    if "pathfinding" in active:
        estimate = pathfinding.estimate(p, classic.expanded or 0)
        if estimate > PATHFINDING_LIMIT:
            active.remove("pathfinding")
            results["pathfinding"].note = (f"skipped (estimated {estimate:.0f} s: grid build + "
                                           "one run)")
        else:
            pathfinding_grid(p)  # its input is built outside the timing, like our GridMap
    while active:
        for name in list(active):
            if run_once(name):
                active.remove(name)
    return results


# ---------------------------------------------------------------------------- output
HEADER = (f"{'planner':<17} {'map':<20} {'time ms':>9} {'x pyastar':>9} {'length':>9} "
          f"{'len/opt':>8} {'sm/A*F':>7} {'sm/aa':>7} {'expanded':>9} {'exp/s':>7} "
          f"{'post %':>7}")


def _si(v: float) -> str:
    for unit, scale in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if v >= scale:
            return f"{v / scale:.1f}{unit}"
    return f"{v:.0f}"


def smoothed_ratios(p: Problem, res: dict[str, Result], name: str) -> tuple[float, float]:
    """(smoothed / classic A* + key points + Floyd, smoothed / any-angle optimum; nan where
    there is no reference) of planner ``name`` on ``p``."""
    sm = res[name].runs[0].smoothed
    ref = res["astar"].runs[0].smoothed
    if sm is None or ref is None:
        return math.nan, math.nan
    return sm / ref, (sm / p.any_angle if p.any_angle else math.nan)


def row(p: Problem, res: dict[str, Result], name: str) -> str:
    r = res[name]
    label = name + (f" ({NOTES[name]})" if name in NOTES else "")
    if not r.runs:
        return f"{label:<17} {p.name:<20} {r.note}"
    run = r.runs[0]
    t = r.time
    length = length_of(run.cells)
    exp = "-" if run.expanded is None else str(run.expanded)
    rate = "-" if run.expanded is None else _si(run.expanded / t)
    post = r.post
    kp = f"{100 * post / t:.1f}" if post is not None else ""
    to_f, to_aa = smoothed_ratios(p, res, name)
    ratios = "".join(" " * 8 if math.isnan(v) else f" {v:>7.4f}" for v in (to_f, to_aa))
    mark = f" {r.note}" if r.note else ""
    return (f"{label:<17} {p.name:<20} {t * 1e3:>9.2f} {t / res['pyastar2d'].time:>9.2f} "
            f"{length:>9.2f} {length / p.optimal:>8.4f}{ratios} {exp:>9} {rate:>7} "
            f"{kp:>7}{mark}")


def reference_length(p: Problem, res: dict[str, Result]) -> float | None:
    """The exact any-angle optimum [cells] where the map is small enough, bounded by the shortest
    smoothed path of ours (every one is free)."""
    if len(convex_corners(p.blocked)) > AA_CORNERS:
        return None
    upper = min(r.runs[0].smoothed for n, r in res.items() if n in OURS and r.runs)
    return any_angle_length(p.blocked, p.start, p.goal, upper=upper)


@dataclass(frozen=True)
class ClassRow:
    """Medians over the problems of one map class for one of our planners."""

    planner: str
    map_class: str
    problems: int
    to_classic: float    # search time / classic A*'s
    to_pyastar: float    # search time / pyastar2d's
    total_to_classic: float  # (search + post) / classic A*'s
    sm_to_f: float       # smoothed length / classic A* + key points + Floyd
    sm_to_f_max: float
    sm_to_aa: float      # smoothed length / any-angle optimum (nan: no reference)
    with_aa: int         # problems with a reference


def _median(values: list[float]) -> float:
    vals = [v for v in values if not math.isnan(v)]
    return statistics.median(vals) if vals else math.nan


def class_rows(table: dict[str, dict[str, Result]],
               probs: list[Problem]) -> list[ClassRow]:
    out = []
    for cls in dict.fromkeys(p.map_class for p in probs):
        members = [p for p in probs if p.map_class == cls]
        for name in OURS:
            ratios = [smoothed_ratios(p, table[p.name], name) for p in members]
            classic = [table[p.name]["astar"] for p in members]
            mine = [table[p.name][name] for p in members]
            out.append(ClassRow(
                name, cls, len(members),
                _median([m.time / c.time for m, c in zip(mine, classic, strict=True)]),
                _median([m.time / table[p.name]["pyastar2d"].time
                         for m, p in zip(mine, members, strict=True)]),
                _median([(m.time + (m.post or 0)) / (c.time + (c.post or 0))
                         for m, c in zip(mine, classic, strict=True)]),
                _median([r[0] for r in ratios]), max(r[0] for r in ratios),
                _median([r[1] for r in ratios]), sum(not math.isnan(r[1]) for r in ratios)))
    return out


def print_class_rows(rows: list[ClassRow]) -> None:
    print(f"{'planner':<17} {'map class':<16} {'n':>2} {'t/A*':>6} {'t/pyastar':>9} "
          f"{'total/A*':>8} {'sm/A*F':>7} {'max':>7} {'sm/aa':>7} {'n aa':>4}")
    for r in rows:
        aa = "       " if math.isnan(r.sm_to_aa) else f"{r.sm_to_aa:>7.4f}"
        print(f"{r.planner:<17} {r.map_class:<16} {r.problems:>2} {r.to_classic:>6.3f} "
              f"{r.to_pyastar:>9.3f} {r.total_to_classic:>8.3f} {r.sm_to_f:>7.4f} "
              f"{r.sm_to_f_max:>7.4f} {aa} {r.with_aa:>4}")


# ------------------------------------------------------------------------- JIT cost
_JIT_SCRIPT = """
import time
t0 = time.perf_counter()
from service.core import search
t1 = time.perf_counter()
search.warmup()
t2 = time.perf_counter()
import numpy as np
from service.core import GridMap, plan
g = GridMap(np.zeros((8, 8), dtype=np.int8))
for planner in ("astar", "improved_astar", "jps"):
    plan(g, (0.5, 0.5), (6.5, 7.5), planner=planner)
t3 = time.perf_counter()
data = np.where(np.random.default_rng(1).random((1000, 1000)) < 0.3, 100, 0).astype(np.int8)
data[0, :] = data[:, -1] = 0  # a free border row and column: always connected
big = GridMap(data)
big.blocked(0.0)
s, e = (0.5, 0.5), (999.5, 999.5)
firsts = []
for _ in range(3):
    r = plan(big, s, e)
    firsts.append(r.search_time)
print(t2 - t1, t3 - t2, firsts[0], min(firsts[1:]))
"""


def jit_times() -> tuple[str, float, float]:
    """Cold-cache compile (fresh NUMBA_CACHE_DIR) and cache-hit start-up, each in a subprocess;
    also the first and a later search time [s] after the cache-hit start-up."""
    lines = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold cache (compile)", "warm cache (load)"):
            out = subprocess.run([sys.executable, "-c", _JIT_SCRIPT], env=env, check=True,
                                 capture_output=True, text=True).stdout.split()
            search_s, pipeline_s, first, later = (float(v) for v in out)
            lines.append(f"  {label:<22} search.warmup() {search_s:6.2f} s, rest of the plan() "
                         f"pipeline {pipeline_s:6.2f} s; then a default search on a "
                         f"1000x1000 map: first {first * 1e3:.1f} ms, later {later * 1e3:.1f} ms")
    return "\n".join(lines), first, later


# --------------------------------------------------------------------- MovingAI sweep
SEARCHES: dict[str, Callable[[np.ndarray, np.ndarray, tuple[int, int], tuple[int, int]],
                              SearchOutcome]] = {
    "classic A*": lambda blocked, _, s, g: astar_grid(blocked, s, g),
    "jps w=1 (scanning)": lambda blocked, _, s, g: jps_grid(blocked, s, g),
    "jps w=1 (JPS+ table)": lambda blocked, table, s, g: jps_grid(blocked, s, g, table=table),
}
"""The exact searches of the sweep, on a map's blocked cells and its jump table."""


def _sweep_map(map_path: Path) -> dict[str, tuple[int, int, float, int, list[str]]]:
    blocked = load_map(map_path).blocked(0.0)
    table = jump_table(blocked)
    scenarios = read_scen(map_path.with_name(map_path.name + ".scen"))
    out = {}
    for name, search in SEARCHES.items():
        ok = expanded = 0
        worst = 0.0
        bad = []
        for sc in scenarios:
            res = search(blocked, table, sc.start_cell, sc.goal_cell)
            err = abs(length_of(res.cells) - sc.optimal_length)
            expanded += res.expanded
            worst = max(worst, err)
            if err <= 1e-6:
                ok += 1
            elif len(bad) < 3:
                bad.append(f"{map_path.name}: {sc} -> {length_of(res.cells):.8f}")
        out[name] = (ok, len(scenarios), worst, expanded, bad)
    return out


def movingai_sweep() -> tuple[list[str], dict[str, bool]]:
    """Every MovingAI scenario with classic A* and exact jps: report lines and, per search,
    whether every length was optimal."""
    maps = sorted(MOVINGAI_DIR.glob("*.map"), key=lambda m: -m.stat().st_size)
    threads = min(2, os.cpu_count() or 1)
    t0 = time.perf_counter()
    with ThreadPoolExecutor(threads) as pool:  # the kernels release the GIL
        parts = list(pool.map(_sweep_map, maps))
    dt = time.perf_counter() - t0
    lines = [f"every MovingAI scenario ({len(maps)} maps), {dt:.1f} s on {threads} threads:"]
    optimal = {}
    for name in SEARCHES:
        ok = sum(p[name][0] for p in parts)
        total = sum(p[name][1] for p in parts)
        worst = max(p[name][2] for p in parts)
        expanded = sum(p[name][3] for p in parts)
        lines.append(f"  {name}: {ok}/{total} optimal within 1e-6 (worst |error| {worst:.1e}), "
                     f"{_si(expanded)} expansions")
        lines += [f"    NOT optimal: {b}" for p in parts for b in p[name][4]]
        optimal[name] = ok == total
    return lines, optimal


# ----------------------------------------------------------------------------- main
DEFAULT = "jps"


def default_planner_targets(t: Targets, table: dict[str, dict[str, Result]],
                            probs: list[Problem], rows: list[ClassRow]) -> None:
    """The service default against classic A* (+ key points + Floyd): its median search-time
    ratio over the MovingAI map classes and its worst class; the geometric mean and the time
    with post-processing beside."""
    movingai = {p.map_class for p in probs if "#" in p.name}
    mine = [r for r in rows if r.planner == DEFAULT and r.map_class in movingai]
    per_class = ", ".join(f"{r.map_class} {r.to_classic:.2f}" for r in mine)
    t.check(f"MovingAI classes: default ({DEFAULT}) search time / classic A*'s, median class "
            f"({per_class})", statistics.median(r.to_classic for r in mine), "<=",
            DEFAULT_MEDIAN_TARGET, "x")
    worst = max(mine, key=lambda r: r.to_classic)
    t.check(f"MovingAI classes: default / classic A*, worst class ({worst.map_class}; with "
            f"post-processing {worst.total_to_classic:.3f}x)", worst.to_classic, "<=",
            DEFAULT_WORST_TARGET, "x")
    classic = sum(table[p.name]["astar"].time for p in probs)
    total = sum(table[p.name][DEFAULT].time for p in probs)
    geo = math.exp(statistics.mean(math.log(table[p.name]["astar"].time
                                            / table[p.name][DEFAULT].time) for p in probs))
    t.check(f"all {len(probs)} problems: classic A*'s total search time / the default's "
            f"(geometric mean of the per-problem speed-ups {geo:.1f}x)", classic / total, ">=",
            3, "x")
    for r in rows:
        if r.planner == DEFAULT:
            t.check(f"{r.map_class}: default smoothed length / classic A* + key points + "
                    "Floyd, median", r.sm_to_f, "<=", 1.01, "x")
    worst_len = max(r.sm_to_f_max for r in rows if r.planner == DEFAULT)
    t.check("all problems: default smoothed length / classic A* + key points + Floyd, worst",
            worst_len, "<=", 1.05, "x")


EXACT = ("astar", "jps w=1", "pyastar2d")


def exact_random_maps(table: dict[str, dict[str, Result]], probs: list[Problem]
                      ) -> dict[str, dict[str, float]]:
    """Exact A* and exact jps against pyastar2d on random-1000 and on ``EXACT_SEEDS`` more
    random 1000x1000 maps (the three taking turns, median of ``REPS``): time ratios per map,
    printed as a table."""
    maps = {"random-1000": next(p for p in probs if p.name == "random-1000")}
    for seed in EXACT_SEEDS:
        blocked = random_map(1000, SEED + 1000 + seed)
        maps[f"random-1000/{seed}"] = Problem(f"random-1000/{seed}", blocked,
                                              *corner_endpoints(blocked))
    ratios = {}
    print("\nExact search on random 1000x1000 maps (30 % blocked, corner to corner; time = "
          "search_time, pyastar2d's call; median of the runs). jps reads the map's JPS+ jump "
          "table where it pays (GridMap.jump_table; 'JPS+' no: jumps under 2 cells on average, "
          "the search scans, or runs classic A* where the map is scattered: jps.scattered), "
          "built once per stored map (table ms: the build and that decision, "
          "not in jps ms: a plan on a stored map reuses them; (jps+t)/py: a plan that had to "
          "build it):")
    print(f"{'map':<16} {'A* ms':>8} {'jps ms':>8} {'JPS+':>5} {'table ms':>8} {'pyastar ms':>10} "
          f"{'A*/py':>6} {'jps/py':>6} {'(jps+t)/py':>10}")
    for name, p in maps.items():
        if name in table:
            times = {k: table[name][k].time for k in EXACT}
        else:
            runs: dict[str, list[float]] = {k: [] for k in EXACT}
            for _ in range(REPS):
                for k in EXACT:
                    runs[k].append(PLANNERS[k](p).search)
            times = {k: statistics.median(v) for k, v in runs.items()}
        ref = times["pyastar2d"]
        ratios[name] = {k: times[k] / ref for k in EXACT[:2]}
        used = "yes" if p.grid.jump_table(0.0) is not None else "no"
        print(f"{name:<16} {times['astar'] * 1e3:>8.2f} {times['jps w=1'] * 1e3:>8.2f} "
              f"{used:>5} {p.table_time * 1e3:>8.2f} {ref * 1e3:>10.2f} "
              f"{ratios[name]['astar']:>6.2f} {ratios[name]['jps w=1']:>6.2f} "
              f"{(times['jps w=1'] + p.table_time) / ref:>10.2f}")
    return ratios


def exact_search_targets(t: Targets, table: dict[str, dict[str, Result]],
                         ratios: dict[str, dict[str, float]]) -> None:
    for label, key in (("exact A*", "astar"), ("exact jps (w=1)", "jps w=1")):
        worst = max(ratios, key=lambda m: ratios[m][key])
        t.check(f"random 1000x1000 maps ({len(ratios)}): {label} time / pyastar2d's, worst "
                f"({worst}; goal {EXACT_GOAL}x)", ratios[worst][key], "<=", 1, "x")
    res = table["rooms-1000"]
    t.check("rooms-1000: exact search (jps w=1) time / pyastar2d's",
            res["jps w=1"].time / res["pyastar2d"].time, "<=", 1, "x")


def any_angle_targets(t: Targets, table: dict[str, dict[str, Result]],
                      probs: list[Problem]) -> None:
    with_ref = [p for p in probs if p.any_angle]
    ratios = [smoothed_ratios(p, table[p.name], DEFAULT)[1] for p in with_ref]
    classic = [smoothed_ratios(p, table[p.name], "astar")[1] for p in with_ref]
    t.check(f"default smoothed length / exact any-angle optimum, median of the {len(with_ref)} "
            f"problems small enough (max {max(ratios):.4f}; classic A* + key points + Floyd "
            f"{statistics.median(classic):.4f})", statistics.median(ratios), "<=", 1.02, "x")


def paper_targets(t: Targets, table: dict[str, dict[str, Result]],
                  probs: dict[str, Problem]) -> None:
    """The paper pipeline's targets (classic against pyastar2d, improved A* speed)."""
    for m in ("random-1000", "rooms-1000"):
        res, p = table[m], probs[m]
        ref = res["pyastar2d"].time
        a, imp = res["astar"], res["improved_astar"]
        fewer = a.runs[0].expanded / max(1, imp.runs[0].expanded)
        kp = imp.post / imp.time if imp.post is not None else float("nan")
        ratio = length_of(imp.runs[0].cells) / p.optimal
        t.check(f"{m}: classic A* time / pyastar2d's", a.time / ref, "<=", 2, "x")
        t.check(f"{m}: improved A* time / pyastar2d's", imp.time / ref, "<=", 0.5, "x")
        t.check(f"{m}: classic A* expansions / improved A*'s (its length {ratio:.4f} x "
                "optimal)", fewer, ">=", 3, "x")
        t.check(f"{m}: key points + Floyd / improved search time", 100 * kp, "<", 10, "%")


def main() -> int:
    """Print every table and the targets; 1 when a target is missed."""
    t_start = time.perf_counter()
    print(f"load average at start: {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs)")
    from service.core import anyangle, floyd, jps, keypoints, metrics, search
    for module in (search, jps, keypoints, floyd, anyangle, metrics):
        module.warmup()
    probs = problems()
    pathfinding = PathfindingCost.probe(probs[0])  # on random-100
    table: dict[str, dict[str, Result]] = {}
    print(HEADER)
    for p in probs:
        table[p.name] = res = bench_problem(p, pathfinding)
        p.any_angle = reference_length(p, res)
        for name in res:
            print(row(p, res, name), flush=True)
        print()
    print("(a) pyastar2d lets diagonals cut corners and costs them 1: an easier problem; it also "
          "slips through diagonal gaps, so on dense maps (random512-40) its route is another "
          "one altogether. Its length is measured here with diagonal sqrt 2.\n"
          "(b) MCP_Geometric is a Dijkstra over 8 neighbours that also cuts corners; no "
          "expansion count.\n"
          "(c) pathfinding (same move model as ours) is skipped where building its grid and one "
          f"run would take more than ~{PATHFINDING_LIMIT:.0f} s (estimated from random-100: "
          f"{pathfinding.per_cell * 1e6:.1f} us per cell, {_si(1 / pathfinding.per_expansion)} "
          "expansions/s, times our A*'s expansions).\n"
          f"'1x': a single run (the first took > {SLOW_RUN:.0f} s).\n"
          "Ours: time = PlanResult.search_time; post % = post-processing time / search time; "
          "len/opt (raw path) against the .scen optimum (MovingAI) or our exact A*.")
    rows = class_rows(table, probs)
    print("\nPer map class (medians over its problems; t = search time; total = search + "
          "post-processing; sm = smoothed length; A*F = classic A* + key points + Floyd; "
          "aa = exact any-angle optimum, on the 'n aa' problems small enough):")
    print_class_rows(rows)
    builds: dict[str, list[float]] = {}  # per map (a MovingAI map's scenarios share it)
    used: dict[str, bool] = {}
    for p in probs:
        key = p.map_class if "#" in p.name else p.name
        builds.setdefault(key, []).append(p.table_time)
        used[key] = p.grid.jump_table(0.0) is not None
    print("\nJPS+ jump table (8 bytes per cell), built once per stored map and inflation "
          "(GridMap.jump_table; outside the times above, every later plan reuses it; kept where "
          "it pays, '*'), ms: " + ", ".join(f"{m}{'*' if used[m] else ''} "
                                           f"{statistics.median(v) * 1e3:.1f}"
                                           for m, v in builds.items()))
    print("\nJIT (numba), once:")
    jit, first, later = jit_times()
    print(jit)
    exact = exact_random_maps(table, probs)
    sweep, optimal = movingai_sweep()
    print("\n".join(sweep))
    t = Targets()
    default_planner_targets(t, table, probs, rows)
    exact_search_targets(t, table, exact)
    any_angle_targets(t, table, probs)
    paper_targets(t, table, {p.name: p for p in probs})
    t.check(f"first default search after warmup(), pays no JIT (later {later * 1e3:.1f} ms; a "
            "compile takes seconds)", first * 1e3, "<", 250, "ms")
    for name, ok in optimal.items():
        t.check(f"{name}: MovingAI scenarios not optimal", 0 if ok else 1, "<=", 0)
    print()
    t.print()
    print(f"load average at end: {os.getloadavg()[0]:.2f}; planners bench took "
          f"{time.perf_counter() - t_start:.0f} s")
    return t.exit_code()


if __name__ == "__main__":
    sys.exit(main())
