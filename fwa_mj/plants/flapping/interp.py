"""Tensor-product Catmull-Rom interpolation on uniform grids, compiled, with its gradient
(docs/aero_database.md, "Interpolation").

A table of k axes holds C channels at every node of a uniform grid per axis. Along each axis
the value at x is the Catmull-Rom cubic through the four nearest nodes (C1: its slope is
continuous across nodes, so the gradient that trim and inverse solvers follow has no jumps);
at an end the missing node is the linear extrapolation ``2 p_0 - p_1`` folded into the
weights, so a linear function is reproduced everywhere and a quadratic one inside the grid.
An axis of two nodes is linear, of one node constant. Outside the grid x is clipped to it
(the value of the nearest edge, slope zero along that axis; on an edge node, to within
EDGE_SLACK of the spacing, the slope of the cell inside): the map never extrapolates.

The k-dimensional value is the tensor product of the per-axis weights; it is computed by
contracting one axis at a time (the leading axis first), carrying the value and the
derivatives along the axes contracted so far as separate channels: for a wing table (k = 5,
C = 8) about 13 k multiply-adds for the value and all five partial derivatives, against some
50 k for the direct sum over the 4^5 nodes.

Tables are stored flat, one after another, in one float64 array ``data``; ``layout``
(:func:`pack`) says where each starts and its axes, so that one compiled call reads every
table of a map (:mod:`fwa_mj.plants.flapping.wrench_map`). :func:`interpolate_reference` is
the same interpolant written independently in numpy (grids as arrays, weights by
``searchsorted``, the product by ``einsum``): the compiled code's test oracle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from fwa_mj._jit import jit

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["MAX_AXES", "Layout", "pack", "uniform_grid_problem", "axis_weights", "interpolate",
           "slice_leading", "interpolate_reference", "weights_reference"]

#: the most axes a table may have
MAX_AXES = 5
#: a point this share of the spacing beyond an edge node still has the edge's slope (the
#: settings' bounds equal the grid's edges up to rounding)
EDGE_SLACK = 1e-9
#: layout rows: [offset, k, C, n_0 .. n_(MAX_AXES-1)] (int) and [lo_0, step_0, ...] (float)
_LI_OFFSET, _LI_K, _LI_C, _LI_N = 0, 1, 2, 3


class Layout:
    """Where the tables of a packed map are in its ``data`` array: ``ints`` (ntables,
    3 + MAX_AXES) [offset, axes k, channels C, nodes per axis...], ``floats`` (ntables,
    2 MAX_AXES) [first node, spacing] per axis."""

    def __init__(self, ints: IntArray, floats: Array):
        self.ints = ints
        self.floats = floats


def uniform_grid_problem(grid: Array) -> str | None:
    """Why `grid` is not a grid this module interpolates on (None: it is): finite, strictly
    increasing and uniformly spaced to 1e-9 of its spacing (a single node is a grid)."""
    g = np.asarray(grid, dtype=float)
    if g.ndim != 1 or g.size < 1 or not np.all(np.isfinite(g)):
        return "expected a non-empty one-dimensional array of finite numbers"
    if g.size == 1:
        return None
    d = np.diff(g)
    if not np.all(d > 0):
        return "expected strictly increasing nodes"
    if np.max(np.abs(d - d[0])) > 1e-9 * d[0]:
        return "expected uniformly spaced nodes"
    return None


def pack(tables: Sequence[tuple[Array, Sequence[Array]]]) -> tuple[Array, Layout]:
    """(data, layout) of tables given as (values (n_0, ..., n_(k-1), C), grids (k,) of
    uniform nodes); table i is addressed as i by :func:`interpolate`."""
    ints = np.zeros((len(tables), 3 + MAX_AXES), dtype=np.int64)
    floats = np.zeros((len(tables), 2 * MAX_AXES))
    chunks = []
    offset = 0
    for i, (values, grids) in enumerate(tables):
        v = np.ascontiguousarray(values, dtype=np.float64)
        k = len(grids)
        if k > MAX_AXES or v.ndim != k + 1:
            raise ValueError(f"table {i}: expected {k} axes and a channel axis, got shape "
                             f"{v.shape}")
        ints[i, _LI_OFFSET], ints[i, _LI_K], ints[i, _LI_C] = offset, k, v.shape[-1]
        for a, g in enumerate(grids):
            why = uniform_grid_problem(g)
            if why is not None or len(g) != v.shape[a]:
                raise ValueError(f"table {i}, axis {a}: {why or 'grid and table disagree'}")
            ints[i, _LI_N + a] = len(g)
            floats[i, 2 * a] = float(g[0])
            floats[i, 2 * a + 1] = float(g[1] - g[0]) if len(g) > 1 else 1.0
        chunks.append(v.reshape(-1))
        offset += v.size
    data = np.concatenate(chunks) if chunks else np.zeros(0)
    return data, Layout(ints, floats)


def _axis_weights(lo: float, step: float, n: int, x: float, idx: IntArray, w: Array,
                  dw: Array) -> None:
    """The four node indices idx, weights w and weights' derivatives dw (per unit of x) of
    the Catmull-Rom interpolant at x along one uniform axis (module doc)."""
    if n == 1:
        for j in range(4):
            idx[j] = 0
            w[j] = 0.0
            dw[j] = 0.0
        w[0] = 1.0
        return
    hi = lo + (n - 1) * step
    # an edge node counts as inside to EDGE_SLACK of the spacing: a bound that equals the
    # grid's edge but for rounding keeps its one-sided slope
    slack = EDGE_SLACK * step
    inside = 1.0
    if x < lo - slack or x > hi + slack:
        inside = 0.0
    if x < lo:
        x = lo
    elif x > hi:
        x = hi
    s = (x - lo) / step
    i = int(math.floor(s))
    if i > n - 2:
        i = n - 2
    if i < 0:
        i = 0
    t = s - i
    t2 = t * t
    t3 = t2 * t
    w[0] = (-t + 2.0 * t2 - t3) / 2.0
    w[1] = (2.0 - 5.0 * t2 + 3.0 * t3) / 2.0
    w[2] = (t + 4.0 * t2 - 3.0 * t3) / 2.0
    w[3] = (-t2 + t3) / 2.0
    g = inside / step
    dw[0] = (-1.0 + 4.0 * t - 3.0 * t2) / 2.0 * g
    dw[1] = (-10.0 * t + 9.0 * t2) / 2.0 * g
    dw[2] = (1.0 + 8.0 * t - 9.0 * t2) / 2.0 * g
    dw[3] = (-2.0 * t + 3.0 * t2) / 2.0 * g
    idx[0], idx[1], idx[2], idx[3] = i - 1, i, i + 1, i + 2
    if idx[0] < 0:  # ghost p_-1 = 2 p_0 - p_1
        w[1] += 2.0 * w[0]
        w[2] -= w[0]
        dw[1] += 2.0 * dw[0]
        dw[2] -= dw[0]
        w[0] = 0.0
        dw[0] = 0.0
        idx[0] = 0
    if idx[3] > n - 1:  # ghost p_n = 2 p_(n-1) - p_(n-2)
        w[2] += 2.0 * w[3]
        w[1] -= w[3]
        dw[2] += 2.0 * dw[3]
        dw[1] -= dw[3]
        w[3] = 0.0
        dw[3] = 0.0
        idx[3] = n - 1


axis_weights = jit(_axis_weights)


def _neighbourhood(off: int, k: int, idx: IntArray, stride: IntArray, comb: IntArray) -> None:
    """comb (4^(k-1),) = the table offsets of the neighbourhood's nodes over axes 1..k-1
    (axis 1 slowest), from the table's offset off."""
    comb[0] = off
    filled = 1
    for a in range(1, k):
        for j in range(filled - 1, -1, -1):
            b = comb[j]
            for d in range(4):
                comb[4 * j + d] = b + idx[a, d] * stride[a]
        filled *= 4


