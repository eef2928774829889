"""Trim and inverse on the wrench map, compiled (docs/aero_database.md, "Trim and inverse").

Unknowns z = (alpha, beta, f, A, delta_a, elevator, rudder): the settings are
u = (f, A + delta_a, A - delta_a, elevator, rudder) (delta_a the half-difference of the
amplitudes, which rolls the aircraft). Equations, the map's wrench plus the rate wrench
D(V, f, A) omega_B at a given body rate, against a wanted one:

    e = (X_s, Y, Z_s, L, M, N) - wanted,   X_s = F_x cos a - F_z sin a,  Z_s = F_x sin a + F_z cos a

X_s, Z_s are the force along and across the flight path in the symmetry plane (the stability
axes: the body axes turned by the angle of attack; with no sideslip the wind axes), L, M, N
the body moments. Each equation counts with a weight that is one over its tolerance (1 % of
the weight for forces, 1 % of the weight at 0.1 m for moments: :data:`TOLERANCE`), so that a
solution is *feasible* when every counted residual is within its tolerance. The solver is
Gauss-Newton on the analytic derivatives of the map (:meth:`WrenchMap.derivatives`), each step
a box-constrained least squares within the unknowns' bounds (:func:`fwa_mj.plants.flapping.qp
.box_qp`) with backtracking; the least-power trim scans the amplitude and refines the best by
golden section. All of it is one compiled call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj._jit import jit
from fwa_mj.plants.flapping.evaluate import N_VARS, evaluate, rates_kernel
from fwa_mj.plants.flapping.qp import box_qp

if TYPE_CHECKING:
    from fwa_mj.plants.flapping.wrench_map import WrenchMap

Array = NDArray[np.float64]

__all__ = ["Trim", "TurnTrim", "InverseSolution", "trim", "turn_trim", "inverse", "TOLERANCE",
           "MOMENT_ARM_M", "Z_ALPHA", "Z_BETA", "Z_FREQ", "Z_AMP", "Z_DIFF", "Z_ELEV", "Z_RUD",
           "coordinated_turn_rates"]

#: a feasible solution's residuals: this fraction of the weight (forces), of the weight times
#: MOMENT_ARM_M (moments)
TOLERANCE = 0.01
#: moments are weighed as a force at this arm, m
MOMENT_ARM_M = 0.1
#: the unknowns' order
Z_ALPHA, Z_BETA, Z_FREQ, Z_AMP, Z_DIFF, Z_ELEV, Z_RUD = range(7)
_MAX_ITER = 20
_LEVENBERG = 1e-10  # keeps the normal equations definite where a column vanishes (clipping)
_SCAN = 12          # amplitudes scanned by the least-power trim
_GOLDEN = 14        # golden-section refinements of the best scanned amplitude
_BACKTRACK = 6      # step halvings before a Gauss-Newton step is given up


def _residual(data: Array, li: Any, lf: Array, V: float, z: Array, omega: Array,
              wanted: Array, scale: Array, want_grad: bool, e: Array, Jz: Array,
              out: Array, jac: Array) -> float:
    """e (6,) = scale * (achieved - wanted) at unknowns z (module doc); with want_grad,
    Jz (6, 7) its derivative; returns sum(e^2). out (8,), jac (7, 7): the map's evaluation."""
    u = np.empty(5)
    u[0], u[1], u[2] = z[Z_FREQ], z[Z_AMP] + z[Z_DIFF], z[Z_AMP] - z[Z_DIFF]
    u[3], u[4] = z[Z_ELEV], z[Z_RUD]
    alpha = z[Z_ALPHA]
    evaluate(data, li, lf, V, alpha, z[Z_BETA], u, want_grad, out, jac)
    D = np.empty((6, 3))
    rates_kernel(data, li, lf, V, u[0], z[Z_AMP], D)
    W = np.empty(6)
    for i in range(6):
        W[i] = out[i] + D[i, 0] * omega[0] + D[i, 1] * omega[1] + D[i, 2] * omega[2]
    ca, sa = math.cos(alpha), math.sin(alpha)
    Xs = W[0] * ca - W[2] * sa
    Zs = W[0] * sa + W[2] * ca
    got = np.empty(6)
    got[0], got[1], got[2], got[3], got[4], got[5] = Xs, W[1], Zs, W[3], W[4], W[5]
    cost = 0.0
    for i in range(6):
        e[i] = scale[i] * (got[i] - wanted[i])
        cost += e[i] * e[i]
    if want_grad:
        col = np.empty(6)
        for v in range(N_VARS):
            for i in range(6):
                if v == Z_ALPHA:
                    col[i] = jac[i, 5]
                elif v == Z_BETA:
                    col[i] = jac[i, 6]
                elif v == Z_FREQ:
                    col[i] = jac[i, 0]
                elif v == Z_AMP:
                    col[i] = jac[i, 1] + jac[i, 2]
                elif v == Z_DIFF:
                    col[i] = jac[i, 1] - jac[i, 2]
                elif v == Z_ELEV:
                    col[i] = jac[i, 3]
                else:
                    col[i] = jac[i, 4]
            dX = col[0] * ca - col[2] * sa
            dZ = col[0] * sa + col[2] * ca
            if v == Z_ALPHA:  # the axes turn with the angle of attack
                dX -= Zs
                dZ += Xs
            Jz[0, v] = scale[0] * dX
            Jz[1, v] = scale[1] * col[1]
            Jz[2, v] = scale[2] * dZ
            for i in range(3, 6):
                Jz[i, v] = scale[i] * col[i]
    return cost


