"""``estimator.kind: kf``: Mahony attitude (:mod:`fwa_mj.estimators.attitude`) and a linear
Kalman filter for position, velocity and accelerometer bias, driven by the IMU and corrected
by motion capture, GNSS and the barometer with their latency (docs/design.md §13).

State x = [p_W (3), v_W (3), b_B (3)], propagated at every IMU sample with the specific force
f_B rotated by the attitude estimate R (taken as a known input, so the filter stays linear)::

    a_W = R (f_B - b_B) - g e_z,  p += v dt + a_W dt^2 / 2,  v += a_W dt,  b += K w dt^(1/2)

Q from the acceleration noise density q (white acceleration: q^2 [dt^3/3, dt^2/2; dt^2/2, dt]
per axis) and the bias walk K. A fix taken at t_m arrives latency later: the filter goes back
to its prior at t_m (it keeps a short history of priors and IMU inputs), fuses the fix with
any fix already fused after t_m, and re-propagates to now (the delayed-measurement update by
re-propagation). Every fix's normalised innovation squared (NIS) is kept for the NIS test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.control.base import Measurement
from fwa_mj.estimators.base import EstimatorBase
from fwa_mj.estimators.common import attitude_step, make_attitude_filter, needs_position
from fwa_mj.estimators.metrics import metrics
from fwa_mj.registry import EstimatorComponent, register_estimator
from fwa_mj.rotations import euler_to_quat
from fwa_mj.schema import num, section

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.control.base import ControllerContext
    from fwa_mj.sensors import Fix, SensorReading

Array = NDArray[np.float64]

__all__ = ["KfConfig", "KfSettings", "PositionKf", "KalmanEstimator"]


@dataclass(frozen=True)
class KfConfig:
    """The position Kalman filter's tuning (docs/design.md §13)."""

    accel_noise_mps2_rthz: float = num(
        0.02, "process noise density of the acceleration: the accelerometer's noise plus what "
        "attitude errors put into R f_B", "m/s^2/sqrt(Hz)", lo=0, lo_open=True)
    bias_walk_mps3_rthz: float | None = num(
        None, "accelerometer bias walk; null: the IMU's sensors.imu.accel.bias_walk_mps3_rthz",
        "m/s^3/sqrt(Hz)", lo=0, nullable=True)
    initial_position_sigma_m: float = num(0.05, "prior sigma of the initial position", "m",
                                          lo=0, lo_open=True)
    initial_velocity_sigma_mps: float = num(0.05, "prior sigma of the initial velocity",
                                            "m/s", lo=0, lo_open=True)
    initial_bias_sigma_mps2: float | None = num(
        None, "prior sigma of the accelerometer bias; null: the IMU's turn-on bias sigma",
        "m/s^2", lo=0, lo_open=True, nullable=True)
    history_s: float = num(0.5, "how far back a late fix can be fused (longer: dropped)", "s",
                           lo=0, hi=10)


@dataclass(frozen=True)
class KfSettings:
    """The keys the Kalman filter owns under ``estimator:``."""

    kf: KfConfig = section(KfConfig, "position Kalman filter")


