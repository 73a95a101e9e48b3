"""Jump point search (Harabor & Grastien 2011) with the no-corner-cutting rules: exact grid A*.

The move model and costs are those of :mod:`service.core.search` (8-connected, a diagonal step
only between two free orthogonal cells, fixed-point octile costs), so the length found is the
classic A* optimum; JPS only skips the symmetric orderings of equal-cost paths. Rules (the
no-corner-cutting variant of Harabor & Grastien 2014, "Improving jump point search"):

* A node reached by a straight step along ``d`` has the natural successor ``d``; the side ``s``
  (perpendicular) is *forced* when the cell behind on that side (``n - d + s``) is blocked and
  ``n + s`` is free: then ``s`` and the diagonal ``d + s`` are successors too. A node reached
  diagonally along ``(dx, dy)`` has the successors ``dx``, ``dy`` and ``(dx, dy)`` (no forced
  ones: the two orthogonal cells of every diagonal step are free).
* A straight jump stops at the goal or at a node with a forced side, and gives up at a blocked
  cell. A diagonal jump stops at the goal or at a node from which a straight jump along either
  of its components finds a jump point, and gives up where the diagonal step is not allowed.
* The start expands all 8 allowed moves. A successor is the node its jump stops at; its cost is
  the number of steps times the step cost (every jump is one straight or one diagonal run).

Open list: exact jps (``weight`` 1) runs in :func:`service.core.search.exact_chunk` on classic
A*'s monotone bucket queue (``F`` never decreases;
ties depth-first along equal ``F``; jumps may raise ``F`` by more than the ring covers, those
wait on its overflow list); the weighted search (``F = G + w H`` is not monotone) the 4-ary heap of
:mod:`service.core.search` (``F << b | index``, lazy deletion, ties to the lowest padded index).
Heuristic: octile (consistent with ``w = 1``), closed nodes never re-opened. Each node keeps the
direction of the jump that reached it, from which its successor directions follow. The path is
the chain of jump points with the cells between them filled in. ``expanded`` counts the
jump points expanded. Resumable in chunks between cancel-token checks, like the A* kernel.
The jump rules live in :mod:`service.core.jumps`.

Scattered maps (issue 23): on a grid of scattered obstacles every few cells hold a forced
neighbour, so jumps are 1-3 cells and an expansion costs ~2.3x classic A*'s while sparing only
~55 % of them. Measured (CPU, min of 5, 1000x1000 random maps corner to corner, load 6-9): exact
jps (scanning) took 1.62 / 1.39 / 1.30 / 1.16 / 1.10 / 0.98x classic A*'s time at 5 / 10 / 20 /
30 / 35 / 40 % blocked (round 10's A* kernel; against round 11's, round 12 measured 1.58 / 1.62
/ 1.50 / 1.51 / 1.18x at 5 / 10 / 20 / 30 / 35 % and 0.94x at 40 %, so the threshold stays),
and 0.09-0.35x on rooms maps and the MovingAI maps but random512-40-5 (60 % blocked on the
sampled rows: 0.77-0.90x). So a search without a jump table first reads :data:`SAMPLE_ROWS`
rows of the map (:func:`scattered`: convex corners per free cell, 0.17-0.62 on those random
maps, at most 0.09 on the structured ones; and the blocked fraction), and where the map is
scattered exact jps (``weight`` 1) runs classic A*
(:func:`~service.core.search.exact_astar`: the same optimal length; A*'s path and expansions
when no dead ends are given, below), the weighted search weighted A*
(:func:`~service.core.search.weighted_astar`, on the same padded-cost kernel), the latter also
on dense scattered maps (no blocked-fraction limit). Both never enter the map's dead ends when
the caller passes them (:mod:`service.core.deadends`, exact: every path between other cells
kept; :meth:`GridMap.dead_ends <service.core.grid.GridMap.dead_ends>` keeps them per stored
map; 10 % fewer expansions on the 30 % random maps, 21 % on random512-40-5). On random512-40-5
the octile heuristic is 3-30x below the optimum, every search expands nearly the whole
component and the weight prunes nothing, so the jumps' 2.5x costlier expansions spared little
(weighted jps 0.72x classic A*'s CPU, weighted A* 0.70x, weighted A* skipping the dead ends
0.58x; on the 30 % random maps 0.35-0.47x; round 12, median of 9, load 13).

With a jump table the search always jumps: :func:`~service.core.jumptable.paying_table` keeps
one on random maps up to ~10 % blocked, where JPS+ took 0.71 / 0.79 / 1.07x A*'s time at 2 / 5 /
10 %.

Jumps (JPS+, Harabor & Grastien 2014's preprocessed variant): given the grid's jump table
(:mod:`service.core.jumptable`; the planner passes the one :meth:`GridMap.jump_table
<service.core.grid.GridMap.jump_table>` keeps for a stored map) a jump is one table read, and
the jumps that end at a wall are not made at all; without one (a re-plan's derived grid, which
serves one search: the table's build, a pass over the whole map, would cost more) the jumps
scan the cells. Both find the same jump points, so the same path and expansions.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import buckets
from .cancel import CancelToken
from .cells import _CLOSED, _COST, _DIAG, _LOWEST, _OPEN, _close, _u, goal_xy, padded_state, row_of
from .deadends import dead_ends
from .jumps import START, _aim, _directions, _h, _jump, _reach
from .jumptable import jump_table
from .search import (
    _CONTINUE,
    _EXHAUSTED,
    _EXPANDED,
    _FOUND,
    _SIZE,
    CHUNK,
    SearchOutcome,
    _grown,
    _heap_top,
    _key,
    _key_bits,
    _pop,
    _push,
    _weighted_f,
    corridor,
    exact_astar,
    no_path,
    run_chunks,
    run_exact,
    weighted_astar,
)

_SHIFT = 10  # exact jps's buckets: 1024 cost units (1/190 of a cell)
_RING = 1 << 22  # cost units (21 cells) the ring covers; farther pushes wait on the overflow


@njit(cache=True, nogil=True)
def _jps_chunk(state: np.ndarray, table: np.ndarray | None, g: np.ndarray, parent: np.ndarray,
               dirs: np.ndarray, heap: np.ndarray, st: np.ndarray, goal: int, wp: int,
               weight: float, budget: int, ibits: int) -> int:
    """Weighted jps on the heap: at most ``budget`` expansions; returns found / exhausted /
    continue / grow."""
    gx, gy, inv_wp = goal_xy(goal, wp)
    imask, fmax = _key_bits(ibits)
    size = st[_SIZE]
    done = 0
    status = _CONTINUE
    while done < budget:
        status, i = _heap_top(heap, size, imask)
        if status != _CONTINUE:
            break
        size = _pop(heap, size)
        if not _close(state, i):
            continue  # stale entry (lazy deletion)
        done += 1
        if i == goal:
            status = _FOUND
            break
        y = row_of(i, inv_wp)
        aim = _aim(gx - (i - y * wp), gy - y)
        mask = _directions(state, table, i, dirs[_u(i)], wp, aim)
        gi = g[_u(i)]
        while mask:  # as in service.core.search.exact_chunk
            k = _LOWEST[_u(mask)]
            mask &= mask - 1
            j, n = _jump(state, table, i, k, wp, goal, aim)
            if j < 0 or state[_u(j)] == _CLOSED:
                continue
            ng = gi + n * _COST[_u(k)]
            if _reach(state, g, parent, dirs, j, ng, i, k):
                f = _weighted_f(ng, _h(j, wp, inv_wp, gx, gy), weight, fmax)
                size = _push(heap, size, _key(f, j, ibits))
    st[_SIZE] = size
    st[_EXPANDED] += done
    return status


@njit(cache=True, nogil=True)
def _trace_jumps(parent: np.ndarray, start: int, goal: int, wp: int) -> np.ndarray:
    """Cells ``(cx, cy)`` (unpadded) from start to goal: the jump points and the runs between."""
    n = 1
    i = goal
    while i != start:
        p = parent[_u(i)]
        py = p // wp
        y = i // wp
        n += max(abs((i - y * wp) - (p - py * wp)), abs(y - py))
        i = p
    out = np.empty((n, 2), dtype=np.int64)
    m = n - 1
    i = goal
    y = i // wp
    out[m, 0] = i - y * wp - 1
    out[m, 1] = y - 1
    while i != start:
        p = parent[_u(i)]
        py = p // wp
        px = p - py * wp
        y = i // wp
        x = i - y * wp
        sx = np.sign(px - x)
        sy = np.sign(py - y)
        while x != px or y != py:
            x += sx
            y += sy
            m -= 1
            out[m, 0] = x - 1
            out[m, 1] = y - 1
        i = p
    return out


SCATTERED_CORNERS = 0.15
"""Convex corners per free cell (sampled rows) from which a grid is :func:`scattered`."""
SCATTERED_BLOCKED = 0.38
"""Blocked fraction (sampled rows) up to which a grid may be :func:`scattered`."""
SAMPLE_ROWS = 32
"""Rows (evenly spread) :func:`scattered` reads."""


@njit(cache=True, nogil=True)
def _corner_counts(blocked: np.ndarray, step: int) -> tuple[int, int, int]:
    """Free cells, blocked cells and convex corners (a free cell, a diagonal neighbour blocked,
    the two orthogonal cells between them free) among the inner cells of every ``step``-th row
    of ``blocked[cy, cx]`` (the map's edge cells are left out)."""
    height, width = blocked.shape
    free = 0
    cells = 0
    corners = 0
    for y in range(1, height - 1, step):  # without branches: random maps' coin tosses
        up, row, down = blocked[y + 1], blocked[y], blocked[y - 1]
        for x in range(1, width - 1):
            here = 1 - int(row[x])
            left = 1 - int(row[x - 1])
            right = 1 - int(row[x + 1])
            corners += here * ((1 - int(up[x])) * (left * int(up[x - 1]) + right * int(up[x + 1]))
                               + (1 - int(down[x])) * (left * int(down[x - 1])
                                                       + right * int(down[x + 1])))
            free += here
        cells += width - 2
    return free, cells - free, corners


def scattered(blocked: np.ndarray, dense: bool = False) -> bool:
    """Whether ``blocked[cy, cx]`` looks like scattered obstacles: at least
    :data:`SCATTERED_CORNERS` convex corners per free cell and (unless ``dense``) at most
    :data:`SCATTERED_BLOCKED` of the cells blocked, on :data:`SAMPLE_ROWS` rows (~15 us on a
    1000x1000 map, no copy of the map), where the jumps cost more than they spare (module
    docstring)."""
    free, blocked_, corners = _corner_counts(blocked, max(1, blocked.shape[0] // SAMPLE_ROWS))
    return (free > 0 and corners >= SCATTERED_CORNERS * free
            and (dense or blocked_ <= SCATTERED_BLOCKED * (free + blocked_)))


def scattered_dead_ends(blocked: np.ndarray) -> np.ndarray | None:
    """``blocked``'s :func:`~service.core.deadends.dead_ends` where the weighted search runs
    weighted A* on them (a :func:`scattered` map, ``dense``), else None."""
    return dead_ends(blocked) if scattered(blocked, dense=True) else None


def _weighted(state: np.ndarray, table: np.ndarray | None, g: np.ndarray, parent: np.ndarray,
              dirs: np.ndarray, st: np.ndarray, s: int, t: int, wp: int, weight: float,
              cancel: CancelToken | None) -> int:
    """Run :func:`_jps_chunk` (the heap) to the end; returns found or exhausted."""
    heap = np.empty(1 << 10, dtype=np.int64)
    ibits = max(1, int(state.size - 1).bit_length())
    heap[0] = s  # F of the start only orders it against nothing
    st[_SIZE] = 1

    def chunk() -> int:
        return int(_jps_chunk(state, table, g, parent, dirs, heap, st, t, wp, weight, CHUNK,
                                  ibits))

    def grow() -> None:
        nonlocal heap
        heap = _grown(heap, int(st[_SIZE]))

    return run_chunks(chunk, grow, st, cancel)


def jps_grid(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int], *,
             weight: float = 1.0, cancel: CancelToken | None = None,
             table: np.ndarray | None = None, astar_where_faster: bool = True,
             dead: np.ndarray | None = None) -> SearchOutcome:
    """Jump point search over ``blocked[cy, cx]`` from cell ``start`` to cell ``goal``
    (``(cx, cy)``, both free and inside; checked by the caller): with ``weight`` 1 an optimal
    path of the move model of :func:`~service.core.search.astar_grid`, else one costing at most
    ``weight`` times the optimum. ``table``: ``blocked``'s
    :func:`~service.core.jumptable.jump_table` (JPS+: jumps read it; a stored grid keeps one,
    :meth:`~service.core.grid.GridMap.jump_table`), or None: jumps scan the cells, except on a
    :func:`scattered` grid with ``astar_where_faster`` (for the weighted search ``dense`` ones
    too): there classic A* (:func:`~service.core.search.exact_astar`) or weighted A*
    (:func:`~service.core.search.weighted_astar`, skipping ``dead``:
    :func:`~service.core.deadends.dead_ends` of ``blocked``, or None) finds the path, faster
    on such maps (the module docstring), and ``expanded`` counts its expansions. Raises
    :class:`NoPathFound`, :class:`PlanningCancelled` or :class:`PlanningTimeout`."""
    s_cell = (int(start[0]), int(start[1]))
    t_cell = (int(goal[0]), int(goal[1]))
    if table is None and astar_where_faster and scattered(blocked, dense=weight != 1.0):
        if weight == 1.0:
            return exact_astar(blocked, s_cell, t_cell, cancel, dead)
        return weighted_astar(blocked, s_cell, t_cell, float(weight), cancel, dead)
    state, wp = padded_state(blocked)
    if table is not None and (table.shape != (state.size, 8) or table.dtype != np.int8):
        raise ValueError(f"jump table of shape {table.shape} ({table.dtype}) for a padded grid "
                         f"of {state.size} cells")
    n = state.size
    s = (s_cell[1] + 1) * wp + s_cell[0] + 1
    t = (t_cell[1] + 1) * wp + t_cell[0] + 1
    parent = np.empty(n, dtype=np.int32)  # the jump point a node was reached from
    parent[s] = s
    dirs = np.empty(n, dtype=np.int8)  # the direction of the jump a node was reached by
    dirs[s] = START
    state[s] = _OPEN
    st = np.zeros(buckets.SLOTS, dtype=np.int64)
    if weight == 1.0:
        lane = np.empty(n + 8, dtype=np.int32)
        reach = 2 * max(blocked.shape) * _DIAG  # a jump's cost + H change, at most
        status = run_exact(state, parent, dirs, table, lane, st, s_cell, t_cell, s, t, wp,
                           _RING, _SHIFT, reach, cancel)
    else:
        g = np.empty(n, dtype=np.int64)
        g[s] = 0
        status = _weighted(state, table, g, parent, dirs, st, s, t, wp, float(weight), cancel)
    if status == _EXHAUSTED:
        raise no_path(s_cell, t_cell)
    return SearchOutcome(cells=_trace_jumps(parent, s, t, wp), expanded=int(st[_EXPANDED]),
                         fallback=False)


def warmup() -> None:
    """Compile (or load from the numba cache) the kernels (exact and weighted, scanning and on a
    jump table) on a tiny grid, and exact jps's int64 variants on a long corridor."""
    trap = np.zeros((5, 5), dtype=bool)
    trap[1:4, 3] = True
    trap[3, 1:4] = True
    line = corridor()
    for table in (None, jump_table(trap)):
        for weight in (1.0, 1.2):
            jps_grid(trap, (2, 2), (4, 4), weight=weight, table=table)
    for table in (None, jump_table(line)):  # exact jps on int64 costs
        jps_grid(line, (0, 0), (line.shape[1] - 1, 0), table=table)
