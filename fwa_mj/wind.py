"""Dryden turbulence, MIL-F-8785C / MIL-HDBK-1797 low-altitude form (docs/design.md §13).

Scale lengths and intensities (h the altitude in ft, h < 1000 ft)::

    L_w = h,  L_u = L_v = h / (0.177 + 0.000823 h)^1.2
    sigma_w = 0.1 W20,  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4

with W20 the wind at 20 ft: 15 kt light, 30 kt moderate, 45 kt severe. Shaping filters (V the
airspeed), driven by white noise of unit one-sided PSD (per rad/s)::

    H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u / V) s)
    H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) (L_v / V) s) / (1 + (L_v / V) s)^2
    H_w(s) = H_v(s) with L_w, sigma_w

so that the one-sided PSD is |H(j omega)|^2 and its integral over omega in [0, inf) is sigma^2.
Each filter is a state-space system x' = A x + B w, y = C x (strictly proper) driven by white
noise of intensity pi (unit one-sided PSD); it is discretised exactly for a step dt: x_{k+1} =
e^{A dt} x_k + w_k, w_k ~ N(0, Q_d), Q_d = int_0^dt e^{A s} B pi B^T e^{A^T s} ds (Van Loan),
so the sampled sequence has exactly the continuous process's covariance at the samples.

Floors (said out loud): the altitude is floored at ``altitude_floor_m`` (3 m by default; the
formulas give L -> 0 at the ground), and the airspeed at ``airspeed_floor_mps``: the Dryden
model turns a spatial field into time through Taylor's frozen-turbulence hypothesis (the
aircraft flies through a frozen field at V), which fails near hover, where the aircraft sits in
the air mass and the field's own evolution sets the time scale. The floor keeps the filters'
time constant L / V finite; near hover the result is a modelling choice, not the standard.
The airspeed is also capped at AIRSPEED_CEILING_MPS, and so that a step spans at most
MAX_STEP_OVER_TIME_CONSTANT time constants L / V, both far beyond any flight this rig models:
above it the filters' time constants are under a microsecond per metre of scale length and the
exact discretisation overflows (V dt / L past ~700 at the 3 m altitude floor is e^700). A
non-finite altitude or airspeed (a state that has already blown up) gives a NaN gust, so the
plant's non-finite-state check stops the run rather than the wind model raising.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = ["FT", "KT", "SEVERITY_W20_KT", "dryden_low_altitude", "shaping_filter",
           "analytic_psd", "discretise", "DrydenTurbulence"]

FT = 0.3048  # m
KT = 0.514444  # m/s
#: wind at 20 ft by severity (MIL-HDBK-1797 low altitude)
SEVERITY_W20_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}


def dryden_low_altitude(h_m: float, w20_mps: float) -> tuple[Array, Array]:
    """(L (3,) m, sigma (3,) m/s) for u, v, w at altitude h_m (SI in, SI out)."""
    h = h_m / FT
    d = 0.177 + 0.000823 * h
    L_uv = h / d ** 1.2 * FT
    sw = 0.1 * w20_mps
    suv = sw / d ** 0.4
    return np.array([L_uv, L_uv, h_m]), np.array([suv, suv, sw])


def shaping_filter(axis: int, L_m: float, sigma: float, V: float) -> tuple[Array, Array,
                                                                           Array]:
    """(A, B, C) of H_u (axis 0) or H_v / H_w (axes 1, 2) at airspeed V (T = L / V).

    A cascade of first-order lags with states of V-independent stationary variance: z1 =
    sqrt(2 T / pi) w / (1 + T s) (unit variance), z2 = z1 / (1 + T s), and
    u = sigma z1;  v = sigma / sqrt(2) (sqrt(3) z1 + (1 - sqrt(3)) z2), which is the H above
    since (1 + sqrt(3) T s) / (1 + T s)^2 = (sqrt(3) (1 + T s) + 1 - sqrt(3)) / (1 + T s)^2.
    The output gains do not depend on V, so re-discretising as the airspeed changes never
    makes the gust jump (a companion form's C ~ 1 / T^2 would).
    """
    T = L_m / V
    b = math.sqrt(2.0 / (math.pi * T))
    if axis == 0:
        return np.array([[-1.0 / T]]), np.array([[b]]), np.array([[sigma]])
    r3 = math.sqrt(3.0)
    A = np.array([[-1.0 / T, 0.0], [1.0 / T, -1.0 / T]])
    C = np.array([[sigma / math.sqrt(2.0) * r3, sigma / math.sqrt(2.0) * (1.0 - r3)]])
    return A, np.array([[b], [0.0]]), C


def analytic_psd(axis: int, L_m: float, sigma: float, V: float, omega: Array) -> Array:
    """One-sided PSD (per rad/s) of the Dryden component at angular frequencies omega."""
    x = (L_m * np.asarray(omega, dtype=float) / V) ** 2
    if axis == 0:
        out: Array = sigma ** 2 * 2.0 * L_m / (math.pi * V) / (1.0 + x)
        return out
    out = sigma ** 2 * L_m / (math.pi * V) * (1.0 + 3.0 * x) / (1.0 + x) ** 2
    return out


def discretise(A: Array, B: Array, dt: float) -> tuple[Array, Array]:
    """(Ad, Qd) of x' = A x + B w, w white of intensity pi, over dt (Van Loan's method)."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = math.pi * (B @ B.T)
    M[n:, n:] = A.T
    E = scipy.linalg.expm(M * dt)
    Ad = E[n:, n:].T
    Qd = Ad @ E[:n, n:]
    return Ad, 0.5 * (Qd + Qd.T)


