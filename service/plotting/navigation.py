"""Pictures of simulated runs: trajectories, velocity profiles and the paper's figure panels.

Built on the primitives of :mod:`service.plotting` (``draw_map``, ``draw_path``...), with
``matplotlib.figure.Figure`` directly (no pyplot, no global state).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from service.core import GridMap
from service.offline import Outcome
from service.plotting import (
    KEY_STYLE,
    RAW_STYLE,
    SMOOTH_STYLE,
    draw_map,
    draw_obstacles,
    draw_path,
    draw_points,
)

TRAJECTORY_STYLE = {"color": "#2ca02c", "linewidth": 1.8}
EVENT_STYLE = {"replan": ("D", "#e377c2"), "recovery": ("x", "#8c564b"),
               "failed": ("X", "#d62728")}


def _save(fig: Figure, path: str | Path) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    return out


def _legend_below(ax: Axes) -> None:
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), borderaxespad=4.2, ncol=3,
              fontsize=7, frameon=False)


def draw_run(ax: Axes, grid: GridMap, outcome: Outcome, label: str = "robot") -> None:
    """Map, the followed global path, the unknown obstacles, the robot's trajectory, the
    recovery/replan events, start and goal."""
    draw_map(ax, grid)
    plan = outcome.final_plan or outcome.plan
    if plan is not None:
        draw_path(ax, plan.smoothed, f"global path {plan.smoothed_stats.length:.2f} m",
                  **{**SMOOTH_STYLE, "linewidth": 1.0, "linestyle": "--"})
    if outcome.obstacles:
        draw_obstacles(ax, np.array([(o.x, o.y, o.radius) for o in outcome.obstacles]),
                       "unknown obstacles")
        t = outcome.travel_time
        for o in outcome.obstacles:
            if o.vx or o.vy:
                draw_path(ax, np.array([(o.x, o.y), (o.x + o.vx * t, o.y + o.vy * t)]),
                          color="#4b2d73", linewidth=0.8, linestyle=":")
    traj = outcome.trajectory
    draw_path(ax, traj[:, 1:3], f"{label} {outcome.travelled_length:.2f} m, "
              f"{outcome.travel_time:.1f} s", **TRAJECTORY_STYLE)
    for kind, (marker, colour) in EVENT_STYLE.items():
        times = [e.t for e in outcome.events if e.kind == kind]
        if times:
            idx = np.clip(np.searchsorted(traj[:, 0], times), 0, len(traj) - 1)
            draw_points(ax, traj[idx, 1:3], kind, marker=marker, s=40, color=colour)
    draw_points(ax, traj[:1, 1:3], "start", marker="s", s=60, color="#2ca02c")
    if plan is not None:
        draw_points(ax, plan.smoothed[-1:], "goal", marker="*", s=140, color="#d4a017")
    _legend_below(ax)


def plot_run(grid: GridMap, outcome: Outcome, path: str | Path, title: str | None = None) -> Path:
    """Write a PNG of one run (see :func:`draw_run`)."""
    fig = Figure(figsize=(6.0, 6.6))
    ax = fig.subplots()
    draw_run(ax, grid, outcome)
    verdict = "reached" if outcome.success else f"failed: {outcome.reason}"
    ax.set_title(title or f"{verdict}; {outcome.replans} replans, {outcome.recoveries} "
                          f"recoveries, min clearance {outcome.min_clearance:.3f} m", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def plot_paper_paths(grid: GridMap, panels: Sequence[tuple[str, np.ndarray, str]],
                     path: str | Path, title: str | None = None,
                     obstacles: np.ndarray | None = None) -> Path:
    """The paper's path figures: one panel per ``(title, world polyline (N, 2), style)``
    with ``style`` one of ``"raw"``, ``"key"``, ``"smooth"``, ``"trajectory"``; ``obstacles``
    ``(M, 3)`` discs drawn on every panel."""
    styles = {"raw": RAW_STYLE, "key": {**KEY_STYLE, "linestyle": "-", "linewidth": 1.0},
              "smooth": SMOOTH_STYLE, "trajectory": TRAJECTORY_STYLE}
    fig = Figure(figsize=(4.6 * len(panels), 5.2))
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (name, points, style) in zip(axes, panels, strict=True):
        draw_map(ax, grid)
        if obstacles is not None and len(obstacles):
            draw_obstacles(ax, obstacles, "unknown obstacles")
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        length = float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0
        draw_path(ax, p, f"{length:.2f} m", **styles[style])
        draw_points(ax, p[:1], "start", marker="s", s=50, color="#2ca02c")
        draw_points(ax, p[-1:], "goal", marker="*", s=120, color="#d4a017")
        ax.set_title(name, fontsize=9)
        _legend_below(ax)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_velocities(outcomes: Mapping[str, Outcome], path: str | Path,
                    title: str | None = None) -> Path:
    """Linear [m/s] and angular [deg/s] velocity commands over time, one line per run (the
    paper's Figure 11)."""
    fig = Figure(figsize=(8.0, 5.6))
    ax_v, ax_w = fig.subplots(2, 1, sharex=True)
    for label, outcome in outcomes.items():
        t = outcome.trajectory[:len(outcome.commands), 0]
        ax_v.plot(t, outcome.commands[:, 0], label=label, linewidth=1.0)
        ax_w.plot(t, np.degrees(outcome.commands[:, 1]), label=label, linewidth=1.0)
    ax_v.set_ylabel("linear v [m/s]")
    ax_w.set_ylabel("angular omega [deg/s]")
    ax_w.set_xlabel("time [s]")
    for ax in (ax_v, ax_w):
        ax.grid(True, alpha=0.3)
    ax_v.legend(fontsize=7)
    ax_w.axhline(72.0, color="#999999", linewidth=0.6, linestyle=":")
    ax_w.axhline(-72.0, color="#999999", linewidth=0.6, linestyle=":")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)