neighbourhood_kernel = jit(_neighbourhood)


def _interpolate(data: Array, li: IntArray, lf: Array, table: int, x: Array, nc: int,
                 want: NDArray[np.bool_], val: Array, grad: Array) -> None:
    """val[:nc] = the first nc channels of table `table` at x (k,); grad[a, :nc] = their
    derivative along each axis a with want[a] (other rows left alone). Leading axis first
    (module doc); the inner loops run over contiguous channels and nodes."""
    off = li[table, _LI_OFFSET]
    k = li[table, _LI_K]
    C = li[table, _LI_C]
    kk = max(k, 1)
    idx = np.empty((kk, 4), dtype=np.int64)
    w = np.empty((kk, 4))
    dw = np.empty((kk, 4))
    stride = np.empty(kk, dtype=np.int64)
    s = C
    for a in range(k - 1, -1, -1):
        axis_weights(lf[table, 2 * a], lf[table, 2 * a + 1], li[table, _LI_N + a], x[a],
                     idx[a], w[a], dw[a])
        stride[a] = s
        s *= li[table, _LI_N + a]
    if k == 0:
        for c in range(nc):
            val[c] = data[off + c]
        return
    # channels: 0 the value, then one derivative per wanted axis contracted so far
    axis_of = np.empty(kk + 1, dtype=np.int64)
    # the leading axis contracted while gathering the 4^(k-1) neighbourhood of the others
    rest = 1
    for _ in range(k - 1):
        rest *= 4
    nch = 2 if want[0] else 1
    axis_of[1] = 0
    size = rest * nc
    comb = np.empty(rest, dtype=np.int64)
    neighbourhood_kernel(off, k, idx, stride, comb)
    lead = np.empty(4, dtype=np.int64)
    for i in range(4):
        lead[i] = idx[0, i] * stride[0]
    cur = np.zeros(nch * size)
    for j in range(rest):
        flat = comb[j]
        o = j * nc
        for i in range(4):
            base = flat + lead[i]
            wi = w[0, i]
            for c in range(nc):
                cur[o + c] += wi * data[base + c]
            if nch == 2:
                di = dw[0, i]
                for c in range(nc):
                    cur[size + o + c] += di * data[base + c]
    # the other axes: every channel by the weights, the value also by their derivatives
    for a in range(1, k):
        R = size // 4
        new_nch = nch + 1 if want[a] else nch
        nxt = np.zeros(new_nch * R)
        for ch in range(nch):
            src = ch * size
            dst = ch * R
            for i in range(4):
                wi = w[a, i]
                b = src + i * R
                for r in range(R):
                    nxt[dst + r] += wi * cur[b + r]
        if want[a]:
            dst = nch * R
            axis_of[nch] = a
            for i in range(4):
                di = dw[a, i]
                b = i * R
                for r in range(R):
                    nxt[dst + r] += di * cur[b + r]
        cur = nxt
        nch = new_nch
        size = R
    for c in range(nc):
        val[c] = cur[c]
    for ch in range(1, nch):
        a = axis_of[ch]
        for c in range(nc):
            grad[a, c] = cur[ch * nc + c]


