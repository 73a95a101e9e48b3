"""The jump rules of jump point search (:mod:`service.core.jps`, whose docstring states them):
straight and diagonal jumps, by scanning the cell states or on the JPS+ jump table
(:mod:`service.core.jumptable`), and the successor directions of a node (:func:`_aim`,
:func:`_directions`, :func:`_jump`). Shared by the weighted jps kernel and the exact bucket
kernel of :mod:`service.core.search`, which loop over the jumps and relax them themselves: an
inlined helper writing one expansion's jump points into arrays cost about twice the jumps
(numba's reference counts of the arrays it takes; 75 -> 30-39 ns per expansion's jumps on a
random 400x400 map, the jumps alone in a loop), and one relaxing a jump point (round 13)
1.2-1.7x the kernel's CPU (:mod:`service.core.search`).

Measured and not used (issue 23, kernel alone against a copy of the kernels before, in one
process, CPU time, min of 5-7, 4 random 1000x1000 maps, load 10-15): straight jumps scanning
bit-packed rows and columns (``uint64`` words of the cells where a jump stops, the first found
by a trailing- or leading-zero count, as in Harabor & Grastien 2014's block-based scanning)
made exact jps 1.25-1.34x slower. A straight scan alone got 25-30 % faster, but on these maps a
jump is 1-3 cells long (a diagonal jump 0.4 steps on average), so the per-call cost of the
diagonal jump and building the row and column bit lines (0.8 ms per search) outweigh it;
skipping the jumps whose first step is blocked (the free-neighbour mask) and inlining the
straight jump gave 0.98-1.0x, within noise. The jump table alone (round 9), with the jump
points still written by a helper, was as fast as scanning on those maps (1.0-1.05x): there
66 % of the straight and 80 % of the diagonal jumps end at a wall within 1-2 cells, so a jump
costs about the same read either way; on rooms maps, where jumps are long, a query is 6-13x
faster.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .cells import _BLOCKED, _DX, _DY, _MOVES, _octile, _relax, _u, row_of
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


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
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
def _aim(dx: int, dy: int) -> tuple[int, int, int, int, int, int]:
    """The goal ``(dx, dy) != (0, 0)`` away, for the jumps from a node: ``(dx, dy)`` and the
    directions along which a jump may meet it, with the steps to it (-1 for none): the
    straight one pointing at it and its distance, the diagonal of its quadrant and the steps to
    the goal's row or column."""
    if dy == 0:
        return dx, dy, (0 if dx > 0 else 4), abs(dx), -1, 0
    if dx == 0:
        return dx, dy, (2 if dy > 0 else 6), abs(dy), -1, 0
    diagonal = (1 if dx > 0 else 3) if dy > 0 else (7 if dx > 0 else 5)
    return dx, dy, -1, 0, diagonal, min(abs(dx), abs(dy))


@njit(cache=True, nogil=True, inline="always")
def _stoppable(table: np.ndarray, i: int, k_line: int, k_diag: int) -> int:
    """Directions in which a jump from ``i`` may stop: a positive table entry (a jump point
    ahead, or saturated; without branches: on a random map most jumps end at a wall, a coin
    toss each) or towards the goal (:func:`_aim`)."""
    bits = (1 << k_line if k_line >= 0 else 0) | (1 << k_diag if k_diag >= 0 else 0)
    for k in range(8):
        bits |= int(table[_u(i), k] > 0) << k
    return bits


@njit(cache=True, nogil=True, inline="always")
def _table_jump(table: np.ndarray, i: int, k: int, wp: int,
                aim: tuple[int, int, int, int, int, int]) -> tuple[int, int]:
    """The jump from ``i`` along ``k`` on the table, the goal :func:`_aim` away: the stop (or
    -1) and the number of steps. One read when the table's entry ends before the goal's
    distance; else :func:`_straight` or :func:`_diagonal` (not inlined: rare, and their code
    inlined here slowed every jump)."""
    dx, dy, k_line, r_line, k_diag, r_diag = aim
    e = int(table[_u(i), k])
    near = r_line if k == k_line else (r_diag if k == k_diag else SAT)  # steps to the goal
    step = _DY[_u(k)] * wp + _DX[_u(k)]
    if e != SAT and abs(e) < near:
        return (i + e * step, e) if e > 0 else (-1, 0)
    if k & 1:
        return _diagonal(table, i, k, step, wp, dx, dy)
    return _straight(table, i, k, step, r_line if k == k_line else 0)


@njit(cache=True, nogil=True, inline="always")
def _scan_jump(state: np.ndarray, i: int, k: int, wp: int, goal: int) -> tuple[int, int]:
    """The jump from ``i`` along ``k`` scanning the cells: the stop (or -1) and the steps."""
    h = _DX[_u(k)]
    v = _DY[_u(k)] * wp
    if k & 1:
        return _jump_diagonal(state, i, h, v, wp, goal)
    if k & 2:
        return _jump_straight(state, i, v, 1, goal)
    return _jump_straight(state, i, h, wp, goal)


@njit(cache=True, nogil=True, inline="always")
def _directions(state: np.ndarray, table: np.ndarray | None, i: int, k: int, wp: int,
                aim: tuple[int, int, int, int, int, int]) -> int:
    """The directions to jump along from ``i``, reached along ``k``
    (:func:`_successor_mask`); on a jump table only those in which a jump may stop
    (:func:`_stoppable`, the goal :func:`_aim` away)."""
    mask = _successor_mask(state, i, k, wp)
    if table is not None:
        mask &= _stoppable(table, i, aim[2], aim[4])
    return mask


@njit(cache=True, nogil=True, inline="always")
def _jump(state: np.ndarray, table: np.ndarray | None, i: int, k: int, wp: int, goal: int,
          aim: tuple[int, int, int, int, int, int]) -> tuple[int, int]:
    """The jump from ``i`` along ``k``, the goal :func:`_aim` away: on the ``table`` (JPS+;
    :func:`_table_jump`) or, when it is None (pruned when numba compiles), scanning
    (:func:`_scan_jump`). Returns the stop (or -1) and the steps."""
    if table is not None:
        return _table_jump(table, i, k, wp, aim)
    return _scan_jump(state, i, k, wp, goal)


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