residual_kernel = jit(_residual)


def _normal(Jz: Array, e: Array, ids: Any, span: Array, z: Array, lo: Array, hi: Array,
            H: Array, g: Array, blo: Array, bhi: Array) -> None:
    """The Gauss-Newton step's box QP in the free unknowns ids, scaled by their spans: H, g
    the normal equations of Jz dz = -e (with _LEVENBERG on the diagonal), [blo, bhi] the
    bounds left from z."""
    nfree = ids.size
    for a in range(nfree):
        va = ids[a]
        ga = 0.0
        for i in range(6):
            ga -= Jz[i, va] * span[va] * e[i]
        g[a] = ga
        for b in range(nfree):
            vb = ids[b]
            hab = 0.0
            for i in range(6):
                hab += Jz[i, va] * Jz[i, vb]
            H[a, b] = hab * span[va] * span[vb] + (_LEVENBERG if a == b else 0.0)
        blo[a] = (lo[va] - z[va]) / span[va]
        bhi[a] = (hi[va] - z[va]) / span[va]


normal_kernel = jit(_normal)


def _solve(data: Array, li: Any, lf: Array, V: float, z: Array, free: Any, lo: Array,
           hi: Array, omega: Array, wanted: Array, scale: Array, e: Array,
           out: Array) -> float:
    """Gauss-Newton from z (7,) on the free unknowns within [lo, hi] (module doc); z
    receives the answer, e (6,) its scaled residual, out (8,) the map's evaluation there
    (wrench, power, torque share); returns sum(e^2)."""
    lo = lo.copy()
    hi = hi.copy()
    if not free[Z_AMP]:  # both sides' amplitudes A +- delta_a within A's own range
        room = min(z[Z_AMP] - lo[Z_AMP], hi[Z_AMP] - z[Z_AMP])
        lo[Z_DIFF] = max(lo[Z_DIFF], -room)
        hi[Z_DIFF] = min(hi[Z_DIFF], room)
    nfree = 0
    for v in range(N_VARS):
        if free[v]:
            nfree += 1
        z[v] = min(max(z[v], lo[v]), hi[v])
    ids = np.empty(nfree, dtype=np.int64)
    k = 0
    for v in range(N_VARS):
        if free[v]:
            ids[k] = v
            k += 1
    span = np.empty(N_VARS)
    for v in range(N_VARS):
        span[v] = hi[v] - lo[v] if hi[v] > lo[v] else 1.0
    Jz = np.zeros((6, N_VARS))
    Jz_new = np.zeros((6, N_VARS))
    jac = np.empty((7, N_VARS))
    H = np.empty((nfree, nfree))
    g = np.empty(nfree)
    blo = np.empty(nfree)
    bhi = np.empty(nfree)
    dx = np.empty(nfree)
    z_new = np.empty(N_VARS)
    e_new = np.empty(6)
    out_new = np.empty(8)
    cost = residual_kernel(data, li, lf, V, z, omega, wanted, scale, True, e, Jz, out, jac)
    for _ in range(_MAX_ITER):
        if cost < 1e-24 or nfree == 0:
            break
        normal_kernel(Jz, e, ids, span, z, lo, hi, H, g, blo, bhi)
        box_qp(H, g, blo, bhi, dx)
        step = 1.0
        accepted = False
        for _ in range(_BACKTRACK):  # the map is cubic between nodes, clipped outside
            for v in range(N_VARS):
                z_new[v] = z[v]
            for a in range(nfree):
                va = ids[a]
                z_new[va] = min(max(z[va] + step * dx[a] * span[va], lo[va]), hi[va])
            # the trial's derivatives too: an accepted trial is the next linearisation
            c_new = residual_kernel(data, li, lf, V, z_new, omega, wanted, scale, True,
                                    e_new, Jz_new, out_new, jac)
            if c_new < cost:
                accepted = True
                break
            step *= 0.5
        if not accepted:
            break
        # done when the step is tiny, or the cost stalls (a bound or a least-squares floor)
        small = cost - c_new <= 1e-9 * cost
        tiny = True
        for a in range(nfree):
            if abs(step * dx[a]) > 1e-12:
                tiny = False
        small = small or tiny
        z[:] = z_new
        e[:] = e_new
        out[:] = out_new
        Jz[:, :] = Jz_new
        cost = c_new
        if small:
            break
    return cost


