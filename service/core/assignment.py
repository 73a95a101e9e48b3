"""The linear sum assignment as a numba kernel, for the tracker's one-kernel update
(:mod:`service.core.tracking`): the shortest augmenting path algorithm of Crouse (On
implementing 2D rectangular assignment algorithms, IEEE TAES 52(4), 2016, pp. 1685-1686), step
for step as ``scipy.optimize.linear_sum_assignment`` does it (a tall matrix transposed, the
columns scanned from the last, a tie won by an unassigned column), so that it picks the same
pairs, ties included (``tests/test_assignment.py`` holds it to scipy's on random matrices)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def assign(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows and columns ``(min(R, C),)`` of the least-cost assignment of the finite
    ``cost`` ``(R, C)``, sorted by row (``linear_sum_assignment(cost)``)."""
    nr, nc = cost.shape
    if nr == 0 or nc == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    transpose = nc < nr
    c = cost.T.copy() if transpose else cost
    if transpose:
        nr, nc = nc, nr
    u, v = np.zeros(nr), np.zeros(nc)
    shortest = np.empty(nc)
    path = np.full(nc, -1, dtype=np.int64)
    col4row = np.full(nr, -1, dtype=np.int64)
    row4col = np.full(nc, -1, dtype=np.int64)
    in_rows = np.zeros(nr, dtype=np.bool_)
    in_cols = np.zeros(nc, dtype=np.bool_)
    remaining = np.empty(nc, dtype=np.int64)
    for cur in range(nr):
        min_val = 0.0
        left = nc
        for it in range(nc):
            remaining[it] = nc - it - 1
        in_rows[:] = False
        in_cols[:] = False
        shortest[:] = np.inf
        i, sink = cur, -1
        while sink == -1:
            index, lowest = -1, np.inf
            in_rows[i] = True
            for it in range(left):
                j = remaining[it]
                r = min_val + c[i, j] - u[i] - v[j]
                if r < shortest[j]:
                    path[j] = i
                    shortest[j] = r
                if shortest[j] < lowest or (shortest[j] == lowest and row4col[j] == -1):
                    lowest = shortest[j]
                    index = it
            min_val = lowest
            j = remaining[index]
            if row4col[j] == -1:
                sink = j
            else:
                i = row4col[j]
            in_cols[j] = True
            left -= 1
            remaining[index] = remaining[left]
        u[cur] += min_val
        for i in range(nr):
            if in_rows[i] and i != cur:
                u[i] += min_val - shortest[col4row[i]]
        for j in range(nc):
            if in_cols[j]:
                v[j] -= min_val - shortest[j]
        j = sink
        while True:
            i = path[j]
            row4col[j] = i
            col4row[i], j = j, col4row[i]
            if i == cur:
                break
    if transpose:
        order = np.argsort(col4row)
        return col4row[order], order.astype(np.int64)
    return np.arange(nr), col4row
