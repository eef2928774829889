"""The control allocation of the flapping actuation (docs/aero_database.md, "The allocator"): the
body wrench demand to the five settings through a
:class:`~fwa_mj.plants.flapping.wrench_map.WrenchMap`.

:class:`Allocator` is what the flapping actuation asks each period (a protocol: another
allocator is another class with the same two attributes and one method);
:class:`WeightedLeastSquares` is the shipped one. Each period it reads the air data
(V, alpha, beta) of the body's air velocity, slices the map there (the wings at (V, alpha,
+-beta), the tail surfaces and the fuselage: the same interpolant, so the allocation's W(u)
is the map's), linearises W about the current settings (analytic derivatives of the
interpolant) and solves the bounded weighted least squares

    min_u  sum_i (s_i (W_i(u) - d_i))^2 + lambda sum_j ((u_j - u_prev_j) / range_j)^2
                                        + mu (n . (u - u_trim) / range)^2,   lower <= u <= upper

(a 5-variable box-constrained QP solved exactly by a primal active-set method,
re-linearised up to :data:`MAX_ITERATIONS` times with backtracking, all compiled;
:meth:`WeightedLeastSquares.allocate_reference` does the same with the map's numpy reference
and ``scipy.optimize.lsq_linear``), and reports the residual ``d - W(u)``. The weights s rank
the axes: lift (F_z) first, then the roll and pitch moments, then thrust (F_x), then yaw;
body-y force gets weight 0: the aircraft has no way to make it, so a demand for it is left as
residual, never silently met by something else. Moments are weighed per
:data:`MOMENT_ARM_M` (a moment of 0.1 N m counts as 1 N).

The last term is the regularisation along the near-null direction n: flap frequency and
symmetric amplitude move lift and thrust along nearly the same direction (at the 5 m/s trim
their weighted columns are about 10 degrees apart), so the fit alone barely decides where
along that valley the settings sit, and a small change of the airspeed input can slide them
hertz away within a period. n is the weighted Jacobian's least singular direction in the
(frequency, symmetric amplitude) plane at the last command; the term pulls the settings along
it toward the last command (u_trim = u_prev) and leaves every other direction to the demand.
Along the valley the settings then follow the demand as a first-order lag rather than a jump,
and a steady demand is met exactly (at u = u_prev the term and its gradient vanish: it biases
nothing). An anchor at a trim instead would bias every demand off that trim: at a level body
the level trim is 4 Hz and 52 degrees, the pitch-free least-power one 7.3 Hz and 26 degrees.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import lsq_linear

from fwa_mj._jit import jit
from fwa_mj.plants.flapping.interp import interpolate, pack, slice_leading
from fwa_mj.plants.flapping.qp import box_qp
from fwa_mj.plants.flapping.wrench_map import WrenchMap, air_data, rates_kernel

Array = NDArray[np.float64]

__all__ = ["Allocator", "Allocation", "WeightedLeastSquares", "PRIORITY_WEIGHTS",
           "MOMENT_ARM_M", "REGULARISATION", "NULL_WEIGHT", "MAX_ITERATIONS"]

#: priority weights per axis (F_x, F_y, F_z, M_x, M_y, M_z): lift, then roll/pitch, then
#: thrust, then yaw; body-y force cannot be made
PRIORITY_WEIGHTS = (3.0, 0.0, 10.0, 6.0, 6.0, 1.0)
#: moments are weighed as a force at this arm, m
MOMENT_ARM_M = 0.1
#: lambda of the change of settings (normalised by their ranges)
REGULARISATION = 1e-4
#: mu of the pull along the near-null direction toward the last command (normalised settings)
NULL_WEIGHT = 0.3
MAX_ITERATIONS = 4
_BACKTRACK = 5
#: the mirror signs of the wing slices' channels (wrench, power, torque share)
_M8 = (1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, 1.0)


@dataclass(frozen=True)
class Allocation:
    """One period's allocation: settings (5,) commanded (f Hz, A_L, A_R, elevator, rudder
    rad); achievable (6,) W at those settings (with the rate wrench when the body rate was
    given); residual (6,) demand - achievable (F N, M N m); the air data it used
    (airspeed_mps, alpha_rad, beta_rad); iterations; solve_s the wall time it took."""

    settings: Array
    achievable: Array
    residual: Array
    airspeed_mps: float
    iterations: int
    solve_s: float
    alpha_rad: float = 0.0
    beta_rad: float = 0.0


class Allocator(Protocol):
    """What the flapping actuation needs of an allocator: its map, the settings' bounds, and
    one allocation per period (demand (6,) F_B N, M_B N m; v_air_B (3,) the air's velocity
    relative to the body, m/s; u_prev (5,) the settings commanded last period; omega_B (3,)
    the body rate, rad/s, or None)."""

    map: WrenchMap
    lower: Array
    upper: Array

    def allocate(self, demand: Array, v_air_B: Array, u_prev: Array,
                 omega_B: Array | None = None) -> Allocation: ...


# ---- the compiled allocation (module doc)


def _slices(data: Array, li: Any, lf: Array, V: float, alpha: float, beta: float,
            sd: Array, sli: Any) -> None:
    """The map at (V, alpha, +-beta) into the slice buffer sd (its tables, :func:`_layout`:
    left wing, right wing mirrored, elevator, rudder, fuselage)."""
    x = np.empty(3)
    for t in range(5):
        x[0], x[1], x[2] = V, alpha, (-beta if t == 1 else beta)
        src = 0 if t < 2 else t - 1  # the map's tables: wing, elevator, rudder, fuselage
        off = sli[t, 0]
        n = sli[t, 2]
        for a in range(sli[t, 1]):
            n *= sli[t, 3 + a]
        slice_leading(data, li, lf, src, x, 3, sd[off:off + n])
        if t == 1:
            C = sli[t, 2]
            for r in range(n):
                sd[off + r] *= _M8[r % C]


def _wrench_on_slices(sd: Array, sli: Any, slf: Array, u: Array, want_grad: bool, W: Array,
                      J: Array) -> None:
    """W (6,) = the map at the sliced air data and settings u; with want_grad J (6, 5) =
    dW/du (analytic)."""
    x = np.empty(2)
    val = np.empty(8)
    grad = np.zeros((2, 8))
    want = np.ones(2, dtype=np.bool_) if want_grad else np.zeros(2, dtype=np.bool_)
    off = sli[4, 0]
    for c in range(6):
        W[c] = sd[off + c]
        for j in range(5):
            J[c, j] = 0.0
    for t in range(4):
        if t < 2:
            x[0], x[1] = u[0], u[1 + t]
        else:
            x[0] = u[1 + t]
        interpolate(sd, sli, slf, t, x, 6, want, val, grad)
        for c in range(6):
            W[c] += val[c]
            if want_grad:
                if t < 2:
                    J[c, 0] += grad[0, c]
                    J[c, 1 + t] += grad[1, c]
                else:
                    J[c, 1 + t] += grad[0, c]


def _cost(scale: Array, span: Array, lam: float, mu: float, nvec: Array, anchor: Array,
          d: Array, w: Array, u: Array, u_prev: Array) -> float:
    """:meth:`WeightedLeastSquares.objective` at settings u whose wrench W(V, u) is w (6,)."""
    cost = 0.0
    for c in range(6):
        r = scale[c] * (w[c] - d[c])
        cost += r * r
    proj = 0.0
    for j in range(5):
        q = (u[j] - u_prev[j]) / span[j]
        cost += lam * q * q
        proj += nvec[j] * (u[j] - anchor[j]) / span[j]
    return cost + mu * proj * proj


def _null_direction(J: Array, scale: Array, span: Array, nvec: Array) -> None:
    """nvec (5,) = the unit least singular direction of the weighted Jacobian's frequency and
    symmetric-amplitude columns, in normalised settings (module doc)."""
    cf = np.empty(6)
    ca = np.empty(6)
    for c in range(6):
        cf[c] = scale[c] * J[c, 0] * span[0]
        ca[c] = scale[c] * (J[c, 1] * span[1] + J[c, 2] * span[2]) / math.sqrt(2.0)
    gff, gfa, gaa = 0.0, 0.0, 0.0
    for c in range(6):
        gff += cf[c] * cf[c]
        gfa += cf[c] * ca[c]
        gaa += ca[c] * ca[c]
    # eigenvector of [[gff, gfa], [gfa, gaa]] for its smaller eigenvalue
    tr = 0.5 * (gff + gaa)
    det = gff * gaa - gfa * gfa
    lam_min = tr - math.sqrt(max(tr * tr - det, 0.0))
    if abs(gfa) > 1e-300:
        vf, va = gfa, lam_min - gff
    elif gff <= gaa:
        vf, va = 1.0, 0.0
    else:
        vf, va = 0.0, 1.0
    norm = math.sqrt(vf * vf + va * va)
    vf /= norm
    va /= norm
    nvec[0] = vf
    nvec[1] = va / math.sqrt(2.0)
    nvec[2] = va / math.sqrt(2.0)
    nvec[3] = 0.0
    nvec[4] = 0.0


def _normal(J: Array, scale: Array, span: Array, lam: float, mu: float, nvec: Array,
            proj: float, dm: Array, W: Array, u: Array, u_prev: Array, lower: Array,
            upper: Array, H: Array, g: Array, lo: Array, hi: Array) -> None:
    """H (5, 5), g (5,): the normal equations of [S J; D; sqrt(mu) n'/span] du =
    [S (dm - W); -D (u - u_prev); -proj] (module doc); lo, hi the step's bounds."""
    for i in range(5):
        gi = 0.0
        for c in range(6):
            gi += scale[c] * J[c, i] * scale[c] * (dm[c] - W[c])
        dii = lam / (span[i] * span[i])
        ni = nvec[i] / span[i]
        g[i] = gi - dii * (u[i] - u_prev[i]) - mu * ni * proj
        for j in range(5):
            hij = 0.0
            for c in range(6):
                hij += scale[c] * scale[c] * J[c, i] * J[c, j]
            H[i, j] = hij + (dii if i == j else 0.0) + mu * ni * nvec[j] / span[j]
        lo[i] = lower[i] - u[i]
        hi[i] = upper[i] - u[i]


def _allocate(data: Array, li: Any, lf: Array, sd: Array, sli: Any, slf: Array,
              scale: Array, lower: Array, upper: Array, span: Array, lam: float, mu: float,
              d: Array, V: float, alpha: float, beta: float, omega: Array,
              use_rates: bool, u_prev: Array, u: Array, W: Array, rate: Array) -> int:
    """The allocator's loop (:meth:`WeightedLeastSquares.allocate_reference`, compiled): u
    (5,) receives the settings, W (6,) the achievable wrench (the rate wrench included with
    use_rates), rate (6,) the rate wrench; returns the iterations taken. u_prev is clipped
    to the bounds first."""
    _slices_nb(data, li, lf, V, alpha, beta, sd, sli)
    for j in range(5):
        u_prev[j] = min(max(u_prev[j], lower[j]), upper[j])
        u[j] = u_prev[j]
    for c in range(6):
        rate[c] = 0.0
    if use_rates:
        D = np.empty((6, 3))
        rates_kernel(data, li, lf, V, u[0], 0.5 * (u[1] + u[2]), D)
        for c in range(6):
            rate[c] = D[c, 0] * omega[0] + D[c, 1] * omega[1] + D[c, 2] * omega[2]
    dm = np.empty(6)  # the demand on W(u): the rate wrench is the body's, not the settings'
    for c in range(6):
        dm[c] = d[c] - rate[c]
    J = np.empty((6, 5))
    Jn = np.empty((6, 5))
    W_new = np.empty(6)
    H = np.empty((5, 5))
    g = np.empty(5)
    lo = np.empty(5)
    hi = np.empty(5)
    du = np.empty(5)
    u_new = np.empty(5)
    nvec = np.empty(5)
    _wrench_on_slices_nb(sd, sli, slf, u, True, W, J)
    _null_direction_nb(J, scale, span, nvec)
    iterations = 0
    while iterations < MAX_ITERATIONS:
        iterations += 1
        if iterations > 1:
            _wrench_on_slices_nb(sd, sli, slf, u, True, W, J)
        proj = 0.0
        for j in range(5):
            proj += nvec[j] * (u[j] - u_prev[j]) / span[j]
        _normal_nb(J, scale, span, lam, mu, nvec, proj, dm, W, u, u_prev, lower, upper, H,
                   g, lo, hi)
        box_qp(H, g, lo, hi, du)
        cost = _cost_nb(scale, span, lam, mu, nvec, u_prev, dm, W, u, u_prev)
        improved = False
        for _ in range(_BACKTRACK):
            for j in range(5):
                u_new[j] = min(max(u[j] + du[j], lower[j]), upper[j])
            _wrench_on_slices_nb(sd, sli, slf, u_new, False, W_new, Jn)
            if _cost_nb(scale, span, lam, mu, nvec, u_prev, dm, W_new, u_new, u_prev) < cost:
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
    for c in range(6):
        W[c] += rate[c]
    return iterations


_slices_nb = jit(_slices)
_wrench_on_slices_nb = jit(_wrench_on_slices)
_cost_nb = jit(_cost)
_null_direction_nb = jit(_null_direction)
_normal_nb = jit(_normal)
_allocate_nb = jit(_allocate)


def _layout(wmap: WrenchMap) -> tuple[Array, Any, Array]:
    """The slice buffer of `wmap` and its layout (:mod:`.interp`): left wing and mirrored
    right wing (f, A, 8), elevator and rudder (delta, 6), fuselage (6)."""
    g = wmap.grids
    nf, nA, nd = g.frequencies.size, g.amplitudes.size, g.deflections.size
    buf, layout = pack([(np.zeros((nf, nA, 8)), [g.frequencies, g.amplitudes]),
                        (np.zeros((nf, nA, 8)), [g.frequencies, g.amplitudes]),
                        (np.zeros((nd, 6)), [g.deflections]),
                        (np.zeros((nd, 6)), [g.deflections]),
                        (np.zeros(6), [])])
    return buf, layout.ints, layout.floats


class WeightedLeastSquares:
    """Bounded weighted least-squares allocation through a :class:`WrenchMap` (module doc).

    lower, upper (5,): the settings' bounds; weights (6,): per-axis priorities (moments per
    MOMENT_ARM_M); regularisation: lambda of the change of settings; null_weight: mu of the
    pull toward the last command along the near-null direction (0: none).
    """

    def __init__(self, wmap: WrenchMap, lower: Array, upper: Array, *,
                 weights: tuple[float, ...] = PRIORITY_WEIGHTS,
                 regularisation: float = REGULARISATION, null_weight: float = NULL_WEIGHT):
        self.map = wmap
        self.lower = np.ascontiguousarray(lower, dtype=float)
        self.upper = np.ascontiguousarray(upper, dtype=float)
        w = np.asarray(weights, dtype=float)
        self.scale = w * np.array([1, 1, 1, 1 / MOMENT_ARM_M, 1 / MOMENT_ARM_M,
                                   1 / MOMENT_ARM_M])
        self.span = self.upper - self.lower
        self.lam = float(regularisation)
        self.mu = float(null_weight)
        self._slices = _layout(wmap)

    def objective(self, demand: Array, V: float, u: Array, u_prev: Array, *,
                  alpha: float = 0.0, beta: float = 0.0, nvec: Array | None = None) -> float:
        """The cost the allocator minimises (module doc) at settings u (the map's numpy
        reference); nvec (5,) the near-null direction (default: none counted), whose pull is
        toward u_prev."""
        r = self.scale * (self.map.wrench_reference(V, u, alpha, beta) - demand)
        g = (u - u_prev) / self.span
        cost = float(r @ r + self.lam * (g @ g))
        if nvec is not None:
            cost += self.mu * float(nvec @ ((u - u_prev) / self.span)) ** 2
        return cost

    def allocate(self, demand: Array, v_air_B: Array, u_prev: Array,
                 omega_B: Array | None = None) -> Allocation:
        """Settings for the (6,) body wrench demand at the (3,) body air velocity, starting
        from the (5,) settings commanded last period (one compiled call; the same steps as
        :meth:`allocate_reference`). omega_B (3,) rad/s: the body rate, whose wrench
        (:meth:`WrenchMap.rate_wrench` at u_prev's drive) the settings need not make: the
        demand on W(V, u) is the demand minus it, and it is part of what is achievable; None:
        not counted."""
        t0 = time.perf_counter()
        m = self.map
        V, alpha, beta = air_data(v_air_B)
        d = np.ascontiguousarray(demand, dtype=float)
        u = np.empty(5)
        W = np.empty(6)
        rate = np.empty(6)
        data, li, lf = m.packed()
        sd, sli, slf = self._slices
        omega = np.zeros(3) if omega_B is None else np.ascontiguousarray(omega_B, dtype=float)
        iterations = _allocate_nb(data, li, lf, sd, sli, slf, self.scale, self.lower,
                                  self.upper, self.span, self.lam, self.mu, d,
                                  V, alpha, beta, omega, omega_B is not None,
                                  np.array(u_prev, dtype=float), u, W, rate)
        return Allocation(u, W, d - W, V, int(iterations), time.perf_counter() - t0, alpha,
                          beta)

    def allocate_reference(self, demand: Array, v_air_B: Array, u_prev: Array,
                           omega_B: Array | None = None) -> Allocation:
        """:meth:`allocate` in numpy and scipy (the map's numpy reference, its analytic
        derivatives, ``lsq_linear`` trust-region reflective): the reference the compiled
        allocation is tested against."""
        t0 = time.perf_counter()
        m = self.map
        V, alpha, beta = air_data(v_air_B)
        d_all = np.asarray(demand, dtype=float)
        u_prev = np.clip(np.asarray(u_prev, dtype=float), self.lower, self.upper)
        rate = (np.zeros(6) if omega_B is None
                else m.derivatives_reference(V, u_prev, alpha, beta).d_omega
                @ np.asarray(omega_B, dtype=float))
        d = d_all - rate
        u = u_prev.copy()
        J0 = m.derivatives_reference(V, u, alpha, beta).d_u
        cf = self.scale * J0[:, 0] * self.span[0]
        ca = self.scale * (J0[:, 1] * self.span[1] + J0[:, 2] * self.span[2]) / math.sqrt(2)
        _, vecs = np.linalg.eigh(np.array([[cf @ cf, cf @ ca], [ca @ cf, ca @ ca]]))
        vf, va = vecs[:, 0] * np.sign(vecs[0, 0] if vecs[0, 0] != 0 else 1.0)
        nvec = np.array([vf, va / math.sqrt(2), va / math.sqrt(2), 0.0, 0.0])
        sq = math.sqrt(self.lam)
        D = np.diag(sq / self.span)
        iterations = 0
        while iterations < MAX_ITERATIONS:
            iterations += 1
            J = m.derivatives_reference(V, u, alpha, beta).d_u
            r = d - m.wrench_reference(V, u, alpha, beta)
            proj = float(nvec @ ((u - u_prev) / self.span))
            A = np.vstack([self.scale[:, None] * J, D,
                           math.sqrt(self.mu) * (nvec / self.span)[None, :]])
            b = np.concatenate([self.scale * r, -D @ (u - u_prev),
                                [-math.sqrt(self.mu) * proj]])
            # trf at a tight tolerance reaches the optimum (scipy's BVLS returned a
            # non-optimal point on some of these problems, docs/aero_database.md)
            sol = lsq_linear(A, b, bounds=(self.lower - u, self.upper - u), method="trf",
                             tol=1e-13)
            du = np.asarray(sol.x)
            cost = self.objective(d, V, u, u_prev, alpha=alpha, beta=beta, nvec=nvec)
            for _ in range(_BACKTRACK):
                u_new = np.clip(u + du, self.lower, self.upper)
                if self.objective(d, V, u_new, u_prev, alpha=alpha, beta=beta,
                                  nvec=nvec) < cost:
                    break
                du = 0.5 * du
            else:
                break
            u = u_new
            if np.all(np.abs(du) <= 1e-6 * self.span):
                break
        W = m.wrench_reference(V, u, alpha, beta) + rate
        return Allocation(u, W, d_all - W, V, iterations, time.perf_counter() - t0, alpha,
                          beta)