solve_kernel = jit(_solve)


def _attempt(data: Array, li: Any, lf: Array, V: float, A: float, start: Array, free: Any,
             lo: Array, hi: Array, omega: Array, wanted: Array, scale: Array, zt: Array,
             et: Array, ot: Array) -> float:
    """Solve from `start` with the amplitude A into zt, et, ot: its cost sum(e^2), negated
    when every scaled residual is within 1 (feasible)."""
    for v in range(N_VARS):
        zt[v] = start[v]
    zt[Z_AMP] = A
    cost = solve_kernel(data, li, lf, V, zt, free, lo, hi, omega, wanted, scale, et, ot)
    for i in range(6):
        if abs(et[i]) > 1.0:
            return cost
    return -cost - 1e-300


attempt_kernel = jit(_attempt)


def _probe(data: Array, li: Any, lf: Array, V: float, A: float, start: Array, free: Any,
           lo: Array, hi: Array, omega: Array, wanted: Array, scale: Array, zt: Array,
           et: Array, ot: Array, best_key: float, best_z: Array, best_e: Array,
           best_out: Array) -> tuple[float, float]:
    """(power at the amplitude A, or inf where it is not feasible; the best power so far):
    one golden-section probe of :func:`_trim`, the best solution copied when it improves."""
    r = attempt_kernel(data, li, lf, V, A, start, free, lo, hi, omega, wanted, scale, zt, et,
                       ot)
    pw = ot[6] if r <= 0.0 else math.inf
    if pw < best_key:
        best_key = pw
        best_z[:] = zt
        best_e[:] = et
        best_out[:] = ot
    return pw, best_key


probe_kernel = jit(_probe)


