"""Dead ends of a grid: the cells no path between two other cells passes through, found once per
stored map so that the weighted search on scattered maps
(:func:`~service.core.search.weighted_astar`) never enters them.

Move model of :mod:`service.core.cells`. A free cell with at most one allowed move to a cell not
yet removed cannot be inside a simple path (a path through it enters and leaves by two distinct
moves), so removing it keeps every path between the remaining cells; removing such cells until
none is left (the leaves of the move graph, repeatedly: every tree hanging off the rest of the
map, and every component that is a tree) keeps them all. A removed cell stays free for the
corner rule (a diagonal step beside it is still allowed): it is only never entered. Each removed
cell keeps the direction of the one cell it still had a move to when removed, its *parent*,
towards the rest of the map (a whole tree component ends at a root without one), so a search
from or to a removed cell re-opens the chain from the endpoint along the parents
(:func:`~service.core.search.weighted_astar`): every path out of a tree runs along it.

Why (issue 23, round 12): on random512-40-5 the octile heuristic is 3-30x below the optimum, so
A* and the weighted search alike expand nearly every reachable cell (93-103 of 104 thousand),
and a weight prunes nothing; 21 % of the reachable cells are dead ends (11 % on the 30 %
random maps of ``bench planners``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .cells import _BLOCKED, _CLOSED, _DX, _DY, _LOWEST, _MOVES, WALL, _u, padded_state

BLOCKED = -2
"""A blocked (or border) cell in a dead-end array."""
KEPT = -1
"""A free cell that is not a dead end."""
ROOT = 8
"""A dead end without a parent: the last cell removed of a component that is a tree."""


@njit(cache=True, nogil=True)
def _popcount(m: int) -> int:
    c = 0
    while m:
        m &= m - 1
        c += 1
    return c


@njit(cache=True, nogil=True)
def _remove(state: np.ndarray, wp: int, out: np.ndarray) -> None:
    """Fill ``out`` (padded, int8) from the padded cell states: :data:`BLOCKED`, :data:`KEPT`,
    a dead end's parent direction (0-7) or :data:`ROOT`."""
    n = state.size
    off = _DY * wp + _DX
    moves = np.zeros(n, dtype=np.uint8)  # the allowed moves to cells not removed
    stack = np.empty(2 * n, dtype=np.int32)  # a cell is pushed at most twice after its start
    top = 0
    for c in range(n):
        if state[_u(c)] == _BLOCKED:
            out[_u(c)] = BLOCKED
            continue
        out[_u(c)] = KEPT
        nb = 0
        for k in range(8):
            nb |= int(state[_u(c + off[k])] != _BLOCKED) << k
        moves[_u(c)] = _MOVES[nb]
        if _popcount(moves[_u(c)]) <= 1:
            stack[top] = c
            top += 1
    while top > 0:
        top -= 1
        c = stack[top]
        m = int(moves[_u(c)])
        if out[_u(c)] != KEPT or _popcount(m) > 1:
            continue
        if m == 0:
            out[_u(c)] = ROOT
            continue
        k = _LOWEST[_u(m)]
        out[_u(c)] = k
        j = c + off[k]
        moves[_u(j)] &= ~(1 << ((k + 4) & 7)) & 255
        if _popcount(int(moves[_u(j)])) <= 1:
            stack[top] = j
            top += 1


def dead_ends(blocked: np.ndarray) -> np.ndarray:
    """The read-only dead-end array (module docstring) of ``blocked[cy, cx]`` in the padded
    layout of :func:`~service.core.cells.padded_state`: ``(h + 2) * (w + 2)`` ``int8``."""
    state, wp = padded_state(blocked)
    out = np.empty(state.size, dtype=np.int8)
    _remove(state, wp, out)
    out.setflags(write=False)
    return out


@njit(cache=True, nogil=True)
def _fill(dead: np.ndarray, wp: int, ends: tuple[int, int], out: np.ndarray, unseen: int) -> None:
    """Write the padded cost array into ``out``: :data:`~service.core.cells.WALL` where blocked,
    ``unseen`` where kept, closed where a dead end, then re-open the chains from ``ends``."""
    for c in range(dead.size):
        d = dead[_u(c)]
        out[_u(c)] = WALL if d == BLOCKED else (unseen if d == KEPT else _CLOSED)
    off = _DY * wp + _DX
    for c in ends:
        while dead[_u(c)] >= 0 and out[_u(c)] != unseen:
            out[_u(c)] = unseen
            if dead[_u(c)] == ROOT:
                break
            c += off[dead[_u(c)]]


def padded_costs_without(dead: np.ndarray, wp: int, s: int, t: int,
                         dtype: type[np.signedinteger]) -> np.ndarray:
    """:func:`~service.core.cells.padded_costs` of the grid of ``dead`` (:func:`dead_ends`,
    row width ``wp``) with its dead ends closed from the start but those on the chains from the
    padded cells ``s`` and ``t`` to the rest of the map (module docstring)."""
    out = np.empty(dead.size, dtype=dtype)
    _fill(dead, wp, (s, t), out, np.iinfo(dtype).max)
    return out
