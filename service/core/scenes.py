"""The paper's experiment scenes (section 5), generated from fixed seeds, and the random obstacles
unknown to the global planner.

Readings of the paper chosen here:

* "Scene 1 is a 25x25 raster map, start S(26,2), end T(2,26)": the 25x25 free interior inside a
  one-cell border wall makes a 27x27 grid whose 1-based coordinates run 1..27, the walls at 1 and
  27, so S(26,2) is the bottom-right interior cell and T(2,26) the top-left one (scene 2: 30x30,
  S(31,2) -> T(2,31); scene 3: 35x35, S(36,2) -> T(2,36)). Paper cell ``(i, j)`` is grid cell
  ``(i - 1, j - 1)`` (``x`` = column to the right, ``y`` = row upwards, row 0 at the bottom as in
  ``nav_msgs/OccupancyGrid``), resolution 1 m, origin ``(0, 0)``: world point
  ``(i - 0.5, j - 0.5)``.
* "Fixed obstacles accounted for nearly 30%" (35%, 38%) of a "carefully normalized random
  obstacle environment": exactly ``round(fraction * n * n)`` interior cells, as random
  axis-aligned blocks of 1 to ``max_block`` (3) cells per side dropped uniformly (overlaps
  allowed, a block that would overshoot the count or cover the start or goal cell is skipped).
  Blocks rather than single cells: the paper's path lengths (34.67 m for a 33.9 m diagonal) need
  open stretches that uniformly scattered single cells at 30-38 % do not leave. The draw is
  repeated with the next seed (``1000 * number``, ``+ 1``...) until both classic and improved A*
  find a path for the scene's robot radius and the shortest (classic A*) path is at most
  ``max_detour`` (1.12) times the start-goal distance, since the paper's lengths are 1.02-1.04
  times it (the seed used is recorded).
* The robot starts facing the goal (the paper does not say).
* "Random obstacles": discs of ``radius`` unknown to the planner, centred on or near the global
  path (a uniform arc-length position, shifted sideways by at most ``max_offset``), in a free cell,
  at least ``keep_away`` from the start and goal and not overlapping each other; a set is kept only
  when the map with the discs added still has a path (so the robot can always arrive, possibly
  after re-planning).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .errors import InvalidOptions, PlanningError
from .grid import GridMap
from .planners import plan
from .types import Obstacle


@dataclass(frozen=True)
class SceneSpec:
    """A paper scene: ``interior`` cells per side, fixed obstacle ``fraction``, base ``seed``."""

    number: int
    interior: int
    fraction: float
    seed: int

    @property
    def size(self) -> int:
        """Cells per side including the border wall."""
        return self.interior + 2

    @property
    def start_paper(self) -> tuple[int, int]:
        """The paper's 1-based start cell, e.g. S(26, 2)."""
        return self.interior + 1, 2

    @property
    def goal_paper(self) -> tuple[int, int]:
        """The paper's 1-based goal cell, e.g. T(2, 26)."""
        return 2, self.interior + 1


PAPER_SCENES = (SceneSpec(1, 25, 0.30, 1), SceneSpec(2, 30, 0.35, 2), SceneSpec(3, 35, 0.38, 3))
SCENE_ROBOT_RADIUS = 0.2  # [m], with the planner's safety margin below: the connectivity check
SCENE_SAFETY_MARGIN = 0.1  # [m]


@dataclass(frozen=True)
class Scene:
    """A generated scene: its ``spec``, ``grid``, world ``start`` (x, y, theta) and ``goal``
    (x, y), the ``seed`` that produced it and the actual obstacle ``fraction`` of the interior."""

    spec: SceneSpec
    grid: GridMap
    start: tuple[float, float, float]
    goal: tuple[float, float]
    seed: int
    fraction: float


def paper_cell_to_world(i: int, j: int) -> tuple[float, float]:
    """World centre [m] of the paper's 1-based cell ``(i, j)`` (1 m cells, origin 0)."""
    return i - 0.5, j - 0.5


@lru_cache(maxsize=16)
def make_scene(number: int, *, robot_radius: float = SCENE_ROBOT_RADIUS,
               safety_margin: float = SCENE_SAFETY_MARGIN, max_block: int = 3,
               max_detour: float = 1.12, max_attempts: int = 1000) -> Scene:
    """Paper scene ``number`` (1, 2 or 3), connected for a robot of ``robot_radius`` [m]."""
    specs = {s.number: s for s in PAPER_SCENES}
    if number not in specs:
        raise InvalidOptions(f"scene must be one of {sorted(specs)}, got {number!r}",
                             field="scene", value=number)
    return generate_scene(specs[number], robot_radius=robot_radius, safety_margin=safety_margin,
                          max_block=max_block, max_detour=max_detour, max_attempts=max_attempts)


