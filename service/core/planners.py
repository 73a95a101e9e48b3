"""Global planners: classic 8-connected A* (the reference), the paper's improved A* and the
default, jump point search with any-angle shortening.

* ``astar``: exact A* (:func:`~service.core.search.astar_grid`), key points, Floyd.
* ``improved_astar``: the paper's pipeline (reduced directions, adaptive weight, key points,
  Floyd), reproducible as published.
* ``jps`` (the default): jump point search (:func:`~service.core.jps.jps_grid`, exact with
  ``weight`` 1; with ``weight`` w > 1 its raw path costs at most w times the optimum; on
  scattered maps classic or weighted A*, skipping the stored map's dead ends,
  :meth:`GridMap.dead_ends <service.core.grid.GridMap.dead_ends>`), key points, Floyd, then
  the bends pulled tight (:func:`~service.core.anyangle.tauten`, ``any_angle``).

All share one pipeline: inflate the grid by ``robot_radius + safety_margin``, check the
endpoints, search, then the optional post-processing, and measure every polyline. Every segment
of the three polylines keeps the inflation radius from every obstacle square, exactly: the
search's steps by the exact inflation (:mod:`service.core.grid`), the shortcuts by the test of
:class:`~service.core.metrics.SafeDistance` (``exact_safe_distance``, on by default).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .anyangle import tauten
from .cancel import CancelToken
from .errors import (
    GoalOccupied,
    GoalOutsideMap,
    InvalidOptions,
    PlanningError,
    StartOccupied,
    StartOutsideMap,
)
from .floyd import floyd_shorten
from .grid import GridMap
from .jps import jps_grid
from .keypoints import select_key_points
from .metrics import PathMeter, Polylines, SafeDistance
from .options import PlannerOptions
from .result import PlanResult
from .search import astar_grid

PLANNERS = ("astar", "improved_astar", "jps")
DEFAULT_PLANNER = "jps"


def _endpoint_cell(grid: GridMap, blocked: np.ndarray, point: tuple[float, float],
                   which: str) -> tuple[int, int]:
    try:
        x, y = float(point[0]), float(point[1])
    except (TypeError, ValueError, IndexError) as exc:
        raise InvalidOptions(f"{which} must be a world point (x, y) [m], got {point!r}",
                             field=which, value=point) from exc
    if not (np.isfinite(x) and np.isfinite(y)):
        raise InvalidOptions(f"{which} must be finite, got ({x}, {y})", field=which, value=(x, y))
    cx, cy = grid.world_to_cell(x, y)
    if not grid.contains_cell(cx, cy):
        err: type[PlanningError] = StartOutsideMap if which == "start" else GoalOutsideMap
        raise err(f"{which} ({x:.3f}, {y:.3f}) is outside the map (cell ({cx}, {cy}) of "
                  f"{grid.width}x{grid.height})", field=which, value=(x, y))
    if blocked[cy, cx]:
        err = StartOccupied if which == "start" else GoalOccupied
        what = ("an obstacle" if grid.occupied[cy, cx]
                else "within the inflation radius of an obstacle")
        raise err(f"{which} ({x:.3f}, {y:.3f}) is {what} (cell ({cx}, {cy}))",
                  field=which, value=(x, y))
    return cx, cy


@dataclass(frozen=True)
class GridPlanner:
    """A :class:`~service.core.interfaces.GlobalPlanner` over the inflated grid.

    ``name`` is one of :data:`PLANNERS` (module docstring).
    """

    name: str
    options: PlannerOptions = PlannerOptions()

    def __post_init__(self) -> None:
        if self.name not in PLANNERS:
            raise InvalidOptions(f"planner must be one of {PLANNERS}, got {self.name!r}",
                                 field="planner", value=self.name)

    def plan(self, grid: GridMap, start: tuple[float, float], goal: tuple[float, float],
             cancel: CancelToken | None = None) -> PlanResult:
        opts = self.options
        token = cancel if cancel is not None else CancelToken()
        if opts.time_budget is not None:
            budget_end = time.monotonic() + opts.time_budget
            if token.deadline is None or budget_end < token.deadline:
                token.deadline = budget_end
        t0 = time.perf_counter()
        blocked = grid.blocked(opts.inflation_radius)
        s = _endpoint_cell(grid, blocked, start, "start")
        g = _endpoint_cell(grid, blocked, goal, "goal")
        if self.name == "jps":
            outcome = jps_grid(blocked, s, g, weight=opts.weight, cancel=token,
                               table=grid.jump_table(opts.inflation_radius),
                               dead=grid.dead_ends(opts.inflation_radius))
        else:
            improved = self.name == "improved_astar"
            outcome = astar_grid(
                blocked, s, g,
                directions=opts.direction_mode if improved else 8,
                heuristic_factor=opts.heuristic_factor if improved else 0.0,
                fallback=opts.fallback,
                cancel=token,
            )
        t1 = time.perf_counter()
        raw = outcome.cells.astype(float)
        safety = SafeDistance(grid, opts.inflation_radius if opts.exact_safe_distance else 0.0)
        key = select_key_points(blocked, raw, safety) if opts.key_points else raw
        smooth = floyd_shorten(blocked, key, safety) if opts.floyd else key
        if self.name == "jps" and opts.any_angle:
            smooth = tauten(blocked, smooth, safety)
        lines = Polylines.of(grid, (raw, key, smooth))
        path_w, key_w, smooth_w = lines.parts()
        t2 = time.perf_counter()
        stats = PathMeter(grid).measure(lines)
        return PlanResult(
            planner=self.name,
            cells=outcome.cells,
            path=path_w,
            key_points=key_w,
            smoothed=smooth_w,
            path_stats=stats[0],
            key_points_stats=stats[1],
            smoothed_stats=stats[2],
            expanded=outcome.expanded,
            fallback=outcome.fallback,
            search_time=t1 - t0,
            postprocess_time=t2 - t1,
        )


def plan(grid: GridMap, start: tuple[float, float], goal: tuple[float, float],
         planner: str = DEFAULT_PLANNER, cancel: CancelToken | None = None,
         **options: object) -> PlanResult:
    """Plan on ``grid`` from world ``start`` to ``goal`` [m]; ``options`` are
    :class:`PlannerOptions` fields. Raises a :class:`~service.core.errors.PlanningError`."""
    if not isinstance(grid, GridMap):
        raise PlanningError(f"grid must be a GridMap, got {type(grid).__name__}", field="grid")
    planner_ = GridPlanner(planner, PlannerOptions.from_kwargs(**options))
    return planner_.plan(grid, start, goal, cancel)
