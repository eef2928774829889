"""A small box-constrained convex quadratic programme, compiled (docs/aero_database.md): the
step of the allocator (:mod:`.allocator`) and of the map's trim and inverse solvers
(:mod:`.solve`), each a bounded linear least squares ``min |A x - b|^2, lo <= x <= hi`` in
its normal-equation form ``H = A'A, g = A'b`` with a handful of variables."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fwa_mj._jit import jit

Array = NDArray[np.float64]

__all__ = ["solve_spd", "box_qp"]


def _solve_spd(H: Array, g: Array, free: NDArray[np.bool_], x: Array) -> None:
    """x[free] = H[free, free]^-1 (g[free] - H[free, fixed] x[fixed]) by Gaussian elimination
    with partial pivoting (H symmetric positive definite, n <= 5)."""
    n = H.shape[0]
    idx = np.empty(n, dtype=np.int64)
    k = 0
    for i in range(n):
        if free[i]:
            idx[k] = i
            k += 1
    if k == 0:
        return
    M = np.empty((k, k + 1))
    for a in range(k):
        i = idx[a]
        rhs = g[i]
        for j in range(n):
            if not free[j]:
                rhs -= H[i, j] * x[j]
        for b in range(k):
            M[a, b] = H[i, idx[b]]
        M[a, k] = rhs
    for c in range(k):
        p = c
        for r in range(c + 1, k):
            if abs(M[r, c]) > abs(M[p, c]):
                p = r
        if p != c:
            for j in range(k + 1):
                M[c, j], M[p, j] = M[p, j], M[c, j]
        for r in range(c + 1, k):
            f = M[r, c] / M[c, c]
            for j in range(c, k + 1):
                M[r, j] -= f * M[c, j]
    for c in range(k - 1, -1, -1):
        acc = M[c, k]
        for j in range(c + 1, k):
            acc -= M[c, j] * M[j, k]
        M[c, k] = acc / M[c, c]
    for a in range(k):
        x[idx[a]] = M[a, k]


solve_spd = jit(_solve_spd)


def _box_qp(H: Array, g: Array, lo: Array, hi: Array, x: Array) -> None:
    """x = argmin 0.5 x' H x - g' x subject to lo <= x <= hi (H positive definite), by a primal
    active-set method from x = clip(0): the unique minimum, as BVLS finds it for
    min |A x - b|^2 with H = A'A, g = A'b."""
    n = H.shape[0]
    free = np.ones(n, dtype=np.bool_)
    for i in range(n):
        x[i] = min(max(0.0, lo[i]), hi[i])
    trial = np.empty(n)
    for _ in range(8 * n + 8):
        for i in range(n):
            trial[i] = x[i]
        solve_spd(H, g, free, trial)
        # step from x towards the free-set optimum, stopping at the first bound it meets
        t = 1.0
        block = -1
        for i in range(n):
            if free[i]:
                dx = trial[i] - x[i]
                if trial[i] < lo[i] and dx < 0.0:
                    ti = (lo[i] - x[i]) / dx
                    if ti < t:
                        t, block = ti, i
                elif trial[i] > hi[i] and dx > 0.0:
                    ti = (hi[i] - x[i]) / dx
                    if ti < t:
                        t, block = ti, i
        for i in range(n):
            if free[i]:
                x[i] += t * (trial[i] - x[i])
        if block >= 0:
            x[block] = lo[block] if trial[block] < lo[block] else hi[block]
            free[block] = False
            continue
        # optimal on the free set: release the fixed variable whose multiplier is most wrong
        worst, release = 0.0, -1
        for i in range(n):
            if not free[i]:
                grad = -g[i]
                for j in range(n):
                    grad += H[i, j] * x[j]
                # at the lower bound the cost must not fall inwards (grad >= 0), at the upper
                # not fall outwards... i.e. inwards is -x: grad <= 0
                viol = -grad if x[i] <= lo[i] else grad
                if viol > worst:
                    worst, release = viol, i
        if release < 0:
            return
        free[release] = True


box_qp = jit(_box_qp)
