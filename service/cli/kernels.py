"""The planner kernels (numba) before the CLI's first plan: loaded from numba's on-disk cache,
or compiled on the very first run, and timed apart from the planning.

``make setup`` warms the cache at install time, so the CLI normally only loads it (a few tenths
of a second). When the cache holds no planner kernel yet (a fresh install: no index file of
numba's for any of them) the CLI first says, once, on stderr, that it is compiling them (about
15 s or more, once). Either way the report says afterwards whether kernels were compiled.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

PLANNER_MODULES = ("search", "keypoints", "floyd", "metrics", "lineofsight")
"""The ``service.core`` modules whose kernels a plan runs."""
ANNOUNCEMENT = "compiling the planners (first run only; numba caches them on disk)..."


@dataclass(frozen=True)
class KernelLoad:
    """``seconds`` the kernels took to load; ``compiled``: how many were compiled (not in the
    cache)."""

    seconds: float
    compiled: int

    def describe(self) -> str:
        if self.compiled:
            return (f"compiled in {self.seconds:.2f} s ({self.compiled} kernels; first run only, "
                    "cached on disk for the next runs)")
        return f"loaded from numba's cache in {self.seconds:.2f} s"


def planner_kernels() -> Iterator[Any]:
    """The numba dispatchers of :data:`PLANNER_MODULES`."""
    import importlib

    from numba.core.dispatcher import Dispatcher

    for name in PLANNER_MODULES:
        module = importlib.import_module(f"service.core.{name}")
        yield from (obj for obj in vars(module).values() if isinstance(obj, Dispatcher))


def compiled_so_far() -> int:
    """Compilations so far (numba cache misses) of the planner kernels."""
    return sum(sum(kernel.stats.cache_misses.values()) for kernel in planner_kernels())


def cache_is_cold() -> bool:
    """No planner kernel has an index file in numba's cache (a fresh install): the first plan
    compiles them all. (Helpers only called from other kernels never get one; the index path is
    numba's private API, and on another layout this answers ``False``: no notice.)"""
    try:
        return not any(os.path.exists(kernel._cache._cache_file._index_path)
                       for kernel in planner_kernels())
    except AttributeError:
        return False


def warm_grid(inflation: float):
    """16 x 16 cells with a wall, its cells large enough for ``inflation`` [m] to leave a way
    round it."""
    from service.core import GridMap

    data = np.zeros((16, 16), dtype=np.int8)
    data[4:12, 8] = 100
    return GridMap(data, max(1.0, inflation / 1.5))


def load_kernels(options: dict[str, Any], prog: str = "fusionnav plan") -> KernelLoad:
    """Plan once on a tiny grid with the caller's planner ``options`` (the keywords of
    :func:`service.core.plan`), so that the kernels of exactly that plan are loaded (or
    compiled); a planning error here is left for the real plan to report."""
    from service.core import PlanningError, plan

    if cache_is_cold():
        print(f"{prog}: {ANNOUNCEMENT}", file=sys.stderr, flush=True)
    inflation = float(options.get("robot_radius", 0.0)) + float(options.get("safety_margin", 0.0))
    before, started = compiled_so_far(), time.perf_counter()
    try:
        grid = warm_grid(inflation if np.isfinite(inflation) else 0.0)
        res = grid.resolution
        plan(grid, (0.5 * res, 0.5 * res), (15.5 * res, 14.5 * res), **options)
    except PlanningError:
        pass
    return KernelLoad(time.perf_counter() - started, compiled_so_far() - before)
