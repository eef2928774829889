"""Control allocation for physically actuated flight (docs/design.md §12).

A controller asks for a body wrench (F_B, M_B). An ornithopter has no motors that give it: it
has a flap drive (frequency f, amplitude per side A_L, A_R) and an elevator and a rudder. This
module maps the demand to those five settings through the *cycle-averaged wrench map*
``W(v_air_B, u)``: the mean aerodynamic force and moment over one wingbeat with the body held in
a steady airflow, from the plant's own aerodynamic kernel (a virtual wind tunnel:
:meth:`fwa_mj.plants.mujoco.plant.MujocoPlant.hold_run` on a plant without an allocator).

The map. With the body held, every aerodynamic element sees only its own motion and the air,
so the map is a sum of parts, each tabulated on its own grid (body frame, moments about the
centre of mass, N and N m):

    W(V, u) = w_L(V, f, A_L) + mirror(w_L(V, f, A_R)) + w_e(V, elevator) + w_r(V, rudder) + w_b(V)

w_L is the left wing's wrench, the right wing its mirror image (y -> -y: F_y, M_x, M_z change
sign; the model is mirror-symmetric and the map's airflow is along body x), w_e / w_r the
elevator's and rudder's, w_b the fuselage's. V is the forward airspeed, ``-v_air_B[0]``, clipped
to the grid: the map knows no sideslip and no vertical airflow (a limitation: in a climb or a
sideslip the real wrench differs from the map, and the difference is the controller's
disturbance). Between grid points the wing table is interpolated by Catmull-Rom cubics in
frequency and amplitude (the wrench grows about as (A f)^2, which a multilinear interpolant
misses by several per cent of the weight on the default grid) and linearly in airspeed; the
tail tables linearly.

Body rates. The map also carries D(V) = dW/d omega_B (:meth:`WrenchMap.rate_derivatives`),
the whole aircraft's beat-mean wrench per body rate, measured in the wind tunnel as a rotary
balance (the body held level, its free joint turning at +-RATE_STEP_RADPS about each axis) at
the nominal drive settings. With ``allocation.body_rates`` the allocator meets
``demand - D(V) omega_B`` with the settings and counts D omega_B as achievable; off by default,
because cancelling the airframe's own rate damping destabilises the shipped flights
(docs/design.md §12, "Body-rate derivatives").

Built at load and cached on disk (``.npz``) under a key that hashes everything it depends on:
the model file's bytes, the aircraft, the aerodynamic settings, the wing schedule, the drive and
tail settings, the timestep and integrator and the grid. ``allocation.coefficients`` builds the
map with another wing coefficient set than the plant flies (allocation model mismatch).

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

import dataclasses
import hashlib
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import lsq_linear

from fwa_mj._jit import jit

if TYPE_CHECKING:
    from fwa_mj.config import Scenario

Array = NDArray[np.float64]

__all__ = ["WrenchMap", "Allocator", "Allocation", "build_wrench_map", "load_or_build",
           "allocator_for", "map_key", "PRIORITY_WEIGHTS", "MOMENT_ARM_M", "MIRROR",
           "cache_dir"]

#: format of the cached file; bump when the tables change meaning (3: servo power of the
#: semi-implicit integrators booked as they apply it; 4: body-rate derivatives; 5: RK4's
#: servo damping booked along the step's path, not at the mean rate)
MAP_VERSION = 5
#: the body rate of the rotary balance the rate derivatives are measured with (+- about
#: each body axis), rad/s: about the rates of the shipped turn (yaw 0.5 rad/s)
RATE_STEP_RADPS = 0.5
#: priority weights per axis (F_x, F_y, F_z, M_x, M_y, M_z): lift, then roll/pitch, then
#: thrust, then yaw; body-y force cannot be made (docs/design.md §12)
PRIORITY_WEIGHTS = (3.0, 0.0, 10.0, 6.0, 6.0, 1.0)
#: moments are weighed as a force at this arm, m
MOMENT_ARM_M = 0.1
#: regularisation lambda of the change of settings (normalised by their ranges)
REGULARISATION = 1e-4
MAX_ITERATIONS = 3
_BACKTRACK = 5
#: the mirror image y -> -y of a body wrench (F_y, M_x, M_z change sign)
MIRROR = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
_MIRROR_T = (1.0, -1.0, 1.0, -1.0, 1.0, -1.0)  # the same, as a constant the compiled code reads
#: central-difference steps of the effectiveness matrix, per setting (Hz, rad x 4)
_FD_STEP = np.array([0.02, math.radians(0.25), math.radians(0.25), math.radians(0.25),
                     math.radians(0.25)])


def cache_dir(configured: str | None = None) -> Path:
    """Where maps are cached: the configured folder, else $FWA_MJ_CACHE, else
    ~/.cache/fwa-mj, each with a ``wrench_maps`` subfolder."""
    if configured:
        return Path(configured)
    base = os.environ.get("FWA_MJ_CACHE")
    root = Path(base) if base else Path.home() / ".cache" / "fwa-mj"
    return root / "wrench_maps"


def _bracket(grid: Array, x: float) -> tuple[int, float]:
    """(i, w): x clipped to the grid lies between grid[i] and grid[i + 1] at weight w."""
    x = min(max(x, float(grid[0])), float(grid[-1]))
    i = int(np.searchsorted(grid, x, side="right")) - 1
    i = min(max(i, 0), grid.shape[0] - 2)
    return i, (x - float(grid[i])) / (float(grid[i + 1]) - float(grid[i]))


def _cubic(grid: Array, x: float) -> tuple[NDArray[np.int64], Array]:
    """(idx (4,), w (4,)): Catmull-Rom weights of x (clipped to the uniform grid) on the four
    nearest nodes; at an end the missing node is the linear extrapolation 2 p0 - p1, folded
    into the weights, so a linear function is reproduced everywhere and a smooth one to
    O(h^3) inside the grid."""
    n = grid.shape[0]
    i, t = _bracket(grid, x)
    w = np.array([(-t + 2 * t * t - t ** 3) / 2, (2 - 5 * t * t + 3 * t ** 3) / 2,
                  (t + 4 * t * t - 3 * t ** 3) / 2, (-t * t + t ** 3) / 2])
    idx = np.array([i - 1, i, i + 1, i + 2])
    if idx[0] < 0:  # ghost p_-1 = 2 p_0 - p_1
        w[1] += 2 * w[0]
        w[2] -= w[0]
        w[0] = 0.0
        idx[0] = 0
    if idx[3] > n - 1:  # ghost p_n = 2 p_(n-1) - p_(n-2)
        w[2] += 2 * w[3]
        w[1] -= w[3]
        w[3] = 0.0
        idx[3] = n - 1
    return idx, w


def _cell(grid: Array, x: float) -> tuple[int, float]:
    """:func:`_bracket` written out for numba: (i, w), x clipped to the grid lies between
    grid[i] and grid[i + 1] at weight w."""
    n = grid.shape[0]
    x = min(max(x, grid[0]), grid[n - 1])
    i = 0
    while i < n - 2 and x >= grid[i + 1]:
        i += 1
    return i, (x - grid[i]) / (grid[i + 1] - grid[i])


_cell_nb = jit(_cell)


def _catmull_rom(grid: Array, x: float) -> tuple[tuple[int, int, int, int],
                                                  tuple[float, float, float, float]]:
    """:func:`_cubic` written out for numba, as scalars (no array per call: the allocator
    interpolates the wing table some 30 times a period): the four node indices and weights."""
    n = grid.shape[0]
    i, t = _cell_nb(grid, x)
    w0 = (-t + 2 * t * t - t ** 3) / 2
    w1 = (2 - 5 * t * t + 3 * t ** 3) / 2
    w2 = (t + 4 * t * t - 3 * t ** 3) / 2
    w3 = (-t * t + t ** 3) / 2
    i0, i3 = i - 1, i + 2
    if i0 < 0:  # ghost p_-1 = 2 p_0 - p_1
        w1 += 2 * w0
        w2 -= w0
        w0 = 0.0
        i0 = 0
    if i3 > n - 1:  # ghost p_n = 2 p_(n-1) - p_(n-2)
        w2 += 2 * w3
        w1 -= w3
        w3 = 0.0
        i3 = n - 1
    return (i0, i, i + 1, i3), (w0, w1, w2, w3)


_catmull_rom_nb = jit(_catmull_rom)


def _interp_wing(Vg: Array, fg: Array, Ag: Array, table: Array, V: float, f: float, A: float,
                 out: Array) -> None:
    """out (6,) = the wing table at (V, f, A): linear in V, Catmull-Rom in f and A (as
    :func:`_bracket` and :func:`_cubic`, written out for numba: this runs ~30 times a
    period)."""
    iv, wv = _cell_nb(Vg, V)
    idx_f, w_f = _catmull_rom_nb(fg, f)
    idx_a, w_a = _catmull_rom_nb(Ag, A)
    for c in range(6):
        out[c] = 0.0
    for a in range(4):
        for b in range(4):
            wab = w_f[a] * w_a[b]
            if wab == 0.0:
                continue
            jf, ka = idx_f[a], idx_a[b]
            for c in range(6):
                out[c] += wab * ((1 - wv) * table[iv, jf, ka, c] + wv * table[iv + 1, jf, ka, c])


_interp_wing_nb = jit(_interp_wing)


# ---- the compiled allocation (docs/design.md §12): the same steps as Allocator.allocate_reference
# (scipy's BVLS), written out for numba so one period costs tens of microseconds, not a
# millisecond of Python and scipy overhead. Map tables are passed as a tuple-free argument list.


def _surface_nb(Vg: Array, dg: Array, table: Array, V: float, delta: float, out: Array,
                sign: float) -> None:
    """out (6,) += sign * the surface table at (V, delta), bilinear (as WrenchMap._surface)."""
    iv, wv = _cell_nb(Vg, V)
    jd, wd = _cell_nb(dg, delta)
    for c in range(6):
        t0 = table[iv, jd, c] * (1 - wv) + table[iv + 1, jd, c] * wv
        t1 = table[iv, jd + 1, c] * (1 - wv) + table[iv + 1, jd + 1, c] * wv
        out[c] += sign * (t0 * (1 - wd) + t1 * wd)


def _wrench_map(Vg: Array, fg: Array, Ag: Array, dg: Array, wing: Array, elev: Array,
                rud: Array, fus: Array, V: float, u: Array, out: Array, tmp: Array) -> None:
    """out (6,) = W(V, u), the sum of parts of :meth:`WrenchMap.parts` (tmp (6,) scratch)."""
    iv, wv = _cell_nb(Vg, V)
    _interp_wing_nb(Vg, fg, Ag, wing, V, u[0], u[1], out)
    _interp_wing_nb(Vg, fg, Ag, wing, V, u[0], u[2], tmp)
    for c in range(6):
        out[c] += _MIRROR_T[c] * tmp[c] + fus[iv, c] * (1 - wv) + fus[iv + 1, c] * wv
    _surface_nb(Vg, dg, elev, V, u[3], out, 1.0)
    _surface_nb(Vg, dg, rud, V, u[4], out, 1.0)


def _wrench_sum(Vg: Array, fg: Array, Ag: Array, dg: Array, wing: Array, elev: Array,
                rud: Array, fus: Array, V: float, u: Array, out: Array, tmp: Array) -> None:
    """out (6,) = W(V, u) summed part by part in the order of :meth:`WrenchMap.parts`
    (wing_left, wing_right, elevator, rudder, fuselage), so that it equals the numpy sum of
    the parts bit for bit (:func:`_wrench_map` associates the sum differently and is the
    allocator's own: changing it would move every flapping flight's last digits); tmp (6,)
    scratch. What the plant reports as delivered each period (:meth:`WrenchMap.wrench`)."""
    _interp_wing_nb(Vg, fg, Ag, wing, V, u[0], u[1], out)
    _interp_wing_nb(Vg, fg, Ag, wing, V, u[0], u[2], tmp)
    for c in range(6):
        out[c] = (0.0 + out[c]) + _MIRROR_T[c] * tmp[c]
    for table, delta in ((elev, u[3]), (rud, u[4])):
        for c in range(6):
            tmp[c] = 0.0
        _surface_nb(Vg, dg, table, V, delta, tmp, 1.0)
        for c in range(6):
            out[c] += tmp[c]
    iv, wv = _cell_nb(Vg, V)
    for c in range(6):
        out[c] += fus[iv, c] * (1 - wv) + fus[iv + 1, c] * wv


def _jacobian_map(Vg: Array, fg: Array, Ag: Array, dg: Array, wing: Array, elev: Array,
                  rud: Array, V: float, u: Array, lower: Array, upper: Array, fd: Array,
                  J: Array, t1: Array, t2: Array) -> None:
    """J (6, 5) = dW/du as :meth:`WrenchMap.jacobian` (central differences, one-sided at a
    bound, part by part); t1, t2 (6,) scratch."""
    for i in range(6):
        for j in range(5):
            J[i, j] = 0.0
    lo = np.empty(5)
    hi = np.empty(5)
    for j in range(5):
        lo[j] = max(u[j] - fd[j], lower[j])
        hi[j] = min(u[j] + fd[j], upper[j])
    h0 = hi[0] - lo[0]
    if h0 > 0:
        for a_j in (1, 2):
            _interp_wing_nb(Vg, fg, Ag, wing, V, hi[0], u[a_j], t1)
            _interp_wing_nb(Vg, fg, Ag, wing, V, lo[0], u[a_j], t2)
            for c in range(6):
                m = 1.0 if a_j == 1 else _MIRROR_T[c]
                J[c, 0] += m * (t1[c] - t2[c]) / h0
    for a_j in (1, 2):
        h = hi[a_j] - lo[a_j]
        if h > 0:
            _interp_wing_nb(Vg, fg, Ag, wing, V, u[0], hi[a_j], t1)
            _interp_wing_nb(Vg, fg, Ag, wing, V, u[0], lo[a_j], t2)
            for c in range(6):
                m = 1.0 if a_j == 1 else _MIRROR_T[c]
                J[c, a_j] = m * (t1[c] - t2[c]) / h
    for j in (3, 4):
        h = hi[j] - lo[j]
        if h > 0:
            for c in range(6):
                t1[c] = 0.0
            _surface_nb(Vg, dg, elev if j == 3 else rud, V, hi[j], t1, 1.0)
            _surface_nb(Vg, dg, elev if j == 3 else rud, V, lo[j], t1, -1.0)
            for c in range(6):
                J[c, j] = t1[c] / h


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


_surface_nb = jit(_surface_nb)
_wrench_map = jit(_wrench_map)
_wrench_sum = jit(_wrench_sum)
_jacobian_map = jit(_jacobian_map)
_solve_spd = jit(_solve_spd)
_box_qp = jit(_box_qp)
_cost = jit(_cost)
_allocate_map = jit(_allocate_map)

def _map_kernel(name: str, fallback: Any, args: tuple[Any, ...]) -> Any:
    """The ahead-of-time build of a per-period map kernel (fwa_mj/_aot.py: a flapping flight
    then never starts numba's compiler), or numba's kernel: chosen once a process from the
    first call's arguments, whose types are the same at every call (the map's tables are
    C-ordered float64, :class:`WrenchMap`; the rest made by the caller)."""
    from fwa_mj import _aot

    return _aot.chosen(name, fallback, args)


@dataclass(frozen=True)
class WrenchMap:
    """The cycle-averaged wrench map (module doc). Grids: airspeeds (nV,) m/s, frequencies
    (nf,) Hz, amplitudes (nA,) rad, deflections (nd,) rad. Tables (body frame, about the com,
    N and N m): wing_left (nV, nf, nA, 6), elevator (nV, nd, 6), rudder (nV, nd, 6), fuselage
    (nV, 6); power (nV, nf, nA) W: mean mechanical power of one wing's servos (flap and
    pitch) over the measured beat. key: the cache key it was built under; build_s: how long the
    build took."""

    airspeeds: Array
    frequencies: Array
    amplitudes: Array
    deflections: Array
    wing_left: Array
    elevator: Array
    rudder: Array
    fuselage: Array
    power: Array
    key: str = ""
    build_s: float = 0.0
    rates: Array | None = None

    def __post_init__(self) -> None:
        # C-ordered float64 tables (the same numbers): what the compiled allocation's
        # ahead-of-time build is declared for (fwa_mj/_aot.py, _map_kernel)
        for name in ("airspeeds", "frequencies", "amplitudes", "deflections", "wing_left",
                     "elevator", "rudder", "fuselage"):
            object.__setattr__(self, name,
                               np.ascontiguousarray(getattr(self, name), dtype=np.float64))

    def airspeed(self, v_air_B: Array) -> float:
        """The map's airspeed of a body-frame air velocity: its forward component -v_x."""
        return max(0.0, -float(v_air_B[0]))

    def wing(self, V: float, f: float, A: float) -> Array:
        """(6,) the left wing's mean wrench at airspeed V, frequency f, amplitude A."""
        out = np.empty(6)
        _interp_wing_nb(self.airspeeds, self.frequencies, self.amplitudes, self.wing_left,
                        float(V), float(f), float(A), out)
        return out

    def rate_derivatives(self, V: float) -> Array:
        """(6, 3) dW/d omega_B at airspeed V (linear in V, as the fuselage table): the mean
        wrench per body rate p, q, r of the whole aircraft at the nominal drive settings
        (zeros for a map without them)."""
        if self.rates is None:
            return np.zeros((6, 3))
        iv, wv = _bracket(self.airspeeds, V)
        return np.asarray(self.rates[iv] * (1 - wv) + self.rates[iv + 1] * wv)

    def rate_wrench(self, V: float, omega_B: Array) -> Array:
        """(6,) the mean aerodynamic wrench of body rotation at the (3,) body rate omega_B,
        rad/s (:meth:`rate_derivatives` times omega_B): what W(V, u) leaves out when the body
        turns."""
        return np.asarray(self.rate_derivatives(V) @ np.asarray(omega_B, dtype=float))

    def wing_power(self, V: float, f: float, A: float) -> float:
        """Mean servo power of one wing at (V, f, A), W (interpolated as :meth:`wing`)."""
        iv, wv = _bracket(self.airspeeds, V)
        jf, wf = _cubic(self.frequencies, f)
        ka, wa = _cubic(self.amplitudes, A)
        P = self.power[iv] * (1 - wv) + self.power[iv + 1] * wv
        return float(wf @ P[np.ix_(jf, ka)] @ wa)

    def power_W(self, V: float, u: Array) -> float:
        """Mean mechanical power of both wings' servos at settings u, W."""
        return self.wing_power(V, u[0], u[1]) + self.wing_power(V, u[0], u[2])

    def wing_reference(self, V: float, f: float, A: float) -> Array:
        """:meth:`wing` in plain numpy (the compiled interpolation's reference)."""
        iv, wv = _bracket(self.airspeeds, V)
        jf, wf = _cubic(self.frequencies, f)
        ka, wa = _cubic(self.amplitudes, A)
        T = self.wing_left[iv] * (1 - wv) + self.wing_left[iv + 1] * wv   # (nf, nA, 6)
        T = np.tensordot(wf, T[jf], axes=(0, 0))                          # (nA, 6)
        return np.asarray(wa @ T[ka])

    def _surface(self, table: Array, V: float, delta: float) -> Array:
        iv, wv = _bracket(self.airspeeds, V)
        jd, wd = _bracket(self.deflections, delta)
        T = table[iv:iv + 2, jd:jd + 2]
        T = T[0] * (1 - wv) + T[1] * wv
        return np.asarray(T[0] * (1 - wd) + T[1] * wd)

    def parts(self, V: float, u: Array) -> dict[str, Array]:
        """Each part's (6,) wrench at airspeed V and settings u (f, A_L, A_R, elevator,
        rudder)."""
        iv, wv = _bracket(self.airspeeds, V)
        fus = self.fuselage[iv] * (1 - wv) + self.fuselage[iv + 1] * wv
        return {"wing_left": self.wing(V, u[0], u[1]),
                "wing_right": MIRROR * self.wing(V, u[0], u[2]),
                "elevator": self._surface(self.elevator, V, u[3]),
                "rudder": self._surface(self.rudder, V, u[4]), "fuselage": np.asarray(fus)}

    def wrench(self, V: float, u: Array) -> Array:
        """(6,) W(V, u): the whole aircraft's mean wrench (F_B N, M_B N m); compiled, equal
        bit for bit to :meth:`wrench_reference` (the sum of :meth:`parts`)."""
        out = np.empty(6)
        args = (self.airspeeds, self.frequencies, self.amplitudes, self.deflections,
                self.wing_left, self.elevator, self.rudder, self.fuselage, float(V),
                np.ascontiguousarray(u, dtype=float), out, np.empty(6))
        _map_kernel("mujoco_wrench_sum", _wrench_sum, args)(*args)
        return out

    def wrench_reference(self, V: float, u: Array) -> Array:
        """:meth:`wrench` as the numpy sum of :meth:`parts` (its reference)."""
        return np.asarray(sum(self.parts(V, u).values()))

    def jacobian(self, V: float, u: Array, lower: Array, upper: Array) -> Array:
        """(6, 5) dW/du by central differences of the interpolant (one-sided at a bound), part
        by part: each setting moves only the parts it drives (module doc)."""
        J = np.zeros((6, 5))
        lo = np.maximum(u - _FD_STEP, lower)
        hi = np.minimum(u + _FD_STEP, upper)
        h = hi - lo
        f, a_l, a_r = u[0], u[1], u[2]
        if h[0] > 0:
            J[:, 0] = (self.wing(V, hi[0], a_l) - self.wing(V, lo[0], a_l)
                       + MIRROR * (self.wing(V, hi[0], a_r) - self.wing(V, lo[0], a_r))) / h[0]
        if h[1] > 0:
            J[:, 1] = (self.wing(V, f, hi[1]) - self.wing(V, f, lo[1])) / h[1]
        if h[2] > 0:
            J[:, 2] = MIRROR * (self.wing(V, f, hi[2]) - self.wing(V, f, lo[2])) / h[2]
        for j, table in ((3, self.elevator), (4, self.rudder)):
            if h[j] > 0:
                J[:, j] = (self._surface(table, V, hi[j]) - self._surface(table, V, lo[j])) / h[j]
        return J

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")  # one per writer
        np.savez(tmp, airspeeds=self.airspeeds, frequencies=self.frequencies,
                 amplitudes=self.amplitudes, deflections=self.deflections,
                 wing_left=self.wing_left, elevator=self.elevator, rudder=self.rudder,
                 fuselage=self.fuselage, power=self.power, key=np.array(self.key),
                 rates=self.rates if self.rates is not None else np.zeros((0, 6, 3)),
                 build_s=np.array(self.build_s), version=np.array(MAP_VERSION))
        os.replace(tmp, path)  # atomic: parallel sweep workers never read half a file

    @staticmethod
    def load(path: Path) -> WrenchMap | None:
        """The map in `path`, or None when it is missing, unreadable or of another version."""
        try:
            with np.load(path) as z:
                if int(z["version"]) != MAP_VERSION:
                    return None
                return WrenchMap(z["airspeeds"], z["frequencies"], z["amplitudes"],
                                 z["deflections"], z["wing_left"], z["elevator"], z["rudder"],
                                 z["fuselage"], z["power"], str(z["key"]),
                                 float(z["build_s"]), z["rates"] if z["rates"].size else None)
        except (OSError, KeyError, ValueError):
            return None


