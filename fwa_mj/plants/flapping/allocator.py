"""The control allocator of the flapping actuation (docs/design.md §12): the body wrench
demand to the five settings through a :class:`~fwa_mj.plants.flapping.wrench_map.WrenchMap`.

The allocator. Each control period: linearise W about the current settings (the effectiveness
matrix, central differences of the interpolant), solve the bounded weighted least-squares

    min_u  sum_i (s_i (W_i(u) - d_i))^2 + lambda sum_j ((u_j - u_prev_j) / range_j)^2,
           lower <= u <= upper

(the linearised problem is a 5-variable box-constrained QP solved exactly by a primal
active-set method, re-linearised up to :data:`MAX_ITERATIONS` times, all compiled;
:meth:`Allocator.allocate_reference` does the same with ``scipy.optimize.lsq_linear``), and
report the residual ``d - W(u)``. The weights s rank the axes as docs/design.md §12
does: lift (F_z) first, then the roll and pitch moments, then thrust (F_x), then yaw; body-y
force gets weight 0: the aircraft has no way to make it, so a demand for it is left as residual,
never silently met by something else. Moments are weighed per :data:`MOMENT_ARM_M` (a moment
of 0.1 N m counts as 1 N).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import lsq_linear

from fwa_mj._jit import jit
from fwa_mj.plants.flapping.wrench_map import (
    _FD_STEP,
    WrenchMap,
    _jacobian_map,
    _map_kernel,
    _wrench_map,
)

Array = NDArray[np.float64]

__all__ = ["Allocator", "Allocation", "PRIORITY_WEIGHTS", "MOMENT_ARM_M"]

#: priority weights per axis (F_x, F_y, F_z, M_x, M_y, M_z): lift, then roll/pitch, then
#: thrust, then yaw; body-y force cannot be made (docs/design.md §12)
PRIORITY_WEIGHTS = (3.0, 0.0, 10.0, 6.0, 6.0, 1.0)
#: moments are weighed as a force at this arm, m
MOMENT_ARM_M = 0.1
#: regularisation lambda of the change of settings (normalised by their ranges)
REGULARISATION = 1e-4
MAX_ITERATIONS = 3
_BACKTRACK = 5


# ---- the compiled allocation (docs/design.md §12): the same steps as Allocator.allocate_reference
# (scipy's BVLS), written out for numba so one period costs tens of microseconds, not a
# millisecond of Python and scipy overhead. Map tables are passed as a tuple-free argument list.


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
        _solve_spd(H, g, free, trial)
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


def _cost(scale: Array, span: Array, lam: float, d: Array, w: Array, u: Array,
          u_prev: Array) -> float:
    """:meth:`Allocator.objective` at settings u whose wrench W(V, u) is w (6,)."""
    cost = 0.0
    for c in range(6):
        r = scale[c] * (w[c] - d[c])
        cost += r * r
    for j in range(5):
        q = (u[j] - u_prev[j]) / span[j]
        cost += lam * q * q
    return cost


def _allocate_map(Vg: Array, fg: Array, Ag: Array, dg: Array, wing: Array, elev: Array,
                  rud: Array, fus: Array, scale: Array, lower: Array, upper: Array,
                  span: Array, lam: float, fd: Array, d: Array, V: float, u_prev: Array,
                  u: Array, W: Array) -> int:
    """The allocator's loop (:meth:`Allocator.allocate_reference`, compiled): u (5,) receives
    the settings, W (6,) the achievable wrench; returns the iterations taken. u_prev is
    clipped to the bounds first. W(V, u) is evaluated once per point: the accepted trial's
    wrench is the next iteration's (and the answer's), the same numbers a fresh evaluation
    gives (the map is a pure function of its arguments)."""
    J = np.empty((6, 5))
    t1 = np.empty(6)
    t2 = np.empty(6)
    W_new = np.empty(6)
    H = np.empty((5, 5))
    g = np.empty(5)
    lo = np.empty(5)
    hi = np.empty(5)
    du = np.empty(5)
    u_new = np.empty(5)
    for j in range(5):
        u_prev[j] = min(max(u_prev[j], lower[j]), upper[j])
        u[j] = u_prev[j]
    _wrench_map(Vg, fg, Ag, dg, wing, elev, rud, fus, V, u, W, t1)
    iterations = 0
    while iterations < MAX_ITERATIONS:
        iterations += 1
        _jacobian_map(Vg, fg, Ag, dg, wing, elev, rud, V, u, lower, upper, fd, J, t1, t2)
        # normal equations of [S J; D] du = [S r; -D (u - u_prev)], D = sqrt(lam) / span
        for i in range(5):
            gi = 0.0
            for c in range(6):
                gi += scale[c] * J[c, i] * scale[c] * (d[c] - W[c])
            dii = lam / (span[i] * span[i])
            g[i] = gi - dii * (u[i] - u_prev[i])
            for j in range(5):
                hij = 0.0
                for c in range(6):
                    hij += scale[c] * scale[c] * J[c, i] * J[c, j]
                H[i, j] = hij + (dii if i == j else 0.0)
            lo[i] = lower[i] - u[i]
            hi[i] = upper[i] - u[i]
        _box_qp(H, g, lo, hi, du)
        # backtrack: the map is piecewise smooth, a full step may overshoot a cell
        cost = _cost(scale, span, lam, d, W, u, u_prev)
        improved = False
        for _ in range(_BACKTRACK):
            for j in range(5):
                u_new[j] = min(max(u[j] + du[j], lower[j]), upper[j])
            _wrench_map(Vg, fg, Ag, dg, wing, elev, rud, fus, V, u_new, W_new, t1)
            if _cost(scale, span, lam, d, W_new, u_new, u_prev) < cost:
                improved = True
                break
            for j in range(5):
                du[j] *= 0.5
        if not improved:
            break
        small = True
        for j in range(5):
            u[j] = u_new[j]
            if abs(du[j]) > 1e-6 * span[j]:
                small = False
        for c in range(6):
            W[c] = W_new[c]
        if small:
            break
    return iterations


_solve_spd = jit(_solve_spd)
_box_qp = jit(_box_qp)
_cost = jit(_cost)
_allocate_map = jit(_allocate_map)


@dataclass(frozen=True)
class Allocation:
    """One period's allocation: settings (5,) commanded (f Hz, A_L, A_R, elevator, rudder
    rad); achievable (6,) W at those settings; residual (6,) demand - achievable (F N, M N m);
    airspeed_mps the map's airspeed; iterations; solve_s the wall time it took."""

    settings: Array
    achievable: Array
    residual: Array
    airspeed_mps: float
    iterations: int
    solve_s: float


