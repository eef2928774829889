"""n copies of the reduced plant integrated together in numpy (docs/rl.md "Vectorised").

The same model as :class:`fwa_mj.plants.reduced.plant.ReducedPlant` (article Eqs. 1-3,
9-11; docs/design.md §3), written over a batch:

    m p_W'' = R_WB (F_B + F_drag) - m g e_z + m o1      (o1 in W, or in B when configured)
    I omega_B' = M_B + M_drag - omega_B x (I omega_B) + I o2

with classical RK4 at ``substeps`` sub-steps per control period, the command clipped to the
actuator limits per body axis and held over the period, the quaternion renormalised after
each sub-step, the disturbances o1, o2 evaluated at every RK4 stage time and the wind drag of
:mod:`fwa_mj.plants.reduced.drag` evaluated at the period's start and held over it, as the
single plant does. Each copy has its own aircraft (mass, inertia), limits, disturbance, steady
wind and clock; the arithmetic follows the single plant's operation for operation, so the two
agree to rounding (tests/test_batched_plant.py states the tolerance).

What it does not model, and refuses in :func:`unsupported` rather than ignoring: the
actuator lag (``plant.limits.lag_s``), the IMU, Dryden turbulence. Arrays are component-major
inside ((13, n) state), so each arithmetic operation runs over the batch in one numpy call.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from fwa_mj.config import resolved_aircraft
from fwa_mj.disturbances import Disturbance, Signal
from fwa_mj.plants.base import PlantState
from fwa_mj.plants.reduced.drag import DRAG
from fwa_mj.plants.reduced.plant import ReducedPlant

if TYPE_CHECKING:
    from fwa_mj.config import Scenario

Array = NDArray[np.float64]

__all__ = ["BatchedReducedPlant", "quat_to_euler_batch", "unsupported"]

#: control periods of disturbance and wind evaluated at once per copy: the single plant's
#: chunk, so the stage times are computed from the same chunk start, to the bit
CHUNK_PERIODS = ReducedPlant._CHUNK


def unsupported(sc: Scenario) -> list[tuple[str, str]]:
    """(scenario key, why) for every setting of `sc` the batched plant cannot fly; empty when
    it flies `sc` as the single reduced plant would."""
    out = []
    if sc.plant.kind != "reduced":
        out.append(("plant.kind", f"the batched plant is the reduced plant, got "
                                  f"{sc.plant.kind!r} (set plant.kind: reduced)"))
    if sc.plant.limits.lag_s > 0:
        out.append(("plant.limits.lag_s", "no actuator lag in the batched plant"))
    if sc.sensors.imu.enabled:
        out.append(("sensors.imu.enabled", "no IMU in the batched plant"))
    tb = sc.wind.turbulence
    if tb.severity != "none" or tb.w20_mps is not None:
        out.append(("wind.turbulence", "no Dryden turbulence in the batched plant (steady "
                                       "wind terms only)"))
    return out


class _Signals:
    """One copy's disturbance and steady wind, tabulated a chunk of periods at a time."""

    def __init__(self, sc: Scenario, substeps: int):
        dist = Disturbance(sc.disturbance)
        self.dist = None if dist.is_zero else dist
        self.wind = Signal(sc.wind.terms) if sc.wind.terms else None
        self.ts = float(sc.control_period_s)
        self.n2 = 2 * substeps
        self.h = self.ts / substeps
        self.k0 = -1
        self.o1 = self.o2 = self.wind_W = np.zeros((0, 3))

    def rows(self, k: int) -> int:
        """The chunk holding period k (filled if need be) and the row of its first stage."""
        j = k - self.k0
        if self.k0 < 0 or not 0 <= j < CHUNK_PERIODS:
            self.k0, j = k, 0
            t0 = k * self.ts
            if self.dist is not None:
                grid = t0 + np.arange(CHUNK_PERIODS * self.n2 + 1, dtype=np.float64) * (
                    self.h / 2.0)
                o1, o2 = self.dist(grid)
                self.o1 = np.ascontiguousarray(o1, dtype=np.float64)
                self.o2 = np.ascontiguousarray(o2, dtype=np.float64)
            if self.wind is not None:
                # the single plant asks the wind model for t = k ts, one period at a time
                t = np.arange(k, k + CHUNK_PERIODS, dtype=np.float64) * self.ts
                self.wind_W = self.wind.at(t)
        return j