# ------------------------------------------------------------------------------ the wind tunnel


def _tunnel_scenario(sc: Scenario) -> Scenario:
    """The scenario the map is built on: the MuJoCo plant in flapping mode, no disturbance,
    no wind, held at the origin level; the map's coefficient set when one is given."""
    from fwa_mj.config import DisturbanceConfig, InitialConfig

    mj = sc.plant.mujoco
    coef = mj.allocation.coefficients or mj.aero.coefficients
    mj = dataclasses.replace(mj, actuation="flapping",
                             aero=dataclasses.replace(mj.aero, coefficients=coef),
                             wind=dataclasses.replace(mj.wind, terms=()))
    plant = sc.plant.with_settings("mujoco", mujoco=mj)
    plant = dataclasses.replace(plant, kind="mujoco")
    return dataclasses.replace(sc, plant=plant, disturbance=DisturbanceConfig(),
                               initial=InitialConfig())


def _grids(sc: Scenario) -> tuple[Array, Array, Array, Array]:
    mj = sc.plant.mujoco
    a, d, t = mj.allocation, mj.flapping_drive, mj.tail
    V = np.linspace(0.0, a.max_airspeed_mps, a.airspeed_points)
    f_lo, f_hi = d.frequency_range_hz
    a_lo, a_hi = d.amplitude_range_deg
    f = np.linspace(float(f_lo), float(f_hi), a.frequency_points)
    A = np.radians(np.linspace(float(a_lo), float(a_hi), a.amplitude_points))
    r = math.radians(t.range_deg)
    return V, f, A, np.linspace(-r, r, a.deflection_points)


