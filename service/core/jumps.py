"""The jump rules of jump point search (:mod:`service.core.jps`, whose docstring states them):
straight and diagonal jumps, the successor directions of a node, and the jump points one
expansion opens. Shared by the weighted jps kernel and the exact bucket kernel of
:mod:`service.core.search`.

The jumps read the cell-state array one cell at a time. Measured and not used (issue 23, kernel
alone against a copy of the kernels before, in one process, CPU time, min of 5-7, 4 random
1000x1000 maps, load 10-15): straight jumps scanning bit-packed rows and columns (``uint64``
words of the cells where a jump stops, the first found by a trailing- or leading-zero count, as
in Harabor & Grastien 2014's block-based scanning) made exact jps 1.25-1.34x slower. A straight
scan alone got 25-30 % faster, but on these maps a jump is 1-3 cells long (a diagonal jump 0.4
steps on average), so the per-call cost of the diagonal jump and building the row and column
bit lines (0.8 ms per search) outweigh it; skipping the jumps whose first step is blocked (the
free-neighbour mask) and inlining the straight jump gave 0.98-1.0x, within noise."""

from __future__ import annotations

import numpy as np
from numba import njit

from .cells import _BLOCKED, _CLOSED, _COST, _DX, _DY, _LOWEST, _MOVES, _octile, _relax, _u, row_of
from .jumptable import SAT, SPAN

START = 8
"""The "direction" the start was reached by: every move."""


@njit(cache=True, nogil=True)
def _jump_straight(state: np.ndarray, i: int, step: int, side: int, goal: int) -> tuple[int, int]:
    """Straight jump from ``i`` by ``step`` (``side``: the perpendicular offset): the jump point
    (or -1) and the number of steps taken. The side cells of a step are those behind the next
    one: each step reads three cells."""
    left = state[_u(i + side)] == _BLOCKED
    right = state[_u(i - side)] == _BLOCKED
    n = 0
    while True:
        i += step
        n += 1
        if state[_u(i)] == _BLOCKED:
            return -1, n
        if i == goal:
            return i, n
        now_left = state[_u(i + side)] == _BLOCKED
        now_right = state[_u(i - side)] == _BLOCKED
        if (left and not now_left) or (right and not now_right):
            return i, n
        left, right = now_left, now_right


@njit(cache=True, nogil=True)
def _jump_diagonal(state: np.ndarray, i: int, h: int, v: int, wp: int,
                   goal: int) -> tuple[int, int]:
    """Diagonal jump from ``i`` by ``h + v`` (``h`` = +-1, ``v`` = +-wp)."""
    n = 0
    while True:
        if (state[_u(i + h)] == _BLOCKED or state[_u(i + v)] == _BLOCKED
                or state[_u(i + h + v)] == _BLOCKED):
            return -1, n
        i += h + v
        n += 1
        if i == goal:
            return i, n
        if _jump_straight(state, i, h, wp, goal)[0] >= 0:
            return i, n
        if _jump_straight(state, i, v, 1, goal)[0] >= 0:
            return i, n


@njit(cache=True, nogil=True, inline="always")
def _straight(table: np.ndarray, i: int, k: int, step: int, r: int) -> tuple[int, int]:
    """A straight jump from ``i`` along ``k`` (``step``: its offset): its stop (or -1) and the
    number of steps; the goal stops it when it lies ``r`` steps ahead (``r`` 0: not on the
    ray) before the table's stop."""
    n = 0
    while True:
        v = int(table[_u(i + n * step), k])
        reach = SPAN if v == SAT else abs(v)
        if 0 < r - n <= reach:
            return i + r * step, r
        if v == SAT:
            n += SPAN
        elif v > 0:
            return i + (n + v) * step, n + v
        else:
            return -1, 0


@njit(cache=True, nogil=True, inline="always")
def _diagonal(table: np.ndarray, i: int, k: int, step: int, wp: int, dx: int,
              dy: int) -> tuple[int, int]:
    """A diagonal jump from ``i`` along ``k`` (``step``: its offset), the goal ``(dx, dy)``
    away: its stop (or -1) and the number of steps. The goal makes the cell in its row or
    column a stop (when the straight ray from there reaches it) before the table's stop."""
    m = 0  # the steps to the goal's row or column; 0: the goal is not ahead on both axes
    kr = 0
    r = 0
    if dx * _DX[k] > 0 and dy * _DY[k] > 0:
        ax, ay = abs(dx), abs(dy)
        m = min(ax, ay)
        r = abs(ax - ay)
        kr = (0 if _DX[k] > 0 else 4) if ax > ay else (2 if _DY[k] > 0 else 6)
    n = 0
    while True:
        v = int(table[_u(i + n * step), k])
        reach = SPAN if v == SAT else abs(v)
        if 0 < m - n <= reach:
            c = i + m * step
            if r == 0 or _straight(table, c, kr, _DY[kr] * wp + _DX[kr], r)[0] >= 0:
                return c, m
        if v == SAT:
            n += SPAN
        elif v > 0:
            return i + (n + v) * step, n + v
        else:
            return -1, 0


