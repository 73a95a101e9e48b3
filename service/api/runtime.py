"""What the HTTP service holds while it runs: the map store, the parsed-map cache, the planning
worker pool and the metrics. The app keeps one :class:`PlanningRuntime` in ``app.state.runtime``.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

from anyio import to_thread
from starlette.types import Receive

from service.core import (
    CancelToken,
    GridMap,
    GridPlanner,
    PlannerOptions,
    PlanningError,
    PlanResult,
)
from service.settings import Settings
from service.store import (
    MapCache,
    MapNotFound,
    MapRecord,
    MapStore,
    StoreUnavailable,
)
from service.warmup import warm_up

from .metrics import Metrics

log = logging.getLogger(__name__)
T = TypeVar("T")
PLANNERS_KEPT = 64
"""Distinct (planner, options) pairs whose :class:`GridPlanner` is kept (all dropped when one
more comes): clients send a handful, and building one (the options' checks) costs a small
map's plan about 3 % of its CPU."""


def _settle(done: asyncio.Future[Any], outcome: tuple[bool, Any]) -> None:
    """Set ``done`` to a worker's ``(ok, value or exception)``, unless it was cancelled."""
    if done.done():
        return
    ok, value = outcome
    if ok:
        done.set_result(value)
    else:
        done.set_exception(value)


async def _cancel_on_disconnect(receive: Receive, token: CancelToken) -> None:
    """Cancel ``token`` when the client goes away (the request body has been read already)."""
    while (await receive())["type"] != "http.disconnect":
        pass
    token.cancel()


class Slots:
    """At most ``size`` requests at once (event loop only): :meth:`take` answers ``False`` and
    counts the request in ``shed`` when all are taken; :meth:`give` returns one."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.taken = 0
        self.shed = 0

    def take(self) -> bool:
        if self.taken >= self.size:
            self.shed += 1
            return False
        self.taken += 1
        return True

    def give(self) -> None:
        self.taken -= 1


class PlanningRuntime:
    """The running service's resources; :meth:`start` / :meth:`stop` bracket its life."""

    def __init__(self, settings: Settings, store: MapStore, metrics: Metrics) -> None:
        self.settings = settings
        self.store = store
        self.metrics = metrics
        self.cache = MapCache(settings.map_cache_cells, settings.map_cache_bytes,
                              measured=settings.workers + settings.plan_queue)
        self.planner_warm = False
        self._planners: dict[tuple[Any, ...], GridPlanner] = {}
        self._pool: ThreadPoolExecutor | None = None
        self._warming: asyncio.Task[None] | None = None
        self.plans = Slots(settings.workers + settings.plan_queue)
        """Plan requests: ``workers`` running plus ``plan_queue`` waiting."""
        self.uploads = Slots(settings.max_concurrent_uploads)
        """Map uploads being read, decoded and stored."""
        metrics.gauge("fusionnav_map_cache_maps", "Parsed maps held in memory.",
                      lambda: len(self.cache))
        metrics.gauge("fusionnav_map_cache_cells", "Cells of the parsed maps held in memory.",
                      lambda: self.cache.cells)
        metrics.gauge("fusionnav_map_cache_bytes", "Bytes the parsed maps held in memory hold "
                      "with their fields and tables, at the last access.",
                      lambda: self.cache.held_bytes)
        metrics.gauge("fusionnav_planner_warm", "1 once the planner kernels are compiled.",
                      lambda: int(self.planner_warm))
        metrics.gauge("fusionnav_plans_pending", "Plan requests admitted and not answered.",
                      lambda: self.plans.taken)
        metrics.gauge("fusionnav_plans_shed_total", "Plan requests answered 429 (queue full).",
                      lambda: self.plans.shed, kind="counter")
        metrics.gauge("fusionnav_uploads_pending", "Map uploads admitted and not answered.",
                      lambda: self.uploads.taken)
        metrics.gauge("fusionnav_uploads_shed_total", "Map uploads answered 429 (too many at "
                      "once).", lambda: self.uploads.shed, kind="counter")

    # ------------------------------------------------------------------ life
    async def start(self) -> None:
        """Open the store and start warming the planner in the pool (``/readyz`` waits for it)."""
        await to_thread.run_sync(self.store.open)
        self._pool = ThreadPoolExecutor(self.settings.workers, thread_name_prefix="plan")
        self._warming = asyncio.create_task(self._warm())

    async def _warm(self) -> None:
        started = time.perf_counter()
        await self._in_pool(warm_up)
        self.planner_warm = True
        log.info("planner warm in %.2f s", time.perf_counter() - started)

    async def stop(self) -> None:
        if self._warming is not None and not self._warming.done():
            self._warming.cancel()
        if self._pool is not None:
            pool, self._pool = self._pool, None
            await to_thread.run_sync(functools.partial(pool.shutdown, wait=True,
                                                       cancel_futures=True))
        await to_thread.run_sync(self.store.close)

    async def _in_pool(self, fn: Callable[[], T]) -> T:
        """``fn()`` in the worker pool. The worker hands its outcome straight to an asyncio
        future (one ``call_soon_threadsafe``), not through ``run_in_executor``'s chained
        futures, which cost the event loop about a third more per plan; a wait cancelled
        before the work started cancels it, as ``run_in_executor`` does."""
        if self._pool is None:
            raise RuntimeError("the planning runtime is not started")
        loop = asyncio.get_running_loop()
        done: asyncio.Future[T] = loop.create_future()

        def work() -> None:
            try:
                outcome: tuple[bool, Any] = (True, fn())
            except BaseException as exc:  # handed to the waiting task
                outcome = (False, exc)
            with contextlib.suppress(RuntimeError):  # the loop closed: nobody waits
                loop.call_soon_threadsafe(_settle, done, outcome)

        submitted = self._pool.submit(work)
        try:
            return await done
        except asyncio.CancelledError:
            submitted.cancel()
            raise

    # ------------------------------------------------------------------ maps
    async def add_map(self, build: Callable[[], tuple[GridMap, str | None]],
                      check: Callable[[GridMap], None]) -> tuple[MapRecord, bool]:
        """Build a map and its name off the loop (parse, validate with ``check``), store it and
        cache it."""
        def work() -> tuple[MapRecord, bool, GridMap]:
            grid, name = build()
            check(grid)
            record, created = self.store.put(grid, name)
            return record, created, grid

        record, created, grid = await to_thread.run_sync(work)
        if self.cache.get(record.id) is None:
            self.cache.put(record.id, grid)
        return record, created

    def load_grid(self, map_id: str) -> GridMap:
        """The parsed map ``map_id`` (raises ``MapNotFound``), from the cache when the store
        still holds it, else from the store; blocking (call it off the event loop).

        The cache is validated against the store on every use: other instances (processes on
        one SQLite file, PostgreSQL replicas) delete maps without telling this one, so a cached
        map is served only after one indexed existence query (:meth:`MapStore.exists`). An id
        is a hash of the map's content, so an id that exists names the very map cached: "is it
        still stored" is the whole check (a replacement is a new id). While the store is
        unreachable (a PostgreSQL outage) cached maps are served unchecked: a deletion made
        meanwhile is seen once the store answers again."""
        grid = self.cache.get(map_id)
        if grid is None:
            grid = self.store.load(map_id)
            self.cache.put(map_id, grid)
            return grid
        try:
            stored = self.store.exists(map_id)
        except StoreUnavailable:
            return grid
        return self._still_stored(map_id, grid, stored)

    def _still_stored(self, map_id: str, grid: GridMap, stored: bool) -> GridMap:
        """``grid``, the cached map ``map_id``, when the store still holds it; else dropped from
        the cache and ``MapNotFound``."""
        if not stored:
            self.cache.discard(map_id)
            raise MapNotFound(map_id)
        return grid

    def _loop_grid(self, grid: GridMap | str) -> GridMap | None:
        """The map to plan on the event loop, or ``None`` for a worker: once the planner is warm
        (no kernel compiles on the loop), a map of at most ``settings.loop_plan_cells`` cells,
        inline or cached with a store check answered without a wait (:meth:`MapStore.exists_now`:
        a local SQLite read; a remote store, or a map being written meanwhile: a worker, as
        :meth:`load_grid`).

        There a plan costs about 0.4-1 ms of CPU (the slowest planner, corner to corner on a
        128x128 map, random or rooms: about 1 ms on a quiet core), about what handing it to a
        worker and back costs the two threads (queue, wake-ups, the disconnect watcher, the GIL
        passed to and fro); on a larger map a plan would hold every other request up for
        longer than that (and a disconnect cannot cancel it)."""
        small = self.settings.loop_plan_cells
        if not self.planner_warm:
            return None
        if isinstance(grid, GridMap):
            return grid if grid.width * grid.height <= small else None
        cached = self.cache.get(grid)
        if cached is None or cached.width * cached.height > small:
            return None
        stored = self.store.exists_now(grid)
        return None if stored is None else self._still_stored(grid, cached, stored)

    async def grid(self, map_id: str) -> GridMap:
        """:meth:`load_grid` in a worker thread."""
        return await to_thread.run_sync(self.load_grid, map_id)

    async def record(self, map_id: str) -> MapRecord:
        return await to_thread.run_sync(self.store.get, map_id)

    async def records(self) -> list[MapRecord]:
        return await to_thread.run_sync(self.store.list)

    async def delete_map(self, map_id: str) -> None:
        await to_thread.run_sync(self.store.delete, map_id)
        self.cache.discard(map_id)

    # ---------------------------------------------------------------- planning
    def planner(self, name: str, options: dict[str, Any]) -> GridPlanner:
        """The :class:`GridPlanner` ``name`` with ``options`` (what :func:`service.core.plan`
        builds per call, raising its errors), kept per distinct pair: a plan's options are
        checked once, not per request. The key holds each value's type, so ``1`` and ``True``
        never share an entry."""
        key = (name, *((k, type(v), v) for k, v in options.items()))
        found = self._planners.get(key)
        if found is None:
            found = GridPlanner(name, PlannerOptions.from_kwargs(**options))
            if len(self._planners) >= PLANNERS_KEPT:
                self._planners.clear()
            self._planners[key] = found
        return found

    async def plan(self, grid: GridMap | str, start: tuple[float, float],
                   goal: tuple[float, float], planner: str, options: dict[str, Any],
                   deadline: float, encode: Callable[[PlanResult], T],
                   receive: Receive | None = None) -> T:
        """Plan on ``grid``, a map or the id of a stored one, and answer ``encode(result)``:
        on the event loop for a small map (:meth:`_loop_grid`), else in the worker pool (then
        :meth:`load_grid` runs in the same worker, no extra thread hop for the store check,
        and so does ``encode``: JSON encoding off the event loop); the search stops at
        ``deadline`` (``time.monotonic``) or, in a worker, when the client disconnects
        (``receive`` given). Counts the outcome in the metrics."""
        token = CancelToken(deadline)

        def call(on: GridMap | str) -> tuple[PlanResult, T]:
            found = self.planner(planner, options).plan(
                self.load_grid(on) if isinstance(on, str) else on, start, goal, token)
            return found, encode(found)

        watcher = None
        try:
            on_loop = self._loop_grid(grid)
            if on_loop is not None:
                result, encoded = call(on_loop)
            else:
                if receive is not None:
                    watcher = asyncio.create_task(_cancel_on_disconnect(receive, token))
                result, encoded = await self._in_pool(functools.partial(call, grid))
        except PlanningError as exc:
            self.metrics.observe_plan(planner, exc.code)
            raise
        except asyncio.CancelledError:
            token.cancel()
            raise
        finally:
            if watcher is not None:
                watcher.cancel()
        self.metrics.observe_plan(planner, "ok", result.planning_time)
        return encoded