class Allocator:
    """Bounded weighted least-squares allocation through a :class:`WrenchMap` (module doc).

    lower, upper (5,): the settings' bounds; weights (6,): per-axis priorities (moments per
    MOMENT_ARM_M); regularisation: lambda of the change of settings.
    """

    def __init__(self, wmap: WrenchMap, lower: Array, upper: Array, *,
                 weights: tuple[float, ...] = PRIORITY_WEIGHTS,
                 regularisation: float = REGULARISATION):
        self.map = wmap
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        w = np.asarray(weights, dtype=float)
        self.scale = w * np.array([1, 1, 1, 1 / MOMENT_ARM_M, 1 / MOMENT_ARM_M,
                                   1 / MOMENT_ARM_M])
        self.span = self.upper - self.lower
        self.lam = float(regularisation)

    def objective(self, demand: Array, V: float, u: Array, u_prev: Array) -> float:
        """The cost the allocator minimises (module doc) at settings u."""
        r = self.scale * (self.map.wrench(V, u) - demand)
        g = (u - u_prev) / self.span
        return float(r @ r + self.lam * (g @ g))

    def allocate(self, demand: Array, v_air_B: Array, u_prev: Array,
                 omega_B: Array | None = None) -> Allocation:
        """Settings for the (6,) body wrench demand at the (3,) body air velocity, starting
        from the (5,) settings commanded last period (compiled; the same steps as
        :meth:`allocate_reference`, with a box-constrained QP solved exactly by an active-set
        method in place of scipy's BVLS). omega_B (3,) rad/s: the body rate, whose wrench
        (:meth:`WrenchMap.rate_wrench`) the settings need not make: the demand on W(V, u) is
        the demand minus it, and it is part of what is achievable; None: not counted."""
        t0 = time.perf_counter()
        m = self.map
        V = m.airspeed(v_air_B)
        d = np.ascontiguousarray(demand, dtype=float)
        rate = None if omega_B is None else m.rate_wrench(V, omega_B)
        d_map = d if rate is None else d - rate
        u = np.empty(5)
        W = np.empty(6)
        args = (m.airspeeds, m.frequencies, m.amplitudes, m.deflections, m.wing_left,
                m.elevator, m.rudder, m.fuselage, self.scale, self.lower, self.upper,
                self.span, self.lam, _FD_STEP, d_map, float(V), np.array(u_prev, dtype=float),
                u, W)
        iterations = _map_kernel("mujoco_allocate_map", _allocate_map, args)(*args)
        if rate is not None:
            W += rate
        return Allocation(u, W, d - W, V, int(iterations), time.perf_counter() - t0)

    def allocate_reference(self, demand: Array, v_air_B: Array, u_prev: Array,
                           omega_B: Array | None = None) -> Allocation:
        """:meth:`allocate` in numpy and scipy (``lsq_linear``, trust-region reflective): the
        reference the compiled allocation is tested against (about 40 times slower)."""
        t0 = time.perf_counter()
        V = self.map.airspeed(v_air_B)
        d_all = np.asarray(demand, dtype=float)
        rate = np.zeros(6) if omega_B is None else self.map.rate_wrench(V, omega_B)
        d = d_all - rate
        u_prev = np.clip(np.asarray(u_prev, dtype=float), self.lower, self.upper)
        u = u_prev.copy()
        sq = math.sqrt(self.lam)
        D = np.diag(sq / self.span)
        iterations = 0
        while iterations < MAX_ITERATIONS:
            iterations += 1
            J = self.map.jacobian(V, u, self.lower, self.upper)
            r = d - self.map.wrench(V, u)
            A = np.vstack([self.scale[:, None] * J, D])
            b = np.concatenate([self.scale * r, -D @ (u - u_prev)])
            # trf, not bvls: scipy's BVLS returned a non-optimal point on some of these
            # problems (docs/design.md §12); trf at a tight tolerance reaches the optimum
            sol = lsq_linear(A, b, bounds=(self.lower - u, self.upper - u), method="trf",
                             tol=1e-13)
            du = np.asarray(sol.x)
            # backtrack: the map is piecewise linear, a full step may overshoot a cell
            cost = self.objective(d, V, u, u_prev)
            for _ in range(_BACKTRACK):
                u_new = np.clip(u + du, self.lower, self.upper)
                if self.objective(d, V, u_new, u_prev) < cost:
                    break
                du = 0.5 * du
            else:
                break
            u = u_new
            if np.all(np.abs(du) <= 1e-6 * self.span):
                break
        W = self.map.wrench(V, u) + rate
        return Allocation(u, W, d_all - W, V, iterations, time.perf_counter() - t0)