def map_key(sc: Scenario) -> str:
    """sha256 of everything the map of `sc` depends on (module doc)."""
    from fwa_mj.config import resolved_aircraft
    from fwa_mj.plants.mujoco.config import physics_step, stage_coupled
    from fwa_mj.plants.mujoco.model.files import model_file

    t = _tunnel_scenario(sc)
    mj = t.plant.mujoco
    parts: dict[str, Any] = {
        "version": MAP_VERSION,
        "model_sha256": hashlib.sha256(model_file(mj.model).read_bytes()).hexdigest(),
        "aircraft": dataclasses.asdict(resolved_aircraft(t)),
        "aero": dataclasses.asdict(mj.aero), "flapping": dataclasses.asdict(mj.flapping),
        "drive": dataclasses.asdict(mj.flapping_drive), "tail": dataclasses.asdict(mj.tail),
        "grid": {k: v for k, v in dataclasses.asdict(mj.allocation).items()
                 if k not in ("cache_dir", "body_rates")},  # how the map is used, not built
        "timestep_s": physics_step(mj), "integrator": mj.integrator,
        "coupling": "stage" if stage_coupled(mj) else "step",
        "control_period_s": t.control_period_s,
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()


def _wing_masks(names: tuple[str, ...]) -> dict[str, NDArray[np.bool_]]:
    arr = np.array(names)
    return {"wing_left": np.char.startswith(arr, "wing_left"),
            "wing_right": np.char.startswith(arr, "wing_right"),
            "elevator": arr == "tail_horizontal", "rudder": arr == "tail_vertical",
            "fuselage": arr == "fuselage"}


def element_wrench(rec: Array, mask: NDArray[np.bool_]) -> Array:
    """(n, 6) force and moment about the origin (the held com) of the masked elements of a
    :meth:`hold_run` element record rec (n, ne, 6: force, point)."""
    F = rec[:, mask, 0:3]
    r = rec[:, mask, 3:6]
    return np.concatenate([F.sum(axis=1), np.cross(r, F).sum(axis=1)], axis=1)


def _unstable_tunnel(sc: Scenario, tables: list[str]) -> Exception:
    """The bad-input error of a wind tunnel that went unstable (a physics step too coarse)."""
    from fwa_mj.plants.mujoco.config import physics_step
    from fwa_mj.schema import ConfigError, Issue

    mj = sc.plant.mujoco
    return ConfigError(sc.name, [Issue("plant.mujoco.timestep_s", (
        f"the wrench map's virtual wind tunnel went unstable at a {physics_step(mj) * 1e3:g} ms "
        f"{mj.integrator} step (non-finite {', '.join(tables)}); fly a smaller physics step "
        f"(docs/timestep_study.md)"))])


def build_wrench_map(sc: Scenario) -> WrenchMap:
    """Build the map of `sc` in the virtual wind tunnel (no cache; see :func:`load_or_build`).

    Wings: for every airspeed, frequency and amplitude, both wings flap at that setting with
    the body held level at the origin in a headwind V; the left wing's wrench is averaged
    (zero-order hold, as MuJoCo receives it) over the second beat (the first settles the
    servos). Tail and fuselage have no wingbeat: their wrench is read after a few steps at each
    deflection.
    """
    from fwa_mj.plants.base import PlantState
    from fwa_mj.plants.mujoco.actuation.flapping import FlappingActuation
    from fwa_mj.plants.mujoco.analysis.trim import zoh_mean
    from fwa_mj.plants.mujoco.plant import MujocoPlant

    t0 = time.perf_counter()
    t = _tunnel_scenario(sc)
    plant = MujocoPlant(t, wind_tunnel=True)
    act = plant.actuation
    assert isinstance(act, FlappingActuation)
    Vg, fg, Ag, dg = _grids(t)
    masks = _wing_masks(plant.elements.names)
    ne = plant.elements.count
    dt = plant.timestep_s
    rest = PlantState(np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))
    u0 = act.nominal()
    wing = np.zeros((Vg.size, fg.size, Ag.size, 6))
    power = np.zeros((Vg.size, fg.size, Ag.size))
    for i, V in enumerate(Vg):
        wind = np.array([-V, 0.0, 0.0])
        for j, f in enumerate(fg):
            beat = 1.0 / f
            n = int(math.ceil(2.0 * beat / dt)) + 1
            k0 = int(math.floor(beat / dt))  # the settling steps
            rec = np.zeros((n - k0, ne, 6))
            for k, A in enumerate(Ag):
                plant.reset(rest)
                act.set_settings(np.array([f, A, A, 0.0, 0.0]), immediate=True)
                plant.hold_run(k0, wind_W=wind)
                act.clear_work()
                plant.hold_run(n - k0, wind_W=wind, elements=rec)
                wing[i, j, k] = zoh_mean(element_wrench(rec, masks["wing_left"]), dt,
                                         beat - k0 * dt, 2.0 * beat - k0 * dt)
                power[i, j, k] = float(act.work()[[0, 2]].sum()) / ((n - k0) * dt)
                if not (np.all(np.isfinite(wing[i, j, k])) and math.isfinite(power[i, j, k])):
                    raise _unstable_tunnel(sc, ["wing_left", "power"])  # stop at the first
    elev = np.zeros((Vg.size, dg.size, 6))
    rud = np.zeros((Vg.size, dg.size, 6))
    fus = np.zeros((Vg.size, 6))
    steps = 4
    rec = np.zeros((steps, ne, 6))
    for i, V in enumerate(Vg):
        for j, d in enumerate(dg):
            plant.reset(rest)
            act.set_settings(np.array([u0[0], u0[1], u0[2], d, d]), immediate=True)
            plant.hold_run(steps, wind_W=np.array([-V, 0.0, 0.0]), elements=rec)
            elev[i, j] = element_wrench(rec, masks["elevator"])[-1]
            rud[i, j] = element_wrench(rec, masks["rudder"])[-1]
            fus[i] = element_wrench(rec, masks["fuselage"])[-1]
    rates = _rate_derivatives(plant, act, Vg, u0)
    return WrenchMap(Vg, fg, Ag, dg, wing, elev, rud, fus, power, map_key(sc),
                     time.perf_counter() - t0, rates)


