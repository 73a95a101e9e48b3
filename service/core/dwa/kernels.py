"""Fused per-point loops of the DWA step (numba): each replaces a chain of numpy passes over the
``(n, T)`` rollout arrays, with the same floating-point operations in the same order (so the
same results), and no temporaries."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def lookup(values: np.ndarray, stride: int, height: int, ox: float, oy: float, res: float,
           x: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:
    """``out[i] = values[cell(i)] - res * |g_i - cell(i)|`` for the 1-D world points ``x``,
    ``y``: ``g = (p - origin) / res - 0.5`` the continuous cell coordinates, ``cell`` the
    nearest cell centre clipped to the one-cell padding of ``values`` (flat, ``stride`` columns,
    ``height`` rows without the padding)."""
    n = x.size
    flat = np.empty(n, dtype=np.int64)
    for i in range(n):  # vectorises: no gather in this loop
        gx = (x[i] - ox) / res - 0.5
        gy = (y[i] - oy) / res - 0.5
        ix = min(max(np.rint(gx), -1.0), stride - 2.0)
        iy = min(max(np.rint(gy), -1.0), float(height))
        dx = gx - ix
        dy = gy - iy
        out[i] = math.sqrt(dx * dx + dy * dy) * res
        flat[i] = (int(iy) + 1) * stride + int(ix) + 1
    for i in range(n):
        out[i] = values[flat[i]] - out[i]


@njit(cache=True)
def first_below(a: np.ndarray, threshold: float) -> np.ndarray:
    """Per row of ``a`` ``(n, T)``: the index of the first value below ``threshold``, ``T``
    when there is none."""
    n, t = a.shape
    out = np.full(n, t, dtype=np.int64)
    for i in range(n):
        for k in range(t):
            if a[i, k] < threshold:
                out[i] = k
                break
    return out


@njit(cache=True)
def nearest(x: np.ndarray, y: np.ndarray, gx: float, gy: float) -> tuple[np.ndarray, np.ndarray]:
    """Per row of ``x``, ``y`` ``(n, T)``: the index of the first point nearest to ``(gx, gy)``
    and its squared distance."""
    n, t = x.shape
    index = np.zeros(n, dtype=np.int64)
    dist2 = np.empty(n)
    for i in range(n):
        best = np.inf
        for k in range(t):
            dx = gx - x[i, k]
            dy = gy - y[i, k]
            d = dx * dx + dy * dy
            if d < best:
                best = d
                index[i] = k
        dist2[i] = best
    return index, dist2


@njit(cache=True)
def row_min(a: np.ndarray) -> np.ndarray:
    """The minimum of each row of ``a`` ``(n, T)``, ``T >= 1``."""
    n, t = a.shape
    out = np.empty(n)
    for i in range(n):
        m = a[i, 0]
        for k in range(1, t):
            m = min(m, a[i, k])
        out[i] = m
    return out