class DrydenTurbulence:
    """Seeded Dryden gust velocities (u, v, w), stepped at dt_s.

    w20_mps: wind at 20 ft; altitude_floor_m, airspeed_floor_mps: see the module docstring.
    :meth:`step` takes the altitude and airspeed of this step (the filters are re-discretised
    when they change) and returns the (3,) gust (u, v, w) in m/s: u along the airspeed's
    horizontal direction, v to its left, w up (the caller rotates it into the world).
    """

    def __init__(self, *, w20_mps: float, dt_s: float, rng: np.random.Generator,
                 altitude_floor_m: float = 3.0, airspeed_floor_mps: float = 1.0,
                 stationary_start: bool = True):
        self.w20 = float(w20_mps)
        self.dt = float(dt_s)
        self.h_floor = float(altitude_floor_m)
        self.v_floor = float(airspeed_floor_mps)
        self._rng = rng
        self._x = [np.zeros(1), np.zeros(2), np.zeros(2)]
        self._key: tuple[float, float] | None = None
        self._mats: list[tuple[Array, Array, Array]] = []
        self._started = not stationary_start

    def _operating_point(self, altitude_m: float, airspeed_mps: float) -> tuple[float, float]:
        """(h, V) the filters are discretised at: the floors and the airspeed ceiling applied
        (module doc)."""
        return (max(float(altitude_m), self.h_floor),
                min(max(float(airspeed_mps), self.v_floor), AIRSPEED_CEILING_MPS))

    def _matrices(self, h: float, V: float) -> None:
        key = (round(h, 3), round(V, 3))  # re-discretise only when the operating point moves
        if key == self._key:
            return
        self._key = key
        L, sig = dryden_low_altitude(key[0], self.w20)
        # at most MAX_STEP_OVER_TIME_CONSTANT filter time constants L / V per step: past about
        # 20 the Van Loan process noise comes out indefinite (measured) and past 700 it
        # overflows (e^(V dt / L)); at 10 the samples are already white (e^-10) (module doc)
        V = min(key[1], MAX_STEP_OVER_TIME_CONSTANT * float(np.min(L)) / self.dt)
        self._mats = []
        for axis in range(3):
            A, B, C = shaping_filter(axis, float(L[axis]), float(sig[axis]), V)
            Ad, Qd = discretise(A, B, self.dt)
            # Qd of the cascade is full rank (the noise reaches z2 within the step)
            self._mats.append((Ad, np.asarray(np.linalg.cholesky(Qd), dtype=float), C))

    def step(self, altitude_m: float, airspeed_mps: float) -> Array:
        if not (math.isfinite(altitude_m) and math.isfinite(airspeed_mps)):
            return np.full(3, np.nan)  # a blown-up state: the plant stops the run (module doc)
        self._matrices(*self._operating_point(altitude_m, airspeed_mps))
        if not self._started:  # start in the stationary distribution
            e0 = self._rng.standard_normal(5)
            for axis, (Ad, Lq, _) in enumerate(self._mats):
                P = scipy.linalg.solve_discrete_lyapunov(Ad, Lq @ Lq.T)
                self._x[axis] = np.linalg.cholesky(P) @ e0[_SLICES[axis]]
            self._started = True
        e = self._rng.standard_normal(5)  # u: 1 state, v and w: 2 states each
        out = np.empty(3)
        for axis, (Ad, Lq, C) in enumerate(self._mats):
            out[axis] = float((C @ self._x[axis])[0])
            self._x[axis] = Ad @ self._x[axis] + Lq @ e[_SLICES[axis]]
        return out

    def realisation(self, n: int, altitude_m: float, airspeed_mps: float) -> Array:
        """(n, 3) gusts at a fixed altitude and airspeed, from rest (no stationary start):
        the same filters and the same draws as n calls of :meth:`step` on a generator started
        with ``stationary_start=False``, computed as linear filters (scipy.signal.lfilter)."""
        import scipy.signal  # here only: a flight never needs it (~0.1 s to import)

        self._matrices(*self._operating_point(altitude_m, airspeed_mps))
        e = self._rng.standard_normal((n, 5))
        out = np.zeros((n, 3))
        for axis, (Ad, Lq, C) in enumerate(self._mats):
            sl = _SLICES[axis]
            for j, col in enumerate(range(sl.start, sl.stop)):
                num, den = scipy.signal.ss2tf(Ad, Lq[:, j:j + 1], C, np.zeros((1, 1)))
                out[:, axis] += scipy.signal.lfilter(num[0], den, e[:, col])
        return out


