"""The article's reduced 6-DOF rigid-body plant (docs/design.md §3; article Eqs. 1-3, 9-11).

    m p_W'' = R_WB F_B - m g e_z + m o1          (o1 in W, or in B when configured)
    I omega_B' = M_B - omega_B x (I omega_B) + I o2

State x = [p_W (3), v_W (3), q_WB (4, wxyz), omega_B (3)], integrated with classical RK4 at
`substeps` sub-steps per control period, inputs held (zero-order hold) over the period. The
disturbances are evaluated at each RK4 stage time, so a sinusoidal o1 is integrated to RK4
accuracy, not sampled. The attitude is a unit quaternion, renormalised after each sub-step: the
article's Euler kinematics (Eq. 8) are singular at pitch ±90°, which a tumbling body reaches.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj._jit import clip3, jit, vec3
from fwa_mj.config import AircraftConfig, LimitsConfig
from fwa_mj.imu import ImuSamples
from fwa_mj.plants.base import PlantBase, PlantState, stroke_angle
from fwa_mj.rotations import quat_to_rotmat, vector_to_body

Array = NDArray[np.float64]

#: o(t_array) -> (o1 (n, 3) m/s^2, o2 (n, 3) rad/s^2), vectorised over times
DisturbanceFn = Callable[[Array], tuple[Array, Array]]


@jit
def _deriv(x: Array, F_B: Array, M_B: Array, o1: Array, o2: Array, o1_body: bool, m: float,
           g: float, Ix: float, Iy: float, Iz: float, out: Array) -> None:
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    p, q, r = x[10], x[11], x[12]
    # R_WB from the quaternion (need not be exactly unit inside an RK4 stage: normalise)
    n2 = qw * qw + qx * qx + qy * qy + qz * qz
    # a state blown up to a zero quaternion gives NaN, which the period's finite check
    # reports, instead of raising ZeroDivisionError (Python and numba both would)
    s = 2.0 / n2 if n2 > 0.0 else math.nan
    r00 = 1 - s * (qy * qy + qz * qz)
    r01 = s * (qx * qy - qw * qz)
    r02 = s * (qx * qz + qw * qy)
    r10 = s * (qx * qy + qw * qz)
    r11 = 1 - s * (qx * qx + qz * qz)
    r12 = s * (qy * qz - qw * qx)
    r20 = s * (qx * qz - qw * qy)
    r21 = s * (qy * qz + qw * qx)
    r22 = 1 - s * (qx * qx + qy * qy)
    fx, fy, fz = F_B[0] / m, F_B[1] / m, F_B[2] / m
    if o1_body:
        fx += o1[0]
        fy += o1[1]
        fz += o1[2]
    ax = r00 * fx + r01 * fy + r02 * fz
    ay = r10 * fx + r11 * fy + r12 * fz
    az = r20 * fx + r21 * fy + r22 * fz - g
    if not o1_body:
        ax += o1[0]
        ay += o1[1]
        az += o1[2]
    out[0] = x[3]
    out[1] = x[4]
    out[2] = x[5]
    out[3] = ax
    out[4] = ay
    out[5] = az
    # q' = 0.5 q ⊗ (0, omega_B)
    out[6] = 0.5 * (-qx * p - qy * q - qz * r)
    out[7] = 0.5 * (qw * p + qy * r - qz * q)
    out[8] = 0.5 * (qw * q - qx * r + qz * p)
    out[9] = 0.5 * (qw * r + qx * q - qy * p)
    # Euler's equations, principal axes (article Eq. 9/11 rotational rows)
    out[10] = (M_B[0] - (Iz - Iy) * q * r) / Ix + o2[0]
    out[11] = (M_B[1] - (Ix - Iz) * r * p) / Iy + o2[1]
    out[12] = (M_B[2] - (Iy - Ix) * p * q) / Iz + o2[2]


@jit
def rk4_substeps(x: Array, F_B: Array, M_B: Array, o1: Array, o2: Array, o1_body: bool,
                 m: float, g: float, Ix: float, Iy: float, Iz: float, h: float,
                 n: int) -> None:
    """Advance x (13,) in place by n RK4 steps of h with inputs held.

    o1, o2: (2 n + 1, 3) disturbances at the half-step times t0 + k h / 2.
    """
    k1 = np.empty(13)
    k2 = np.empty(13)
    k3 = np.empty(13)
    k4 = np.empty(13)
    xt = np.empty(13)
    for i in range(n):
        j = 2 * i
        _deriv(x, F_B, M_B, o1[j], o2[j], o1_body, m, g, Ix, Iy, Iz, k1)
        for c in range(13):
            xt[c] = x[c] + 0.5 * h * k1[c]
        _deriv(xt, F_B, M_B, o1[j + 1], o2[j + 1], o1_body, m, g, Ix, Iy, Iz, k2)
        for c in range(13):
            xt[c] = x[c] + 0.5 * h * k2[c]
        _deriv(xt, F_B, M_B, o1[j + 1], o2[j + 1], o1_body, m, g, Ix, Iy, Iz, k3)
        for c in range(13):
            xt[c] = x[c] + h * k3[c]
        _deriv(xt, F_B, M_B, o1[j + 2], o2[j + 2], o1_body, m, g, Ix, Iy, Iz, k4)
        for c in range(13):
            x[c] += h / 6.0 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c])
        nq = np.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
        if nq > 0.0:
            for c in range(6, 10):
                x[c] /= nq
        else:  # blown up (see _deriv)
            for c in range(6, 10):
                x[c] = math.nan


@jit
def step_period(x: Array, F_B: Array, M_B: Array, F_lim: Array, M_lim: Array, F_act: Array,
                M_act: Array, o1: Array, o2: Array, j0: int, prm: Array, o1_body: bool,
                n: int) -> bool:
    """One control period without lag, IMU or wind, in one call: the command clipped to the
    limits per body axis (np.clip's arithmetic; a NaN stays NaN) into F_act, M_act (3,), then
    :func:`rk4_substeps` over rows j0..j0 + 2 n of the disturbance tables o1, o2 (m, 3).
    prm (6,): m kg, g m/s^2, Ix, Iy, Iz kg m^2, the sub-step h s. Returns whether x is finite.
    """
    clip3(F_B, F_lim, F_act)
    clip3(M_B, M_lim, M_act)
    rk4_substeps(x, F_act, M_act, o1[j0:j0 + 2 * n + 1], o2[j0:j0 + 2 * n + 1], o1_body,
                 prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], n)
    for c in range(13):
        if not math.isfinite(x[c]):
            return False
    return True


def _table(o: Any, n: int) -> Array:
    """A disturbance table as the period kernel reads it: (n, 3) C-contiguous float64 (the
    same numbers; a copy only if it was not one)."""
    a = np.ascontiguousarray(o, dtype=np.float64)
    if a.shape != (n, 3):
        raise ValueError(f"the disturbance gave an array of shape {a.shape} for {n} times, "
                         f"expected ({n}, 3)")
    return a


class ReducedPlant(PlantBase):
    """The article's rigid-body model as a :class:`~fwa_mj.plants.base.Plant`.

    Actuator limits clip the commanded wrench per body axis (so saturation shows here too);
    an optional first-order lag (LimitsConfig.lag_s) filters it, discretised exactly per
    sub-step. disturbance(t_array) gives o1 (frame per `o1_body`) and o2 (body frame).
    drawn_stroke: keyword arguments of :func:`fwa_mj.plants.base.stroke_angle`; this plant has
    no wings, but its history then carries the stroke angle the wing schedule gives at each
    period, so a recording can draw them flapping (None: no such history).
    imu_rate_hz: sample the IMU's true gyro rate and specific force at this rate (a whole
    number of sub-steps per sample; None: no IMU). The specific force is
    f_B = R_WB^T (a_W + g e_z) = F_B / m + R_WB^T o1 (o1 in W), exact at each sample: the
    wrench is held over the sub-step (docs/design.md §13).
    wind: a :class:`fwa_mj.wind.WindModel`; the aircraft then feels the quasi-steady wind
    wrench D u_B + C u_B^2 + E u_B^3 + K u_x u_z (per axis), u_B = R_WB^T (w_W - v_W), of
    :mod:`fwa_mj.plants.reduced.drag` (drag: a DragModel, default the coefficients derived
    from the flying MuJoCo model), evaluated at the period's start and held over it like the
    command (its time constant m / D, 0.3 s and more, is far above the period). The drag is
    not an actuator force: applied() leaves it out.
    """

    def __init__(self, aircraft: AircraftConfig, limits: LimitsConfig, control_period_s: float,
                 substeps: int = 10, disturbance: DisturbanceFn | None = None,
                 o1_body: bool = False, *, drawn_stroke: dict[str, Any] | None = None,
                 imu_rate_hz: float | None = None, wind: Any = None,
                 drag: Any = None):
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        if not control_period_s > 0:
            raise ValueError(f"control_period_s must be > 0, got {control_period_s}")
        self.control_period_s = float(control_period_s)
        self.substeps = int(substeps)
        self._m = aircraft.mass_kg
        self._g = aircraft.gravity_mps2
        self._I = tuple(float(v) for v in aircraft.inertia_kgm2)
        self._F_lim = np.asarray(limits.force_N, dtype=float)
        self._M_lim = np.asarray(limits.moment_Nm, dtype=float)
        self._lag_s = float(limits.lag_s)
        self._disturbance = disturbance
        self._o1_body = bool(o1_body)
        h = self.control_period_s / self.substeps
        self._h = h
        self._prm = np.array([self._m, self._g, *self._I, h])
        self._finite: bool | None = None  # the state's finiteness after step_period
        self._stage_offsets = np.arange(2 * self.substeps + 1) * (h / 2.0)
        self._zeros = np.zeros((2 * self.substeps + 1, 3))
        self._chunk: tuple[Array, Array] | None = None
        self._chunk_t0 = 0.0
        self._x = np.zeros(13)
        self._x[6] = 1.0
        self._F_act = np.zeros(3)
        self._M_act = np.zeros(3)
        self._F_avg = np.zeros(3)
        self._M_avg = np.zeros(3)
        self._drawn_stroke = drawn_stroke
        self._wind = wind
        if wind is not None:
            from fwa_mj.plants.reduced.drag import DRAG

            self._drag = (drag if drag is not None else DRAG).arrays()
        self._F_drag = np.zeros(3)
        self._M_drag = np.zeros(3)
        self._wind_now = np.zeros(3)
        self._log_wind: list[Array] = []
        self._imu_every = 0  # sub-steps per IMU sample (0: no IMU)
        self._imu: ImuSamples | None = None
        if imu_rate_hz is not None:
            every = 1.0 / (imu_rate_hz * h)
            if abs(every - round(every)) > 1e-9 * every or round(every) < 1:
                raise ValueError(f"an IMU at {imu_rate_hz:g} Hz needs a whole number of RK4 "
                                 f"sub-steps ({h:g} s) per sample, got {every:.6g}")
            self._imu_every = int(round(every))

    def reset(self, state: PlantState) -> None:
        self._x[0:3] = state.p_W
        self._x[3:6] = state.v_W
        self._x[6:10] = state.q_WB / np.linalg.norm(state.q_WB)
        self._x[10:13] = state.omega_B
        self._F_act[:] = 0.0
        self._M_act[:] = 0.0
        self._F_avg = np.zeros(3)
        self._M_avg = np.zeros(3)
        self._log_wind = []
        self._finite = None

    def step(self, t: float, F_B: Array, M_B: Array) -> None:
        if self._lag_s <= 0.0 and not self._imu_every and self._wind is None:
            # the common case in one compiled call: the same arithmetic as below
            if self._disturbance is not None:
                o1, o2, j0 = self._disturbance_rows(t)
            else:
                o1, o2, j0 = self._zeros, self._zeros, 0
            args = (self._x, vec3(F_B), vec3(M_B), self._F_lim, self._M_lim, self._F_act,
                    self._M_act, o1, o2, j0, self._prm, self._o1_body, self.substeps)
            self._finite = step_period(*args)
            return
        self._finite = None
        F_cmd = np.clip(F_B, -self._F_lim, self._F_lim)
        M_cmd = np.clip(M_B, -self._M_lim, self._M_lim)
        if self._disturbance is not None:
            o1, o2 = self._disturbance_at(t)
        else:
            o1 = o2 = self._zeros
        m, g, (Ix, Iy, Iz) = self._m, self._g, self._I
        if self._wind is not None:
            from fwa_mj.plants.reduced.drag import drag_wrench_B

            x = self._x
            self._wind_now = self._wind.at(t, x[0:3], x[3:6])
            self._F_drag, self._M_drag = drag_wrench_B(quat_to_rotmat(x[6:10]), x[3:6],
                                                       self._wind_now, self._drag)
            self._log_wind.append(self._wind_now.copy())
        if self._imu_every or self._wind is not None:
            self._step_sampled(t, F_cmd, M_cmd, o1, o2)
            return
        if self._lag_s <= 0.0:
            self._F_act[:] = F_cmd
            self._M_act[:] = M_cmd
            rk4_substeps(self._x, F_cmd, M_cmd, o1, o2, self._o1_body, m, g, Ix, Iy, Iz,
                         self._h, self.substeps)
            return
        # First-order lag, exact per sub-step; the wrench is held within each sub-step.
        a = float(np.exp(-self._h / self._lag_s))
        F_sum = np.zeros(3)
        M_sum = np.zeros(3)
        for i in range(self.substeps):
            self._F_act[:] = a * self._F_act + (1 - a) * F_cmd
            self._M_act[:] = a * self._M_act + (1 - a) * M_cmd
            rk4_substeps(self._x, self._F_act, self._M_act, o1[2 * i:2 * i + 3],
                         o2[2 * i:2 * i + 3], self._o1_body, m, g, Ix, Iy, Iz, self._h, 1)
            F_sum += self._F_act
            M_sum += self._M_act
        self._F_avg = F_sum / self.substeps
        self._M_avg = M_sum / self.substeps

    def _step_sampled(self, t: float, F_cmd: Array, M_cmd: Array, o1: Array,
                      o2: Array) -> None:
        """One period sub-step by sub-step, sampling the IMU's truth at the start of every
        `_imu_every`-th sub-step (if there is an IMU) and adding the wind drag (if there is
        wind); the same arithmetic as :meth:`step` otherwise."""
        m, g, (Ix, Iy, Iz) = self._m, self._g, self._I
        lag = self._lag_s > 0.0
        a = float(np.exp(-self._h / self._lag_s)) if lag else 0.0
        every = self._imu_every or self.substeps + 1  # no IMU: never sampled
        n_s = self.substeps // every if self._imu_every else 0
        ts_, gyro, accel = np.empty(n_s), np.empty((n_s, 3)), np.empty((n_s, 3))
        drag, drag_M = self._F_drag, self._M_drag
        F_sum, M_sum = np.zeros(3), np.zeros(3)
        if not lag:
            self._F_act[:] = F_cmd
            self._M_act[:] = M_cmd
        for i in range(self.substeps):
            if lag:
                self._F_act[:] = a * self._F_act + (1 - a) * F_cmd
                self._M_act[:] = a * self._M_act + (1 - a) * M_cmd
            F_total = self._F_act + drag
            M_total = self._M_act + drag_M
            if self._imu_every and i % every == 0:
                j = i // every
                ts_[j] = t + i * self._h
                gyro[j] = self._x[10:13]
                o1_i = o1[2 * i]
                accel[j] = F_total / m + (o1_i if self._o1_body
                                          else quat_to_rotmat(self._x[6:10]).T @ o1_i)
            rk4_substeps(self._x, F_total, M_total, o1[2 * i:2 * i + 3],
                         o2[2 * i:2 * i + 3], self._o1_body, m, g, Ix, Iy, Iz, self._h, 1)
            F_sum += self._F_act
            M_sum += self._M_act
        if lag:
            self._F_avg = F_sum / self.substeps
            self._M_avg = M_sum / self.substeps
        else:
            self._F_avg, self._M_avg = self._F_act.copy(), self._M_act.copy()
        if self._imu_every:
            self._imu = ImuSamples(ts_, gyro, accel)

    def imu_samples(self) -> ImuSamples | None:
        """The IMU's true samples of the last period (None without an IMU)."""
        return self._imu

    def air_velocity_B(self, t: float, state: PlantState) -> Array:
        """(3,) the wind (the ``wind:`` section, the same field the drag feels) minus the
        body's velocity, body frame, m/s; still air without wind."""
        if self._wind is None:
            return vector_to_body(state.q_WB, -state.v_W)
        w = self._wind.at(t, state.p_W, state.v_W)
        return vector_to_body(state.q_WB, np.asarray(w, dtype=float) - state.v_W)

    _CHUNK = 200  # control periods of disturbance evaluated at once (one numpy call each)

    def _disturbance_at(self, t: float) -> tuple[Array, Array]:
        """o1, o2 at this period's 2 n + 1 RK4 stage times, from a table filled in chunks."""
        o1, o2, j0 = self._disturbance_rows(t)
        n1 = 2 * self.substeps + 1
        return o1[j0:j0 + n1], o2[j0:j0 + n1]

    def _disturbance_rows(self, t: float) -> tuple[Array, Array, int]:
        """The chunk's tables o1, o2 (m, 3) and the row of this period's first stage time."""
        ts, n2 = self.control_period_s, 2 * self.substeps
        j = round((t - self._chunk_t0) / ts) if self._chunk is not None else -1
        if not 0 <= j < self._CHUNK or abs(t - self._chunk_t0 - j * ts) > 1e-9 * ts:
            assert self._disturbance is not None
            self._chunk_t0, j = t, 0
            grid = t + np.arange(self._CHUNK * n2 + 1, dtype=np.float64) * (self._h / 2.0)
            o1, o2 = self._disturbance(grid)
            self._chunk = (_table(o1, grid.size), _table(o2, grid.size))
        o1, o2 = self._chunk  # type: ignore[misc]  # filled above
        return o1, o2, j * n2

    def state(self) -> PlantState:
        x = self._x.copy()  # one copy, four views of it
        return PlantState(x[0:3], x[3:6], x[6:10], x[10:13])

    def applied(self) -> tuple[Array, Array]:
        if self._lag_s > 0.0 or self._imu_every or self._wind is not None:
            return self._F_avg.copy(), self._M_avg.copy()
        return self._F_act.copy(), self._M_act.copy()

    def warnings(self) -> str | None:
        if self._finite is True:
            return None
        if self._finite is False or not np.all(np.isfinite(self._x)):
            return "non-finite state"
        return None

    def history(self, n: int) -> dict[str, Any]:
        """stroke_angle_rad (n,): the wing schedule at t_k, for drawing (see drawn_stroke);
        wind_W (n, 3) m/s: the wind at t_k (only with wind; NaN at the rows of a run stopped
        before it flew them, as the state history has them)."""
        out: dict[str, Any] = {}
        if self._wind is not None:
            wind = np.full((n, 3), np.nan)
            got = np.array(self._log_wind[:n]).reshape(-1, 3)
            wind[:got.shape[0]] = got
            out["wind_W"] = wind
        if self._drawn_stroke is None:
            return out
        t = np.arange(n, dtype=np.float64) * self.control_period_s
        return {**out, "stroke_angle_rad": stroke_angle(t, **self._drawn_stroke)}

