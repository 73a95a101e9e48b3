"""The grid cell model the search kernels share (:mod:`service.core.search`,
:mod:`service.core.jps`): the 8 move directions and their fixed-point costs, the padded
cell-state array and the small numba helpers on it (octile distance, opening and closing a
cell), and classic A*'s padded cost array (:func:`padded_costs`: the cell states and ``G`` in
one array) with the expansion both of its kernels share (:func:`_improving`, :func:`_take`)."""

from __future__ import annotations

import numpy as np
from numba import njit

from . import buckets

_ORTHO = 195025  # 275807 / 195025 is a convergent of sqrt(2): error 9.3e-12
_DIAG = 275807

# direction k points at k * 45 degrees counter-clockwise from +x (cy grows upwards)
_DX = np.array([1, 1, 0, -1, -1, -1, 0, 1], dtype=np.int64)
_DY = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)
_COST = np.array([_ORTHO, _DIAG] * 4, dtype=np.int64)

# moves allowed by the free-neighbour bits: a diagonal needs both orthogonal neighbours free
_MOVES = np.array([sum(1 << k for k in range(8) if nb >> k & 1 and
                       (k % 2 == 0 or (nb >> ((k + 1) % 8) & 1 and nb >> (k - 1) & 1)))
                   for nb in range(256)], dtype=np.int64)
_LOWEST = np.array([(m & -m).bit_length() - 1 for m in range(256)], dtype=np.int64)
"""Index of the lowest set bit of a direction mask (-1 for 0)."""

_BLOCKED, _FREE, _OPEN, _CLOSED = 0, 1, 2, buckets.CLOSED
WALL = -1
"""A blocked cell in :func:`padded_costs` (closed cells hold :data:`_CLOSED`: below every step
cost, so no relaxation improves on either)."""
_u = np.uint64  # unsigned indices spare numba the negative-index wrap-around


@njit(cache=True, nogil=True, inline="always")
def _octile(adx: int, ady: int) -> int:
    """Octile distance in cost units (branch-free: the shorter leg moves diagonally)."""
    return (adx + ady) * _ORTHO + min(adx, ady) * (_DIAG - 2 * _ORTHO)


@njit(cache=True, nogil=True, inline="always")
def _close(state: np.ndarray, i: int) -> bool:
    """Close ``i`` unless it is closed already (a stale queue entry); returns whether it was."""
    if state[_u(i)] == _CLOSED:
        return False
    state[_u(i)] = _CLOSED
    return True


@njit(cache=True, nogil=True, inline="always")
def _relax(state: np.ndarray, g: np.ndarray, parent: np.ndarray, j: int, ng: int, p: int) -> bool:
    """Open ``j`` at cost ``ng`` with parent ``p`` unless it is open at a cost no higher;
    returns whether it did."""
    if state[_u(j)] == _OPEN and ng >= g[_u(j)]:
        return False
    g[_u(j)] = ng
    parent[_u(j)] = p
    state[_u(j)] = _OPEN
    return True


@njit(cache=True, nogil=True, inline="always")
def goal_xy(goal: int, wp: int) -> tuple[int, int, float]:
    """``(x, y)`` of the padded cell ``goal`` and ``1 / wp`` for :func:`row_of`."""
    gy = goal // wp
    return goal - gy * wp, gy, 1.0 / wp


@njit(cache=True, nogil=True, inline="always")
def row_of(i: int, inv_wp: float) -> int:
    """``i // wp`` without an integer division (exact: ``i + 0.5`` is at least ``0.5 / wp`` off
    a multiple of ``wp``)."""
    return int((i + 0.5) * inv_wp)


@njit(cache=True, nogil=True, inline="always")
def _improving(costs: np.ndarray, i: int, gi: int, off: np.ndarray) -> int:
    """The moves from ``i`` (``G = gi``) on the padded cost array (:func:`padded_costs`) that
    improve a neighbour, as a direction mask: each neighbour read once, for the corner rule
    (``!= WALL``) and whether the step improves it (``<``), with no branch per neighbour."""
    free_nb = 0
    better = 0
    for k in range(8):
        c = costs[_u(i + off[_u(k)])]
        free_nb |= (c != WALL) << k
        better |= (gi + _COST[_u(k)] < c) << k
    return int(_MOVES[_u(free_nb)] & better)


@njit(cache=True, nogil=True, inline="always")
def _take(costs: np.ndarray, parent: np.ndarray, off: np.ndarray, i: int, gi: int, k: int,
          dx: int, dy: int) -> tuple[int, int, int]:
    """Relax the improving move ``k`` from ``i`` (:func:`_improving`; the goal ``(dx, dy)``
    away): the successor's ``G`` and parent direction written; returns the successor, its ``G``
    and its octile ``H``."""
    j = i + off[_u(k)]
    ng = gi + _COST[_u(k)]
    costs[_u(j)] = ng
    parent[_u(j)] = k
    return j, ng, _octile(abs(dx - _DX[_u(k)]), abs(dy - _DY[_u(k)]))


def padded_state(blocked: np.ndarray) -> tuple[np.ndarray, int]:
    """The flat cell-state array (free / blocked) of ``blocked[cy, cx]`` with a one-cell border
    of blocked cells, and its row width."""
    height, width = blocked.shape
    wp = width + 2
    grid = np.zeros((height + 2, wp), dtype=np.uint8)
    np.logical_not(blocked, out=grid[1:-1, 1:-1], casting="unsafe")
    return grid.reshape(-1), wp


@njit(cache=True, nogil=True)
def _fill_costs(blocked: np.ndarray, out: np.ndarray, unseen: int) -> None:
    """Write ``blocked``'s padded cost array into the flat ``out`` (see :func:`padded_costs`)."""
    height, width = blocked.shape
    wp = width + 2
    out[:wp + 1] = WALL
    for y in range(height):
        row = (y + 1) * wp + 1
        for x in range(width):
            out[row + x] = WALL if blocked[y, x] else unseen
        out[row + width:row + width + 2] = WALL
    out[(height + 1) * wp:] = WALL


def padded_costs(blocked: np.ndarray, dtype: type[np.signedinteger]) -> tuple[np.ndarray, int]:
    """Classic A*'s flat cell array of ``blocked[cy, cx]`` with a one-cell border of blocked
    cells, and its row width: :data:`WALL` where blocked, the largest ``dtype`` value where free
    (not reached), later a reached cell's ``G`` and :data:`_CLOSED` once closed. One array read
    per neighbour answers "blocked?" (``== WALL``) and "improved by ``ng``?" (``ng <`` the value:
    false for walls and closed cells, whose values are below every step cost)."""
    height, width = blocked.shape
    out = np.empty((height + 2) * (width + 2), dtype=dtype)
    _fill_costs(blocked, out, np.iinfo(dtype).max)
    return out, width + 2
