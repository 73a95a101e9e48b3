"""JPS+ (Harabor & Grastien 2014, "Improving jump point search", the preprocessed variant): a
per-grid table of the straight and diagonal jump distances, so that a jump of
:mod:`service.core.jumps` is one or two table reads instead of a scan.

The table is built once per blocked grid (:func:`jump_table`; :meth:`GridMap.jump_table
<service.core.grid.GridMap.jump_table>` caches it with the grid's inflation) over the padded
cell layout of :func:`~service.core.cells.padded_state`: row ``c`` (a padded cell), column ``k``
(a direction of :mod:`service.core.cells`), an ``int8``:

* ``1 .. 126``: a jump from ``c`` along ``k`` stops at a jump point that many steps away;
* ``0 .. -126``: it takes ``-v`` free steps and then meets a blocked cell (or, diagonally, a step
  it may not take): no jump point;
* :data:`SAT` (127): the first :data:`SPAN` steps are free and none is a jump point; the jump
  goes on from the cell :data:`SPAN` steps away (read its entry). Saturation keeps the table at
  8 bytes per cell (a 4000x4000 grid: 128 MB, less than one of its float64 clearance fields)
  and exact at any distance.

The jump points are those of :mod:`service.core.jps`'s rules without the goal (a query adds the
goal, :mod:`service.core.jumps`): a straight jump stops at the first cell with a forced side
(the cell behind it on that side blocked, the side free); a diagonal jump at the first cell
from which a straight jump along either component finds a jump point before a blocked cell.
Building it: one sweep per direction over the cells, each cell from its successor along that
direction (the straight ones first: the diagonal sweeps read which straight rays hold a jump
point, kept as four bits per cell while building).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .cells import _BLOCKED, _DX, _DY, _u, padded_state

SAT = 127
"""Table value: :data:`SPAN` free steps without a jump point, go on from there."""
SPAN = 126
"""Steps a saturated entry vouches for."""
MIN_RUN = 2.0
"""[cells] The mean jump (to a jump point or a wall, over the free cells and the 8 directions)
below which a grid's searches scan instead (:func:`pays`)."""
SAMPLE = 256
"""[cells] Side of the central window whose table decides first whether a larger grid's may
pay (:func:`paying_table`)."""


@njit(cache=True, nogil=True, inline="always")
def _next(w: int) -> int:
    """The entry of a cell whose successor (one step on) has the entry ``w`` and is not itself a
    stop: one step more, saturated (126 + 1 is :data:`SAT`: 126 steps without a stop)."""
    up = int(w > 0)
    w1 = w - 1 + 2 * up  # one step farther: w + 1 (a jump point) or w - 1 (a wall)
    sat = int(w1 == SAT + 1) | int(w1 == -SPAN - 1)
    return w1 + (SAT - w1) * sat


@njit(cache=True, nogil=True)
def _build(state: np.ndarray, wp: int, table: np.ndarray) -> None:
    """Fill ``table`` (``(state.size, 8)``) from the padded cell states ``state`` (written with
    selects rather than branches: on a random map every test is a coin toss)."""
    n = state.size
    rays = np.zeros(n, dtype=np.uint8)  # bit k // 2: the straight ray k holds a jump point
    for k in (0, 2, 4, 6, 1, 3, 5, 7):
        h = _DX[k]
        v = _DY[k] * wp
        step = h + v
        s = (k + 2) & 7
        side = _DY[s] * wp + _DX[s]
        parts = (1 << (((k + 7) & 7) >> 1)) | (1 << (((k + 1) & 7) >> 1))  # diagonal: its rays
        bit = 1 << (k >> 1)
        lo, hi = wp + 1, n - wp - 1  # the border rows are blocked: never read as a start
        for t in range(lo, hi):
            c = lo + hi - 1 - t if step > 0 else t  # the successor c + step comes first
            nx = c + step
            ok = int(state[_u(c)] != _BLOCKED) & int(state[_u(nx)] != _BLOCKED)
            w = _next(int(table[_u(nx), k]))
            if k & 1:
                ok &= int(state[_u(c + h)] != _BLOCKED) & int(state[_u(c + v)] != _BLOCKED)
                stop = int((rays[_u(nx)] & parts) != 0)
            else:
                left = int(state[_u(c + side)] == _BLOCKED) & int(state[_u(nx + side)] != _BLOCKED)
                right = int(state[_u(c - side)] == _BLOCKED) & int(state[_u(nx - side)] != _BLOCKED)
                stop = left | right  # a forced side at the successor
                rays[_u(c)] |= ok * (bit * stop | (rays[_u(nx)] & bit))
            table[_u(c), k] = ok * (stop + (1 - stop) * w)


@njit(cache=True, nogil=True)
def _steps(table: np.ndarray) -> int:
    """The sum of the entries' magnitudes (steps to a stop or a wall; :data:`SPAN` saturated)."""
    total = 0
    for c in range(table.shape[0]):
        for k in range(8):
            v = int(table[c, k])
            total += SPAN if v == SAT else abs(v)
    return total


def pays(table: np.ndarray, blocked: np.ndarray) -> bool:
    """Whether jumps on ``table`` (of ``blocked``) beat scanning: a mean jump of at least
    :data:`MIN_RUN` cells. Measured (round 9, CPU, A/B in the same minutes, load 15): on random
    maps (mean 0.6-0.8 cells; 30-40 % blocked) exact jps on the table took 1.03-1.10x the
    scanning search's time (a jump that ends within a cell or two reads about as much either
    way, and the table's 8 bytes per cell are out of cache); on rooms and the MovingAI maps
    (mean 3.3-38) 0.2-0.75x."""
    free = int(blocked.size - np.count_nonzero(blocked))
    return free > 0 and _steps(table) >= MIN_RUN * 8 * free


def paying_table(blocked: np.ndarray) -> np.ndarray | None:
    """:func:`jump_table` of ``blocked`` where it :func:`pays`, else None. On a grid larger
    than :data:`SAMPLE` cells a side the table of its central window decides first, so that a
    random-like map does not pay a whole build to drop it (1000x1000: ~35 ms, the window ~2)."""
    h, w = blocked.shape
    if h > SAMPLE or w > SAMPLE:
        y0, x0 = max(0, (h - SAMPLE) // 2), max(0, (w - SAMPLE) // 2)
        window = blocked[y0:y0 + SAMPLE, x0:x0 + SAMPLE]
        if not pays(jump_table(window), window):
            return None
    table = jump_table(blocked)
    return table if pays(table, blocked) else None


def jump_table(blocked: np.ndarray) -> np.ndarray:
    """The read-only JPS+ table (module docstring) of ``blocked[cy, cx]``: ``((h + 2) * (w + 2),
    8)`` ``int8``."""
    return table_of(*padded_state(blocked))


def table_of(state: np.ndarray, wp: int) -> np.ndarray:
    """:func:`jump_table` from the padded cell states (free or blocked) and the row width."""
    table = np.zeros((state.size, 8), dtype=np.int8)  # the border rows stay 0
    _build(state, wp, table)
    table.setflags(write=False)
    return table