def _trim(data: Array, li: Any, lf: Array, V: float, z: Array, free: Any, scan: bool,
          lo: Array, hi: Array, omega: Array, wanted: Array, scale: Array, e: Array,
          out: Array) -> bool:
    """The least-power feasible solution over the amplitude (scan: z[Z_AMP] over [lo, hi] at
    _SCAN points, each solved from the last feasible answer and else from z, the best refined
    by golden section; not scan: z[Z_AMP] as given); z, e, out receive it (the least-residual
    one when none is feasible). Returns whether it is feasible (every scaled residual within
    1)."""
    z0 = z.copy()
    best_z = z.copy()
    best_e = np.zeros(6)
    best_out = np.zeros(8)
    zt = np.empty(N_VARS)
    et = np.empty(6)
    ot = np.empty(8)
    warm = z.copy()
    have_warm = False
    best_feasible = False
    best_key = math.inf
    n_scan = _SCAN if scan else 1
    amps = np.empty(n_scan)
    s_best = 0
    for s in range(n_scan):
        A = z0[Z_AMP] if not scan else lo[Z_AMP] + (hi[Z_AMP] - lo[Z_AMP]) * s / (n_scan - 1)
        amps[s] = A
        r = attempt_kernel(data, li, lf, V, A, warm if have_warm else z0, free, lo, hi,
                           omega, wanted, scale, zt, et, ot)
        if r > 0.0 and have_warm:  # not feasible from the last answer: from the guess
            r = attempt_kernel(data, li, lf, V, A, z0, free, lo, hi, omega, wanted, scale, zt,
                               et, ot)
        ok = r <= 0.0
        if ok:
            warm[:] = zt
            have_warm = True
        key = ot[6] if ok else r
        if (ok and not best_feasible) or (ok == best_feasible and key < best_key):
            best_feasible, best_key, s_best = ok, key, s
            best_z[:] = zt
            best_e[:] = et
            best_out[:] = ot
    if scan and best_feasible:
        # golden section on the amplitude between the best scanned one's neighbours
        g = (math.sqrt(5.0) - 1.0) / 2.0
        a = amps[max(s_best - 1, 0)]
        b = amps[min(s_best + 1, n_scan - 1)]
        start = best_z.copy()
        pts = np.empty(2)
        pw = np.empty(2)
        pts[0], pts[1] = b - g * (b - a), a + g * (b - a)
        for j in range(2):
            pw[j], best_key = probe_kernel(data, li, lf, V, pts[j], start, free, lo, hi, omega,
                                           wanted, scale, zt, et, ot, best_key, best_z,
                                           best_e, best_out)
        for _ in range(_GOLDEN):
            if pw[0] < pw[1]:
                b = pts[1]
                pts[1], pw[1] = pts[0], pw[0]
                pts[0] = b - g * (b - a)
                j = 0
            else:
                a = pts[0]
                pts[0], pw[0] = pts[1], pw[1]
                pts[1] = a + g * (b - a)
                j = 1
            pw[j], best_key = probe_kernel(data, li, lf, V, pts[j], start, free, lo, hi, omega,
                                           wanted, scale, zt, et, ot, best_key, best_z,
                                           best_e, best_out)
    z[:] = best_z
    e[:] = best_e
    out[:] = best_out
    return best_feasible


trim_kernel = jit(_trim)


# ---- Python wrappers


@dataclass(frozen=True)
class InverseSolution:
    """:meth:`WrenchMap.inverse`'s answer: alpha_rad, frequency_hz, elevator_rad; residual
    (3,) achieved minus wanted (X_w N, Z_w N, M_y N m); converged: each within its tolerance
    (:data:`TOLERANCE`)."""

    alpha_rad: float
    frequency_hz: float
    elevator_rad: float
    residual: Array
    converged: bool