def _rate_derivatives(plant: Any, act: Any, Vg: Array, u0: Array) -> Array:
    """(nV, 6, 3) dW/d omega_B per airspeed: the whole aircraft's beat-mean aerodynamic wrench
    with the body held level in the headwind V and turning at +-RATE_STEP_RADPS about each
    body axis (a rotary balance, :meth:`MujocoPlant.hold_run` with ``omega_B``), by central
    differences, at the nominal drive settings u0 (the second beat, as the wing table)."""
    from fwa_mj.plants.base import PlantState
    from fwa_mj.plants.mujoco.analysis.trim import zoh_mean

    dt = plant.timestep_s
    ne = plant.elements.count
    every = np.ones(ne, dtype=bool)
    rest = PlantState(np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))
    beat = 1.0 / float(u0[0])
    n = int(math.ceil(2.0 * beat / dt)) + 1
    k0 = int(math.floor(beat / dt))
    rec = np.zeros((n - k0, ne, 6))
    rates = np.zeros((Vg.size, 6, 3))
    for i, V in enumerate(Vg):
        wind = np.array([-V, 0.0, 0.0])
        for axis in range(3):
            means = []
            for sign in (1.0, -1.0):
                omega = np.zeros(3)
                omega[axis] = sign * RATE_STEP_RADPS
                plant.reset(rest)
                act.set_settings(u0, immediate=True)
                plant.hold_run(k0, wind_W=wind, omega_B=omega)
                plant.hold_run(n - k0, wind_W=wind, elements=rec, omega_B=omega)
                means.append(zoh_mean(element_wrench(rec, every), dt, beat - k0 * dt,
                                      2.0 * beat - k0 * dt))
            rates[i, :, axis] = (means[0] - means[1]) / (2.0 * RATE_STEP_RADPS)
    return rates


