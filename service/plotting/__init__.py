"""Pictures of maps and plans (matplotlib lives here only; install the ``viz`` extra).

The ``draw_*`` functions take a matplotlib ``Axes`` so that callers can compose their own
figures; everything is in world coordinates [m] with the origin at the lower left.
``plot_plan`` / ``plot_comparison`` write PNG files. Figures are built with
``matplotlib.figure.Figure`` directly (Agg canvas): no pyplot, no display, no global state.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from service.core import GridMap, PlanResult

# free, inflated (blocked only by the safety radius), unknown, occupied
MAP_COLOURS = ListedColormap(["#ffffff", "#f3d9d0", "#a8a8a8", "#262626"])
RAW_STYLE = {"color": "#1f77b4", "linewidth": 1.0, "alpha": 0.8}
KEY_STYLE = {"color": "#ff7f0e", "marker": "o", "markersize": 4, "linestyle": "none"}
SMOOTH_STYLE = {"color": "#d62728", "linewidth": 2.0}


def map_extent(grid: GridMap) -> tuple[float, float, float, float]:
    """``(left, right, bottom, top)`` of the map in world coordinates [m]."""
    x0, y0, _ = grid.origin
    width, height = grid.size_m
    return x0, x0 + width, y0, y0 + height


def draw_map(ax: Axes, grid: GridMap, inflation_radius: float = 0.0) -> None:
    """Occupied cells dark, unknown grey, free white; with ``inflation_radius`` [m] > 0 the free
    cells blocked by inflation are light red."""
    codes = np.zeros(grid.shape, dtype=np.int8)
    if inflation_radius > 0:
        codes[grid.blocked(inflation_radius) & ~grid.occupied] = 1
    codes[grid.data < 0] = 2
    codes[grid.data >= grid.occupied_thresh] = 3
    ax.imshow(codes, cmap=MAP_COLOURS, vmin=0, vmax=3, origin="lower", extent=map_extent(grid),
              interpolation="nearest")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def draw_path(ax: Axes, points: np.ndarray, label: str | None = None, **style: Any) -> None:
    """A polyline through world ``points`` ``(N, 2)`` [m]."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    ax.plot(p[:, 0], p[:, 1], label=label, **style)


def draw_points(ax: Axes, points: np.ndarray, label: str | None = None, **style: Any) -> None:
    """Markers at world ``points`` ``(N, 2)`` [m]."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    ax.scatter(p[:, 0], p[:, 1], label=label, zorder=3, **style)


def draw_obstacles(ax: Axes, discs: np.ndarray, label: str | None = None,
                   **style: object) -> None:
    """Circles for ``discs`` ``(N, 3)`` of world ``x, y, radius`` [m]."""
    style = {"facecolor": "#9467bd", "edgecolor": "#4b2d73", "alpha": 0.6, **style}
    for i, (x, y, r) in enumerate(np.asarray(discs, dtype=float).reshape(-1, 3)):
        ax.add_patch(Circle((x, y), r, label=label if i == 0 else None, **style))


def draw_plan(ax: Axes, grid: GridMap, result: PlanResult, inflation_radius: float = 0.0) -> None:
    """Map, raw path, key points, smoothed path, start and goal, with the lengths in the legend."""
    draw_map(ax, grid, inflation_radius)
    draw_path(ax, result.path, f"raw path {result.path_stats.length:.2f} m", **RAW_STYLE)
    draw_path(ax, result.key_points, f"{len(result.key_points)} key points "
              f"({result.key_points_stats.length:.2f} m)", **KEY_STYLE)
    draw_path(ax, result.smoothed, f"smoothed {result.smoothed_stats.length:.2f} m",
              **SMOOTH_STYLE)
    draw_points(ax, result.path[:1], "start", marker="s", s=60, color="#2ca02c")
    draw_points(ax, result.path[-1:], "goal", marker="*", s=140, color="#d4a017")
    # below the x label (the pad is in font sizes, so it does not depend on the panel's size)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), borderaxespad=4.2, ncol=3,
              fontsize=7, frameon=False)


def plot_plan(grid: GridMap, result: PlanResult, path: str | Path, title: str | None = None,
              inflation_radius: float = 0.0) -> Path:
    """Write a PNG of one plan (see :func:`draw_plan`) and return its path."""
    return plot_comparison(grid, [result], path, title, inflation_radius)


def plot_comparison(grid: GridMap, results: Sequence[PlanResult], path: str | Path,
                    title: str | None = None, inflation_radius: float = 0.0) -> Path:
    """Write a PNG with one panel per plan, side by side, titled by planner and expansions."""
    aspect = grid.height / grid.width
    panel = 5.5
    fig = Figure(figsize=(panel * len(results), panel * min(max(aspect, 0.4), 2.0) + 0.6))
    axes = fig.subplots(1, len(results), squeeze=False)[0]
    for ax, result in zip(axes, results, strict=True):
        draw_plan(ax, grid, result, inflation_radius)
        ax.set_title(f"{result.planner}: {result.expanded} expanded, "
                     f"{1e3 * result.planning_time:.1f} ms", fontsize=9)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    return out