class BatchedReducedPlant:
    """n reduced plants stepped together: ``configure(i, scenario)`` sets copy i up (its
    aircraft, limits, disturbance, wind and start state), ``step(k, F_B, M_B)`` flies one
    control period of every copy (copy i at its own period k[i]).

    The control period and the sub-steps are the batch's (every copy's scenario must agree).
    Shapes: F_B, M_B (n, 3) in N and N m (body frame); the state views p_W, v_W, omega_B
    (n, 3) and q_WB (n, 4, wxyz); finite (n,) bool after a step.
    """

    def __init__(self, n: int, control_period_s: float, substeps: int):
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        if substeps < 1 or not control_period_s > 0:
            raise ValueError(f"need substeps >= 1 and control_period_s > 0, got {substeps}, "
                             f"{control_period_s}")
        self.n = int(n)
        self.control_period_s = float(control_period_s)
        self.substeps = int(substeps)
        self._h = self.control_period_s / self.substeps
        self._x = np.zeros((13, n))
        self._x[6] = 1.0
        self._m = np.full(n, 0.6)
        self._g = np.full(n, 9.8)
        self._I = np.full((3, n), 0.015)
        self._F_lim = np.full((3, n), np.inf)
        self._M_lim = np.full((3, n), np.inf)
        self._o1_body = np.zeros(n, dtype=bool)
        self._signals: list[_Signals | None] = [None] * n
        self._windy = np.zeros(n, dtype=bool)
        self._F_act = np.zeros((3, n))
        self._M_act = np.zeros((3, n))
        self.finite = np.ones(n, dtype=bool)
        D, C, E, K = DRAG.arrays()
        self._drag = (D, C, E, K[:, None])

    # ------------------------------------------------------------------ set-up

    def configure(self, i: int, sc: Scenario, state: PlantState) -> None:
        """Copy i flies `sc`'s resolved aircraft (mass and inertia scaled as the single plant
        is), limits, disturbance and steady wind from `state`; ValueError for what the batched
        plant cannot fly (:func:`unsupported`) or another control period or sub-step count."""
        bad = unsupported(sc)
        if sc.control_period_s != self.control_period_s \
                or sc.plant.reduced.substeps != self.substeps:
            bad.append(("control_period_s", f"every copy flies the batch's control period "
                                            f"{self.control_period_s:g} s with "
                                            f"{self.substeps} sub-steps, got "
                                            f"{sc.control_period_s:g} s, "
                                            f"{sc.plant.reduced.substeps}"))
        if bad:
            raise ValueError("; ".join(f"{k}: {why}" for k, why in bad))
        ac = resolved_aircraft(sc)
        self._m[i] = ac.mass_kg
        self._g[i] = ac.gravity_mps2
        self._I[:, i] = ac.inertia_kgm2
        self._F_lim[:, i] = sc.plant.limits.force_N
        self._M_lim[:, i] = sc.plant.limits.moment_Nm
        self._o1_body[i] = sc.disturbance.force_frame == "body"
        sig = _Signals(sc, self.substeps)
        self._signals[i] = sig if (sig.dist is not None or sig.wind is not None) else None
        self._windy[i] = sig.wind is not None
        self.set_state(i, state)

    def set_state(self, i: int, state: PlantState) -> None:
        """Copy i's state (the quaternion normalised, as the single plant's reset does)."""
        x = self._x
        x[0:3, i] = state.p_W
        x[3:6, i] = state.v_W
        x[6:10, i] = state.q_WB / np.linalg.norm(state.q_WB)
        x[10:13, i] = state.omega_B
        self._F_act[:, i] = 0.0
        self._M_act[:, i] = 0.0
        self.finite[i] = bool(np.all(np.isfinite(x[:, i])))

    # ------------------------------------------------------------------ state

    @property
    def p_W(self) -> Array:
        return self._x[0:3].T

    @property
    def v_W(self) -> Array:
        return self._x[3:6].T

    @property
    def q_WB(self) -> Array:
        return self._x[6:10].T

    @property
    def omega_B(self) -> Array:
        return self._x[10:13].T

    def state(self, i: int) -> PlantState:
        """Copy i's state (copies)."""
        x = self._x[:, i].copy()
        return PlantState(x[0:3], x[3:6], x[6:10], x[10:13])

    def applied(self) -> tuple[Array, Array]:
        """(F_B, M_B) (n, 3) each: the clipped command the actuators held over the last
        period (the drag is not an actuator force, as in the single plant)."""
        return self._F_act.T.copy(), self._M_act.T.copy()

    # ------------------------------------------------------------------ stepping

    def _inputs(self, k: NDArray[np.int64]) -> tuple[Array | None, Array | None, Array | None]:
        """o1, o2 (2 substeps + 1, 3, n) at the stage times and the steady wind (3, n) at the
        period's start, or None where no copy has any."""
        sigs = self._signals
        if not any(s is not None for s in sigs):
            return None, None, None
        n1 = 2 * self.substeps + 1
        o1 = o2 = wind = None
        for i, s in enumerate(sigs):
            if s is None:
                continue
            j = s.rows(int(k[i]))
            if s.dist is not None:
                if o1 is None:
                    o1, o2 = np.zeros((n1, 3, self.n)), np.zeros((n1, 3, self.n))
                assert o2 is not None
                r0 = j * (n1 - 1)
                o1[:, :, i] = s.o1[r0:r0 + n1]
                o2[:, :, i] = s.o2[r0:r0 + n1]
            if s.wind is not None:
                if wind is None:
                    wind = np.zeros((3, self.n))
                wind[:, i] = s.wind_W[j]
        return o1, o2, wind

    def _drag_wrench(self, wind: Array) -> tuple[Array, Array]:
        """(F (3, n), M (3, n)) of :func:`fwa_mj.plants.reduced.drag.drag_wrench_B` per copy."""
        x = self._x
        R = _rotmat(x[6], x[7], x[8], x[9])  # (3, 3, n)
        rel = wind - x[3:6]
        u = np.einsum("jin,jn->in", R, rel)  # R^T (w - v)
        D, C, E, K = self._drag
        w = D @ u + C @ (u * u) + E @ (u * u * u) + K * (u[0] * u[2])
        return w[0:3], w[3:6]

    def step(self, k: NDArray[np.int64], F_B: Array, M_B: Array,
             active: NDArray[np.bool_] | None = None) -> None:
        """Fly one control period of every copy, copy i from t = k[i] control periods, with
        the command F_B, M_B (n, 3) (clipped to the limits; a NaN stays NaN and makes the
        state non-finite, which `finite` reports). active (n,) bool: only these copies fly;
        the others keep their state and last applied wrench (None: all fly)."""
        F = np.clip(np.asarray(F_B, dtype=np.float64).T, -self._F_lim, self._F_lim)
        M = np.clip(np.asarray(M_B, dtype=np.float64).T, -self._M_lim, self._M_lim)
        held = None if active is None or active.all() else ~np.asarray(active, dtype=bool)
        if held is not None:
            kept = (self._x[:, held].copy(), self._F_act[:, held], self._M_act[:, held],
                    self.finite[held])
            F[:, held] = 0.0  # whatever the caller sent them
            M[:, held] = 0.0
        self._F_act, self._M_act = F, M
        self._integrate(k, F, M)
        if held is not None:
            self._x[:, held], self._F_act[:, held], self._M_act[:, held] = kept[:3]
            self.finite[held] = kept[3]

    def _integrate(self, k: NDArray[np.int64], F: Array, M: Array) -> None:
        """The RK4 sub-steps of one period for the clipped command F, M (3, n)."""
        o1, o2, wind = self._inputs(np.asarray(k))
        if wind is not None:
            # only copies whose scenario has wind feel the drag: the single plant applies it
            # only with a wind section, even for a still-air copy's own motion
            F_d, M_d = self._drag_wrench(wind)
            F = np.where(self._windy, F + F_d, F)
            M = np.where(self._windy, M + M_d, M)
        x, h = self._x, self._h
        none = (None, None, None)
        for s in range(self.substeps):
            j = 2 * s
            a0, a1, a2 = none if o1 is None else (o1[j], o1[j + 1], o1[j + 2])
            b0, b1, b2 = none if o2 is None else (o2[j], o2[j + 1], o2[j + 2])
            k1 = self._deriv(x, F, M, a0, b0)
            k2 = self._deriv(x + 0.5 * h * k1, F, M, a1, b1)
            k3 = self._deriv(x + 0.5 * h * k2, F, M, a1, b1)
            k4 = self._deriv(x + h * k3, F, M, a2, b2)
            x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            nq = np.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
            x[6:10] /= np.where(nq > 0.0, nq, np.nan)  # blown up: NaN, as _deriv's
        self.finite = np.all(np.isfinite(x), axis=0)

    def _deriv(self, x: Array, F: Array, M: Array, o1: Array | None,
               o2: Array | None) -> Array:
        """x' (13, n): the single plant's ``_deriv`` over the batch, operation for operation
        (o1, o2 (3, n), None where no copy has a disturbance: the single plant adds zeros)."""
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        p, q, r = x[10], x[11], x[12]
        n2 = qw * qw + qx * qx + qy * qy + qz * qz
        s = 2.0 / np.where(n2 > 0.0, n2, np.nan)  # a zero quaternion gives NaN, no warning
        r00 = 1 - s * (qy * qy + qz * qz)
        r01 = s * (qx * qy - qw * qz)
        r02 = s * (qx * qz + qw * qy)
        r10 = s * (qx * qy + qw * qz)
        r11 = 1 - s * (qx * qx + qz * qz)
        r12 = s * (qy * qz - qw * qx)
        r20 = s * (qx * qz - qw * qy)
        r21 = s * (qy * qz + qw * qx)
        r22 = 1 - s * (qx * qx + qy * qy)
        m = self._m
        fx, fy, fz = F[0] / m, F[1] / m, F[2] / m
        body = self._o1_body
        if o1 is not None and body.any():  # 0 * o1 adds a zero where o1 is in W: exact
            fx = fx + body * o1[0]
            fy = fy + body * o1[1]
            fz = fz + body * o1[2]
        out = np.empty_like(x)
        out[0:3] = x[3:6]
        out[3] = r00 * fx + r01 * fy + r02 * fz
        out[4] = r10 * fx + r11 * fy + r12 * fz
        out[5] = r20 * fx + r21 * fy + r22 * fz - self._g
        if o1 is not None and not body.all():
            world = ~body
            out[3] += world * o1[0]
            out[4] += world * o1[1]
            out[5] += world * o1[2]
        out[6] = 0.5 * (-qx * p - qy * q - qz * r)
        out[7] = 0.5 * (qw * p + qy * r - qz * q)
        out[8] = 0.5 * (qw * q - qx * r + qz * p)
        out[9] = 0.5 * (qw * r + qx * q - qy * p)
        Ix, Iy, Iz = self._I
        out[10] = (M[0] - (Iz - Iy) * q * r) / Ix
        out[11] = (M[1] - (Ix - Iz) * r * p) / Iy
        out[12] = (M[2] - (Iy - Ix) * p * q) / Iz
        if o2 is not None:
            out[10:13] += o2
        return out


def _rotmat(w: Array, x: Array, y: Array, z: Array) -> Array:
    """(3, 3, n) R_WB of unit quaternions given by component (n,) each
    (:func:`fwa_mj.rotations.quat_to_rotmat` over a batch)."""
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quat_to_euler_batch(q: Array) -> Array:
    """(n, 3) Z-Y-X Euler angles of (n, 4) unit quaternions wxyz
    (:func:`fwa_mj.rotations.quat_to_euler` over a batch; pitch clipped to [-pi/2, pi/2])."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    sinp = np.clip(2.0 * (w * y - z * x), -1.0, 1.0)
    return np.stack([np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
                     np.arcsin(sinp),
                     np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))], axis=1)

