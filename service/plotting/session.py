"""Picture of a navigation session driven over the robot link (``make demo``): built from what
the service reports (``GET /v1/robots/{id}``) as plain arrays, on the primitives of
:mod:`service.plotting`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from service.core import GridMap
from service.plotting import (
    KEY_STYLE,
    SMOOTH_STYLE,
    draw_map,
    draw_obstacles,
    draw_path,
    draw_points,
)
from service.plotting.navigation import TRAJECTORY_STYLE, _legend_below, _save


def plot_session(grid: GridMap, *, global_path: np.ndarray, key_points: np.ndarray,
                 trajectory: np.ndarray, obstacles: np.ndarray, path: str | Path,
                 followed: np.ndarray | None = None, title: str | None = None) -> Path:
    """Write a PNG: the map, the first ``global_path`` and its ``key_points`` ``(N, 2)``, the
    path ``followed`` at the end when re-plans changed it, the unknown ``obstacles`` ``(M, 3)``
    (x, y, radius) and the robot's ``trajectory`` ``(K, 2)`` [m]."""
    fig = Figure(figsize=(6.4, 7.0))
    ax = fig.subplots()
    draw_map(ax, grid)
    g = np.asarray(global_path, dtype=float).reshape(-1, 2)
    length = float(np.hypot(*np.diff(g, axis=0).T).sum()) if len(g) > 1 else 0.0
    draw_path(ax, g, f"global path {length:.2f} m", **{**SMOOTH_STYLE, "linewidth": 1.2,
                                                        "linestyle": "--"})
    draw_path(ax, key_points, f"{len(key_points)} key points", **KEY_STYLE)
    if followed is not None and not np.array_equal(followed, g):
        draw_path(ax, followed, "re-planned path", color="#e377c2", linewidth=1.2,
                  linestyle=":")
    if len(obstacles):
        draw_obstacles(ax, obstacles, "unknown obstacles")
    t = np.asarray(trajectory, dtype=float).reshape(-1, 2)
    travelled = float(np.hypot(*np.diff(t, axis=0).T).sum()) if len(t) > 1 else 0.0
    draw_path(ax, t, f"robot {travelled:.2f} m", **TRAJECTORY_STYLE)
    draw_points(ax, g[:1], "start", marker="s", s=60, color="#2ca02c")
    draw_points(ax, g[-1:], "goal", marker="*", s=140, color="#d4a017")
    if title:
        ax.set_title(title, fontsize=9)
    _legend_below(ax)
    fig.tight_layout()
    return _save(fig, path)