def load_or_build(sc: Scenario, *, use_cache: bool = True) -> WrenchMap:
    """The map of `sc` from the cache (keyed by :func:`map_key`), else built and cached."""
    key = map_key(sc)
    path = cache_dir(sc.plant.mujoco.allocation.cache_dir) / f"{key[:32]}.npz"
    if use_cache:
        cached = WrenchMap.load(path)
        if cached is not None and cached.key == key:
            return cached
    wmap = build_wrench_map(sc)
    bad = [name for name in ("wing_left", "elevator", "rudder", "fuselage", "power", "rates")
           if not np.all(np.isfinite(getattr(wmap, name)))]
    if bad:  # never cached, never handed to the allocator (whose solve would raise)
        raise _unstable_tunnel(sc, bad)
    try:
        wmap.save(path)
    except OSError:
        pass  # a read-only cache folder costs a rebuild next time, never the run
    return wmap


# ------------------------------------------------------------------------------ the allocator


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


def allocator_for(sc: Scenario) -> Allocator:
    """The allocator of a flapping-mode scenario: its map (cached) and its settings' bounds."""
    from fwa_mj.plants.mujoco.actuation.flapping import FlappingActuation

    wmap = load_or_build(sc)
    lo, hi = FlappingActuation(sc, None).bounds()
    return Allocator(wmap, lo, hi)