@dataclass(frozen=True)
class Trim:
    """A steady symmetric flight on the map (:func:`trim`): alpha_rad the angle of attack;
    settings (5,) f Hz, A_L, A_R, elevator, rudder rad (A_L = A_R, rudder 0); power_W both
    wings' servo power; residual (3,) achieved minus wanted (X_w N along the path, Z_w N
    across it, M_y N m); feasible: each within its tolerance; torque_limited the larger share
    of a beat a flap hinge spends at the drive's torque limit (0: never); omega_B (3,) the
    body rate counted (a turn's), rad/s."""

    airspeed_mps: float
    gamma_rad: float
    load_factor: float
    accel_mps2: float
    alpha_rad: float
    settings: Array
    power_W: float
    residual: Array
    feasible: bool
    torque_limited: float
    omega_B: Array

    @property
    def pitch_rad(self) -> float:
        """The body pitch of this flight, gamma + alpha (wings level)."""
        return self.gamma_rad + self.alpha_rad


@dataclass(frozen=True)
class TurnTrim:
    """A steady level turn to the left on the map (:func:`turn_trim`; a right turn is its
    mirror: amplitude difference, rudder, bank and sideslip change sign): turn_rate_radps
    > 0, bank_rad < 0 (left wing down), the sideslip beta_rad it is flown at, alpha_rad,
    settings (5,) with the amplitude difference and rudder that balance roll and yaw with the
    rates' own moments; residual (5,) achieved minus wanted (X_w, Z_w N; L, M, N N m);
    side_force_N the body-y force left at that sideslip (it tilts the bank by about
    side_force / weight, left out); feasible; power_W; omega_B (3,)."""

    airspeed_mps: float
    turn_rate_radps: float
    bank_rad: float
    beta_rad: float
    alpha_rad: float
    settings: Array
    power_W: float
    residual: Array
    side_force_N: float
    feasible: bool
    torque_limited: float
    omega_B: Array

    @property
    def radius_m(self) -> float:
        return self.airspeed_mps / self.turn_rate_radps if self.turn_rate_radps > 0 \
            else math.inf


def _scale(weight: float) -> Array:
    tf, tm = 1.0 / (TOLERANCE * weight), 1.0 / (TOLERANCE * weight * MOMENT_ARM_M)
    return np.array([tf, tf, tf, tm, tm, tm])


def _bounds(wmap: WrenchMap, beta: float = 0.0, diff_max: float = 0.0
            ) -> tuple[Array, Array]:
    """(7,) bounds of the unknowns: the map's angle-of-attack range, the sideslip beta fixed,
    its frequency and amplitude ranges (the mean amplitude kept diff_max inside them, so
    both sides stay within), the half-difference within +-diff_max, the tail's range."""
    ulo, uhi = wmap.bounds()
    a_lo, a_hi = wmap.alpha_range_rad()
    lo = np.array([a_lo, beta, ulo[0], ulo[1], -diff_max, ulo[3], ulo[4]])
    hi = np.array([a_hi, beta, uhi[0], uhi[1], diff_max, uhi[3], uhi[4]])
    return lo, hi


def _guess(wmap: WrenchMap, guess: Array | None, A: float) -> Array:
    lo, hi = wmap.bounds()
    z = np.array([0.0, 0.0, 0.5 * (lo[0] + hi[0]), A, 0.0, 0.0, 0.0])
    if guess is not None:
        g = np.asarray(guess, dtype=float)
        z[Z_ALPHA], z[Z_FREQ], z[Z_ELEV] = g[0], g[1], g[2]
    return z


def _free(*names: int) -> NDArray[np.bool_]:
    f = np.zeros(N_VARS, dtype=np.bool_)
    for n in names:
        f[n] = True
    return f


def _settings(z: Array) -> Array:
    return np.array([z[Z_FREQ], z[Z_AMP] + z[Z_DIFF], z[Z_AMP] - z[Z_DIFF], z[Z_ELEV],
                     z[Z_RUD]])