interpolate = jit(_interpolate)


def _slice_leading(data: Array, li: IntArray, lf: Array, table: int, x: Array, m: int,
                   out: Array) -> None:
    """out (n_m ... n_(k-1) C, flat) = table `table` with its first m axes interpolated at
    x[:m] and the others kept on their nodes: the same interpolant (a tensor product), so
    interpolating the slice along the rest equals interpolating the table (to rounding)."""
    off = li[table, _LI_OFFSET]
    k = li[table, _LI_K]
    C = li[table, _LI_C]
    chunk = C
    for a in range(m, k):
        chunk *= li[table, _LI_N + a]
    idx = np.empty((max(m, 1), 4), dtype=np.int64)
    w = np.empty((max(m, 1), 4))
    dw = np.empty((max(m, 1), 4))
    stride = np.empty(max(m, 1), dtype=np.int64)
    s = chunk
    for a in range(m - 1, -1, -1):
        axis_weights(lf[table, 2 * a], lf[table, 2 * a + 1], li[table, _LI_N + a], x[a],
                     idx[a], w[a], dw[a])
        stride[a] = s
        s *= li[table, _LI_N + a]
    for r in range(chunk):
        out[r] = 0.0
    combos = 1
    for _ in range(m):
        combos *= 4
    for j in range(combos):
        flat = off
        weight = 1.0
        rem = j
        for a in range(m - 1, -1, -1):
            d = rem & 3
            rem >>= 2
            flat += idx[a, d] * stride[a]
            weight *= w[a, d]
        if weight == 0.0:
            continue
        for r in range(chunk):
            out[r] += weight * data[flat + r]