def generate_scene(spec: SceneSpec, *, robot_radius: float = SCENE_ROBOT_RADIUS,
                   safety_margin: float = SCENE_SAFETY_MARGIN, max_block: int = 3,
                   max_detour: float = 1.12, max_attempts: int = 1000) -> Scene:
    """A scene in the paper's style from ``spec`` (its size, obstacle fraction and seed; the
    start in the bottom-right and the goal in the top-left corner cell), connected for a robot
    of ``robot_radius`` [m] with a shortest path at most ``max_detour`` times the straight line."""
    n, size = spec.interior, spec.size
    start_cell = (spec.start_paper[0] - 1, spec.start_paper[1] - 1)
    goal_cell = (spec.goal_paper[0] - 1, spec.goal_paper[1] - 1)
    start_xy = paper_cell_to_world(*spec.start_paper)
    goal_xy = paper_cell_to_world(*spec.goal_paper)
    count = round(spec.fraction * n * n)
    for attempt in range(max_attempts):
        seed = spec.seed * 1000 + attempt
        data = np.zeros((size, size), dtype=np.int8)
        data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
        data[1:-1, 1:-1] = 100 * _blocks(n, count, max_block, np.random.default_rng(seed),
                                         (start_cell, goal_cell))
        grid = GridMap(data, 1.0)
        shortest = _path_length(grid, start_xy, goal_xy, "astar", robot_radius, safety_margin)
        if shortest <= max_detour * math.dist(start_xy, goal_xy) and math.isfinite(
                _path_length(grid, start_xy, goal_xy, "improved_astar", robot_radius,
                             safety_margin)):
            yaw = math.atan2(goal_xy[1] - start_xy[1], goal_xy[0] - start_xy[0])
            return Scene(spec, grid, (*start_xy, yaw), goal_xy, seed, count / (n * n))
    raise PlanningError(f"no connected scene {spec.number} within the detour in {max_attempts} "
                        "attempts", field="scene", value=spec.number)


def _blocks(n: int, count: int, max_block: int, rng: np.random.Generator,
            keep_free: tuple[tuple[int, int], ...]) -> np.ndarray:
    """``(n, n)`` bool interior with exactly ``count`` cells covered by random blocks."""
    inner = np.zeros((n, n), dtype=bool)
    free = [(x - 1, y - 1) for x, y in keep_free]
    while int(inner.sum()) < count:
        w, h = (int(v) for v in rng.integers(1, max_block + 1, size=2))
        x, y = int(rng.integers(0, n - w + 1)), int(rng.integers(0, n - h + 1))
        if any(x <= fx < x + w and y <= fy < y + h for fx, fy in free):
            continue
        trial = inner.copy()
        trial[y:y + h, x:x + w] = True
        if int(trial.sum()) <= count:
            inner = trial
    return inner


def _path_length(grid: GridMap, start: tuple[float, float], goal: tuple[float, float],
                 planner: str, robot_radius: float, safety_margin: float) -> float:
    """Raw path length [m] of ``planner``, ``inf`` when there is no path."""
    try:
        return plan(grid, start, goal, planner=planner, robot_radius=robot_radius,
                    safety_margin=safety_margin).length
    except PlanningError:
        return math.inf


def place_unknown_obstacles(grid: GridMap, path: np.ndarray, k: int, *, seed: int,
                            radius: float = 0.3, max_offset: float = 0.3,
                            keep_away: float = 1.5, robot_radius: float = SCENE_ROBOT_RADIUS,
                            safety_margin: float = SCENE_SAFETY_MARGIN,
                            max_attempts: int = 2000) -> list[Obstacle]:
    """``k`` static disc obstacles of ``radius`` [m] on or near the world polyline ``path``
    ``(N, 2)`` (start to goal); see the module docstring. Deterministic for a ``seed``."""
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    if k < 0 or len(p) < 2:
        raise InvalidOptions("need k >= 0 and a path of at least two points", field="k", value=k)
    seg = np.diff(p, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    total = float(cum[-1])
    start, goal = p[0], p[-1]
    if total <= 2 * keep_away:
        raise InvalidOptions(f"path of {total:.2f} m is too short to keep {keep_away} m from its "
                             "ends", field="path", value=total)
    rng = np.random.default_rng(seed)
    placed: list[np.ndarray] = []
    for _ in range(max_attempts):
        if len(placed) == k:
            break
        s = rng.uniform(keep_away, total - keep_away)
        i = min(int(np.searchsorted(cum, s, side="right")) - 1, len(seg) - 1)
        along = seg[i] / seg_len[i]
        centre = p[i] + along * (s - cum[i]) + np.array([-along[1], along[0]]) * \
            rng.uniform(-max_offset, max_offset)
        cx, cy = grid.world_to_cell(centre[0], centre[1])
        if not grid.contains_cell(cx, cy) or grid.occupied[cy, cx]:
            continue
        if min(np.hypot(*(centre - start)), np.hypot(*(centre - goal))) < keep_away + radius:
            continue
        if any(np.hypot(*(centre - q)) < 2 * radius for q in placed):
            continue
        discs = np.array([(*q, radius) for q in [*placed, centre]])
        if math.isfinite(_path_length(grid.with_discs(discs), tuple(start), tuple(goal),
                                      "improved_astar", robot_radius, safety_margin)):
            placed.append(centre)
    if len(placed) < k:
        raise PlanningError(f"could place only {len(placed)} of {k} obstacles keeping a path",
                            field="k", value=k)
    return [Obstacle(float(x), float(y), float(radius)) for x, y in placed]