def inverse(wmap: WrenchMap, V: float, X_w: float, Z_w: float, M_y: float, *,
            amplitude_rad: float, guess: Array | None = None) -> InverseSolution:
    """(alpha, f, elevator) for the wanted wind-axis forces and pitching moment at airspeed V
    and amplitude amplitude_rad (:meth:`WrenchMap.inverse`): one compiled solve."""
    d, li, lf = wmap.packed()
    lo, hi = _bounds(wmap)
    A = float(np.clip(amplitude_rad, lo[Z_AMP], hi[Z_AMP]))
    z = _guess(wmap, guess, A)
    wanted = np.array([X_w, 0.0, Z_w, 0.0, M_y, 0.0], dtype=float)
    scale = _scale(wmap.weight_N) * np.array([1.0, 0.0, 1.0, 0.0, 1.0, 0.0])
    e = np.empty(6)
    out = np.empty(8)
    solve_kernel(d, li, lf, float(V), z, _free(Z_ALPHA, Z_FREQ, Z_ELEV), lo, hi, np.zeros(3),
                 wanted, scale, e, out)
    res = np.array([e[0] / scale[0], e[2] / scale[2], e[4] / scale[4]])
    return InverseSolution(float(z[Z_ALPHA]), float(z[Z_FREQ]), float(z[Z_ELEV]), res,
                           bool(np.all(np.abs(e[[0, 2, 4]]) <= 1.0)))


def coordinated_turn_rates(turn_rate_radps: float, bank_rad: float, pitch_rad: float) -> Array:
    """(3,) body rates p, q, r of a steady turn at yaw rate turn_rate_radps with constant bank
    and pitch (Euler rates (0, 0, psi'), article Eq. 8 inverted): psi' (-sin theta,
    sin phi cos theta, cos phi cos theta)."""
    s, c = math.sin(pitch_rad), math.cos(pitch_rad)
    return turn_rate_radps * np.array([-s, math.sin(bank_rad) * c, math.cos(bank_rad) * c])


def trim(wmap: WrenchMap, V: float, *, gamma_rad: float = 0.0, load_factor: float = 1.0,
         accel_mps2: float = 0.0, amplitude_rad: float | None = None,
         weight_N: float | None = None) -> Trim:
    """The least-power steady symmetric flight at airspeed V (:meth:`WrenchMap.trim`):
    wanted X_w = m a + W sin(gamma), Z_w = n W cos(gamma), M_y = 0, with the pitch rate of a
    coordinated turn when n > 1 (bank acos(1/n), turn rate g tan(bank) / V); the unknowns
    alpha, f, elevator (and the amplitude unless given) within the map's ranges."""
    W = wmap.weight_N if weight_N is None else float(weight_N)
    m = W / wmap.gravity_mps2
    n = max(1.0, float(load_factor))
    wanted = np.array([m * accel_mps2 + W * math.sin(gamma_rad), 0.0,
                       n * W * math.cos(gamma_rad), 0.0, 0.0, 0.0])
    scale = _scale(W) * np.array([1.0, 0.0, 1.0, 0.0, 1.0, 0.0])
    lo, hi = _bounds(wmap)
    scan = amplitude_rad is None
    A = (0.5 * (lo[Z_AMP] + hi[Z_AMP]) if amplitude_rad is None
         else min(max(float(amplitude_rad), lo[Z_AMP]), hi[Z_AMP]))
    bank = -math.acos(1.0 / n)  # a left turn (the symmetric trim is the same both ways)
    rate = wmap.gravity_mps2 * math.tan(-bank) / max(float(V), 1e-6)
    omega = np.zeros(3)
    d, li, lf = wmap.packed()
    z = _guess(wmap, None, A)
    e = np.empty(6)
    out = np.empty(8)
    for _ in range(2 if n > 1.0 else 1):  # the rates depend on the pitch the trim finds
        zz = z.copy()
        feasible = trim_kernel(d, li, lf, float(V), zz, _free(Z_ALPHA, Z_FREQ, Z_ELEV), scan,
                               lo, hi, omega, wanted, scale, e, out)
        omega = coordinated_turn_rates(rate, bank, gamma_rad + zz[Z_ALPHA] * math.cos(bank))
    z = zz
    res = np.array([e[0] / scale[0], e[2] / scale[2], e[4] / scale[4]])
    return Trim(float(V), float(gamma_rad), n, float(accel_mps2), float(z[Z_ALPHA]),
                _settings(z), float(out[6]), res, bool(feasible), float(out[7]),
                omega if n > 1.0 else np.zeros(3))