slice_leading = jit(_slice_leading)


def weights_reference(grid: Array, x: float) -> tuple[IntArray, Array, Array]:
    """(idx (4,), w (4,), dw (4,)) of :func:`axis_weights`, in numpy from the grid's nodes
    (an independent derivation: the cell by ``searchsorted``, the weights as the Catmull-Rom
    basis matrix times (1, t, t^2, t^3) and its derivative)."""
    g = np.asarray(grid, dtype=float)
    n = g.size
    if n == 1:
        return np.zeros(4, dtype=np.int64), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(4)
    h = g[1] - g[0]
    inside = g[0] - EDGE_SLACK * h <= x <= g[-1] + EDGE_SLACK * h
    xc = min(max(x, g[0]), g[-1])
    i = int(np.clip(np.searchsorted(g, xc, side="right") - 1, 0, n - 2))
    t = (xc - g[i]) / h
    basis = 0.5 * np.array([[0.0, -1.0, 2.0, -1.0], [2.0, 0.0, -5.0, 3.0],
                            [0.0, 1.0, 4.0, -3.0], [0.0, 0.0, -1.0, 1.0]])
    w = basis @ np.array([1.0, t, t * t, t ** 3])
    dw = basis @ np.array([0.0, 1.0, 2.0 * t, 3.0 * t * t]) / h * float(inside)
    idx = np.array([i - 1, i, i + 1, i + 2])
    # ghosts: p_-1 = 2 p_0 - p_1 and p_n = 2 p_(n-1) - p_(n-2) folded in
    fold = np.eye(4)
    if idx[0] < 0:
        fold[0] = [0.0, 2.0, -1.0, 0.0]
    if idx[3] > n - 1:
        fold[3] = [0.0, -1.0, 2.0, 0.0]
    w, dw = fold.T @ w, fold.T @ dw
    return np.clip(idx, 0, n - 1), w, dw


def interpolate_reference(values: Array, grids: Sequence[Array], x: Sequence[float]
                          ) -> tuple[Array, Array]:
    """(value (C,), gradient (k, C)) of the table `values` (n_0, ..., n_(k-1), C) on `grids`
    at x (k,): :func:`interpolate` in numpy (module doc)."""
    k = len(grids)
    parts = [weights_reference(g, float(xi)) for g, xi in zip(grids, x, strict=True)]
    block = np.asarray(values)[np.ix_(*(p[0] for p in parts))]  # (4,) * k + (C,)
    letters = "abcde"[:k]
    spec = ",".join(letters) + "," + letters + "z->z"
    val = np.einsum(spec, *(p[1] for p in parts), block)
    grad = np.array([np.einsum(spec, *(p[2] if a == b else p[1] for b, p in enumerate(parts)),
                               block) for a in range(k)])
    return val, grad.reshape(k, -1)