class PositionKf:
    """The 9-state filter on a fixed sample grid of dt_s (sample i at time i dt_s)."""

    def __init__(self, *, dt_s: float, gravity_mps2: float, accel_noise: float,
                 bias_walk: float, history_samples: int):
        self.dt = float(dt_s)
        self.g = float(gravity_mps2)
        dt = self.dt
        q2, k2 = accel_noise ** 2, bias_walk ** 2
        Q = np.zeros((9, 9))
        for a in range(3):
            Q[a, a] = q2 * dt ** 3 / 3.0
            Q[a, 3 + a] = Q[3 + a, a] = q2 * dt ** 2 / 2.0
            Q[3 + a, 3 + a] = q2 * dt
            Q[6 + a, 6 + a] = k2 * dt
        self.Q = Q
        self.x = np.zeros(9)
        self.P = np.eye(9)
        self.i = 0  # the state is at time i dt
        self.h_max = int(history_samples)
        self._base = 0  # index of _priors[0]
        self._priors: list[tuple[Array, Array]] = []  # prior (x, P) at index base + j
        self._inputs: list[tuple[Array, Array]] = []  # (f_B, R_WB) of sample base + j
        self._fused: list[tuple[int, Fix]] = []
        self.nis: list[tuple[str, float, float, Array]] = []  # source, t, NIS, whitened
        self.dropped = 0
        self.z0 = 0.0  # the barometer's reference height

    def reset(self, p_W: Array, v_W: Array, sigma_p: float, sigma_v: float,
              sigma_b: float) -> None:
        self.x = np.concatenate([p_W, v_W, np.zeros(3)]).astype(float)
        self.P = np.diag([sigma_p ** 2] * 3 + [sigma_v ** 2] * 3 + [sigma_b ** 2] * 3)
        self.i, self._base = 0, 0
        self._priors = [(self.x.copy(), self.P.copy())]
        self._inputs, self._fused, self.nis = [], [], []
        self.dropped = 0
        self.z0 = float(p_W[2])

    def _propagate(self, f_B: Array, R: Array) -> None:
        dt = self.dt
        x = self.x
        a = R @ (f_B - x[6:9])
        a[2] -= self.g
        x[0:3] += x[3:6] * dt + 0.5 * dt * dt * a
        x[3:6] += a * dt
        F = np.eye(9)
        F[0:3, 3:6] = dt * np.eye(3)
        F[0:3, 6:9] = -0.5 * dt * dt * R
        F[3:6, 6:9] = -dt * R
        self.P = F @ self.P @ F.T + self.Q

    def predict(self, f_B: Array, R: Array) -> None:
        """Propagate one sample and keep its input and the next prior."""
        self._inputs.append((np.asarray(f_B, float).copy(), np.asarray(R, float).copy()))
        self._propagate(f_B, R)
        self.i += 1
        self._priors.append((self.x.copy(), self.P.copy()))
        extra = len(self._priors) - (self.h_max + 1)
        if extra > 0:
            del self._priors[:extra]
            del self._inputs[:extra]
            self._base += extra
            self._fused = [(j, f) for j, f in self._fused if j >= self._base]

    def _fuse(self, fix: Fix, record: bool) -> None:
        if fix.source == "barometer":
            H = np.zeros((1, 9))
            H[0, 2] = 1.0
            z = fix.value + self.z0  # height above the start -> p_z
        else:
            H = np.zeros((3, 9))
            H[:, 0:3] = np.eye(3)
            z = fix.value
        Rm = np.diag(np.maximum(fix.sigma, 1e-9) ** 2)
        nu = z - H @ self.x
        S = H @ self.P @ H.T + Rm
        L = np.linalg.cholesky(S)
        white = np.linalg.solve(L, nu)
        if record:
            self.nis.append((fix.source, fix.t, float(white @ white), white))
        K = np.linalg.solve(S, H @ self.P).T
        self.x = self.x + K @ nu
        IKH = np.eye(9) - K @ H
        self.P = IKH @ self.P @ IKH.T + K @ Rm @ K.T  # Joseph form

    def correct(self, fix: Fix) -> None:
        """Fuse a fix taken at fix.t (on the sample grid), going back if it is late."""
        im = int(round(fix.t / self.dt))
        if im > self.i:
            raise ValueError(f"a fix from the future (t = {fix.t:g} s, now {self.i * self.dt:g})")
        if im < self._base:
            self.dropped += 1
            return
        if im == self.i:
            self._fuse(fix, True)
            self._fused.append((im, fix))
            return
        x, P = self._priors[im - self._base]
        self.x, self.P = x.copy(), P.copy()
        earlier = [f for j, f in self._fused if j == im]
        for f in earlier:
            self._fuse(f, False)
        self._fuse(fix, True)
        self._fused.append((im, fix))
        for j in range(im, self.i):
            f_B, R = self._inputs[j - self._base]
            self._propagate(f_B, R)
            self._priors[j + 1 - self._base] = (self.x.copy(), self.P.copy())
            for jj, f in self._fused:
                if jj == j + 1:
                    self._fuse(f, False)