def turn_trim(wmap: WrenchMap, V: float, turn_rate_radps: float, *, beta_rad: float = 0.0,
              sideslip_max_rad: float | None = None, amplitude_rad: float | None = None,
              weight_N: float | None = None) -> TurnTrim:
    """A steady level left turn at airspeed V and yaw rate turn_rate_radps > 0, flown at the
    sideslip beta_rad (0: coordinated), or at any sideslip in [0, sideslip_max_rad] into the
    turn (air from the left, whose weathercock moment yaws the nose into it) when that is
    given: the bank of a coordinated turn, its body rates, and the unknowns alpha, f,
    elevator, amplitude half-difference and rudder that balance lift, thrust and all three
    moments (the rate derivatives' moments counted: the outer wing's extra speed rolls the
    aircraft into the turn and yaws it out), at the least power over the amplitude (or the
    one given). The side force at the sideslip is reported, not balanced."""
    W = wmap.weight_N if weight_N is None else float(weight_N)
    g = wmap.gravity_mps2
    bank = -math.atan(float(V) * turn_rate_radps / g)
    n = 1.0 / math.cos(bank)
    wanted = np.array([0.0, 0.0, n * W, 0.0, 0.0, 0.0])
    scale = _scale(W) * np.array([1.0, 0.0, 1.0, 1.0, 1.0, 1.0])
    ulo, uhi = wmap.bounds()
    diff_max = 0.5 * (uhi[1] - ulo[1])
    lo, hi = _bounds(wmap, beta=float(beta_rad), diff_max=diff_max)
    free = _free(Z_ALPHA, Z_FREQ, Z_ELEV, Z_DIFF, Z_RUD)
    if sideslip_max_rad is not None:
        lo[Z_BETA], hi[Z_BETA] = 0.0, float(sideslip_max_rad)
        free[Z_BETA] = True
    scan = amplitude_rad is None
    A = 0.5 * (lo[Z_AMP] + hi[Z_AMP]) if amplitude_rad is None else float(amplitude_rad)
    d, li, lf = wmap.packed()
    z = _guess(wmap, None, A)
    z[Z_BETA] = beta_rad
    e = np.empty(6)
    out = np.empty(8)
    omega = coordinated_turn_rates(turn_rate_radps, bank, 0.0)
    for _ in range(2):
        zz = z.copy()
        feasible = trim_kernel(d, li, lf, float(V), zz, free, scan, lo, hi, omega, wanted,
                               scale, e, out)
        omega = coordinated_turn_rates(turn_rate_radps, bank, zz[Z_ALPHA] * math.cos(bank))
    z = zz
    u = _settings(z)
    res = np.array([e[0] / scale[0], e[2] / scale[2], e[3] / scale[3], e[4] / scale[4],
                    e[5] / scale[5]])
    beta = float(z[Z_BETA])
    W_total = wmap.wrench(float(V), u, float(z[Z_ALPHA]), beta) \
        + wmap.rate_wrench(float(V), omega, u)
    return TurnTrim(float(V), float(turn_rate_radps), bank, beta, float(z[Z_ALPHA]),
                    u, float(out[6]), res, float(W_total[1]), bool(feasible),
                    float(out[7]), omega)