@njit(cache=True, nogil=True, inline="always")
def _successor_mask(state: np.ndarray, i: int, k: int, wp: int) -> int:
    """Directions (bit k for direction k of :mod:`service.core.search`) to jump along from
    ``i``, reached along direction ``k`` (:data:`START` for the start); see the module
    docstring. Only the start's moves are checked here: every jump checks its own first
    step."""
    if k == START:
        nb = 0
        for d in range(8):
            if state[_u(i + _DY[d] * wp + _DX[d])] != _BLOCKED:
                nb |= 1 << d
        return int(_MOVES[nb])
    if k & 1:  # diagonal
        return (1 << k) | (1 << ((k + 1) & 7)) | (1 << ((k + 7) & 7))
    mask = 1 << k
    step = _DY[k] * wp + _DX[k]
    for turn in (2, 6):  # the two sides: 90 degrees left and right of k
        s = (k + turn) & 7
        side = _DY[s] * wp + _DX[s]
        if state[_u(i - step + side)] == _BLOCKED and state[_u(i + side)] != _BLOCKED:
            mask |= (1 << s) | (1 << ((k + (1 if turn == 2 else 7)) & 7))
    return mask


@njit(cache=True, nogil=True, inline="always")
def _jump_points(state: np.ndarray, table: np.ndarray | None, i: int, k_in: int, gi: int,
                 wp: int, goal: int, inv_wp: float, gx: int, gy: int, js: np.ndarray,
                 gs: np.ndarray, ks: np.ndarray) -> int:
    """The open or unseen jump points reached from ``i`` (reached along direction ``k_in``, at
    cost ``gi``; the goal at ``goal``, padded ``(gx, gy)``) along its successor directions
    (:func:`_successor_mask`) into ``js``, their costs through ``i`` into ``gs``, the direction
    of each jump into ``ks``; returns their number. The jumps scan ``state``, or read ``table``
    (:mod:`service.core.jumptable`) when there is one: ``table is None`` is decided when numba
    compiles (two kernels, as ``dirs`` in :func:`service.core.search.exact_chunk`)."""
    mask = _successor_mask(state, i, k_in, wp)
    y = row_of(i, inv_wp)
    dx = gx - (i - y * wp)
    dy = gy - y
    m = 0
    while mask:  # the set bits in turn
        k = _LOWEST[_u(mask)]
        mask &= mask - 1
        h = _DX[_u(k)]
        v = _DY[_u(k)] * wp
        if table is not None:
            if k & 1:
                j, n = _diagonal(table, i, k, h + v, wp, dx, dy)
            else:
                ahead = dx * _DX[_u(k)] + dy * _DY[_u(k)]  # the goal's steps along the ray
                on_ray = dx * _DY[_u(k)] == dy * _DX[_u(k)]
                j, n = _straight(table, i, k, h + v, ahead if on_ray else 0)
        elif k & 1:
            j, n = _jump_diagonal(state, i, h, v, wp, goal)
        elif k & 2:
            j, n = _jump_straight(state, i, v, 1, goal)
        else:
            j, n = _jump_straight(state, i, h, wp, goal)
        if j >= 0 and state[_u(j)] != _CLOSED:
            js[_u(m)] = j
            gs[_u(m)] = gi + n * _COST[_u(k)]
            ks[_u(m)] = k
            m += 1
    return m


@njit(cache=True, nogil=True, inline="always")
def _reach(state: np.ndarray, g: np.ndarray, parent: np.ndarray, dirs: np.ndarray, j: int,
           ng: int, i: int, k: int) -> bool:
    """Open the jump point ``j`` at cost ``ng`` from ``i`` along direction ``k`` unless it is
    open at a cost no higher; returns whether it did."""
    if not _relax(state, g, parent, j, ng, i):
        return False
    dirs[_u(j)] = k
    return True


@njit(cache=True, nogil=True, inline="always")
def _h(j: int, wp: int, inv_wp: float, gx: int, gy: int) -> int:
    """The octile ``H`` of the padded cell ``j``."""
    jy = row_of(j, inv_wp)
    return _octile(abs(gx - (j - jy * wp)), abs(gy - jy))