_SLICES = (slice(0, 1), slice(1, 3), slice(3, 5))
#: the airspeed the Dryden filters are discretised at is held at or below this (module doc)
AIRSPEED_CEILING_MPS = 1000.0
#: and at or below this many filter time constants (L / V) per step (a small altitude floor
#: and a long control period would otherwise break the discretisation: _matrices)
MAX_STEP_OVER_TIME_CONSTANT = 10.0


class WindModel:
    """The scenario's ``wind:`` section as one field for both plants (docs/design.md §13).

    :meth:`at` (t, p_W, v_W) -> (3,) wind in the world frame, m/s: the terms at t plus the
    Dryden gust, which is stepped once per control period (held in between) from the altitude
    p_W[2] and the airspeed |v_W - wind| of the first call in that period. The gust's u axis
    lies along the horizontal air-relative velocity (world x below the airspeed floor), v to
    its left, w up. One generator (the run's ``turbulence`` source).
    """

    def __init__(self, cfg: object, control_period_s: float, seed: int):
        from fwa_mj.disturbances import Signal
        from fwa_mj.sensors import source_rng

        self.cfg = cfg
        self.ts = float(control_period_s)
        self._signal = Signal(cfg.terms) if cfg.terms else None  # type: ignore[attr-defined]
        tb = cfg.turbulence  # type: ignore[attr-defined]
        w20 = tb.w20_mps if tb.w20_mps is not None else (
            SEVERITY_W20_KT[tb.severity] * KT if tb.severity != "none" else None)
        self.dryden = None if w20 is None else DrydenTurbulence(
            w20_mps=w20, dt_s=self.ts, rng=source_rng(seed, "turbulence"),
            altitude_floor_m=tb.altitude_floor_m, airspeed_floor_mps=tb.airspeed_floor_mps)
        self._period = -1
        self._gust_W = np.zeros(3)
        self._p_prev: Array | None = None
        self._v_fd = np.zeros(3)

    def steady(self, t: float) -> Array:
        return (self._signal.at_scalar(t) if self._signal is not None else np.zeros(3))

    def at(self, t: float, p_W: Array, v_W: Array) -> Array:
        base = self.steady(t)
        if self.dryden is None:
            return base
        k = int(math.floor(t / self.ts + 1e-9))
        if k != self._period:
            self._period = k
            rel = np.asarray(v_W, dtype=float) - base - self._gust_W
            vh = math.hypot(float(rel[0]), float(rel[1]))
            g = self.dryden.step(float(p_W[2]), float(np.linalg.norm(rel)))
            if vh >= self.dryden.v_floor:
                ex = np.array([rel[0] / vh, rel[1] / vh, 0.0])
            else:
                ex = np.array([1.0, 0.0, 0.0])
            ey = np.array([-ex[1], ex[0], 0.0])
            self._gust_W = g[0] * ex + g[1] * ey + np.array([0.0, 0.0, g[2]])
        out: Array = base + self._gust_W
        return out

    def field(self, t: float, p_W: Array) -> Array:
        """:meth:`at` for a plant that asks with the position only (the MuJoCo plant, every
        physics step): the velocity for the airspeed is the position's change over the last
        control period (zero in the first)."""
        k = int(math.floor(t / self.ts + 1e-9))
        if k != self._period:
            p = np.asarray(p_W, dtype=float).copy()
            self._v_fd = (np.zeros(3) if self._p_prev is None
                          else (p - self._p_prev) / self.ts)
            self._p_prev = p
        return self.at(t, p_W, self._v_fd)