class KalmanEstimator(EstimatorBase):
    def __init__(self, sc: Scenario):
        imu = sc.sensors.imu
        cfg: KfConfig = sc.estimator.kf
        self.cfg = cfg
        self.imu_cfg = imu
        self.dt_s = 1.0 / imu.rate_hz
        self.attitude = make_attitude_filter(sc)
        walk = (cfg.bias_walk_mps3_rthz if cfg.bias_walk_mps3_rthz is not None
                else imu.accel.bias_walk_mps3_rthz)
        self.kf = PositionKf(dt_s=self.dt_s, gravity_mps2=sc.aircraft.gravity_mps2,
                             accel_noise=cfg.accel_noise_mps2_rthz, bias_walk=walk,
                             history_samples=int(math.ceil(cfg.history_s / self.dt_s)))
        self._v: list[Array] = []
        self._b: list[Array] = []

    def reset(self, reading: SensorReading) -> None:
        """Aligned at the start (a pre-flight alignment): the chain's attitude, position and
        velocity, with the configured prior sigmas."""
        c, cfg = reading.chain, self.cfg
        e = c.euler
        self.attitude.reset(euler_to_quat(float(e[0]), float(e[1]), float(e[2])))
        self.attitude.omega = np.asarray(c.omega_B, dtype=float).copy()
        sb = (cfg.initial_bias_sigma_mps2 if cfg.initial_bias_sigma_mps2 is not None
              else max(self.imu_cfg.accel.turn_on_bias_mps2, 1e-6))
        self.kf.reset(np.asarray(c.p_W, float), np.asarray(c.v_W, float),
                      cfg.initial_position_sigma_m, cfg.initial_velocity_sigma_mps, sb)
        self._v, self._b = [], []

    def update(self, t: float, reading: SensorReading) -> Measurement:
        Rs = attitude_step(self.attitude, self.dt_s, reading)
        if Rs is not None and reading.imu is not None:
            for f_B, R in zip(reading.imu.accel_B, Rs, strict=True):
                self.kf.predict(f_B, R)
        for fix in reading.fixes:
            self.kf.correct(fix)
        x = self.kf.x
        self._v.append(x[3:6].copy())
        self._b.append(x[6:9].copy())
        c = reading.chain
        return Measurement(t, x[0:3].copy(), x[3:6].copy(), self.attitude.euler,
                           self.attitude.omega.copy(), c.applied_F_B, c.applied_M_B)

    def history(self, n: int) -> dict[str, Any]:
        """accel_bias_estimate_B (n, 3) m/s^2; kf_whitened: {source: (fix times (m,),
        whitened innovations (m, dof))}, each fix's innovation nu through S = L L^T as
        L^-1 nu (its squared norm is the NIS); kf_dropped: fixes too late to fuse."""
        white: dict[str, tuple[list[float], list[Array]]] = {}
        for src, t, _, w in self.kf.nis:
            ts, ws = white.setdefault(src, ([], []))
            ts.append(t)
            ws.append(w)
        return {"accel_bias_estimate_B": np.array(self._b[:n]).reshape(-1, 3),
                "kf_whitened": {s: (np.array(ts), np.array(ws))
                                for s, (ts, ws) in white.items()},
                "kf_dropped": self.kf.dropped}


def build(sc: Scenario, ctx: ControllerContext) -> KalmanEstimator:
    return KalmanEstimator(sc)


register_estimator(EstimatorComponent(
    name="kf", doc="Mahony attitude plus a linear Kalman filter for position, velocity and "
    "accelerometer bias with delayed position fixes", settings=KfSettings, build=build,
    checks=needs_position, metrics=metrics))
