"""``estimator.kind: kf``: Mahony attitude (:mod:`fwa_mj.estimators.attitude`) and a linear
Kalman filter for position, velocity, accelerometer bias and the attitude filter's tilt error,
driven by the IMU and corrected by motion capture, GNSS and the barometer with their latency
(docs/design.md §13).

State x = [p_W (3), v_W (3), b_B (3), th_W (3)], propagated at every IMU sample with the
specific force f_B rotated by the attitude estimate R (taken as a known input, so the filter
stays linear); th is the attitude estimate's small error in the world frame (R_true = (I +
[th x]) R), which rotates the specific force::

    a_W = R (f_B - b_B) + th x (R f_B) - g e_z,  p += v dt + a_W dt^2 / 2,  v += a_W dt,
    b += K w dt^(1/2),  th = exp(-dt / tau) th + w_th

Q from the acceleration noise density q (white acceleration: q^2 [dt^3/3, dt^2/2; dt^2/2, dt]
per axis), the bias walk K and the tilt error as a first-order Gauss-Markov process (sigma,
tau; Mahony's error relaxes with 1 / kp, so tau = 1 / kp by default): the attitude filter
reads a steady acceleration as tilt (a centripetal 0.25 m/s^2 is 1.5 deg), an error that is
neither white nor constant, and a white-q filter either trusts it (innovations too large and
correlated) or must inflate q. A fix taken at t_m arrives latency later: the filter goes back
to its prior at t_m (it keeps a short history of priors and IMU inputs), fuses the fix with
any fix already fused after t_m, and re-propagates to now (the delayed-measurement update by
re-propagation). Every fix's normalised innovation squared (NIS) is kept for the NIS test.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.control.base import Measurement
from fwa_mj.estimators._kernels import (
    N_STATE,
    kf_fuse,
    kf_predict_block,
    kf_repropagate,
)
from fwa_mj.estimators.base import EstimatorBase
from fwa_mj.estimators.common import attitude_step, make_attitude_filter, needs_position
from fwa_mj.estimators.metrics import ESTIMATION_DOC, metrics
from fwa_mj.estimators.settings import KfConfig, KfSettings
from fwa_mj.registry import EstimatorComponent, register_estimator
from fwa_mj.rotations import euler_to_quat, quat_to_rotmat

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.control.base import ControllerContext
    from fwa_mj.sensors import Fix, SensorReading

Array = NDArray[np.float64]

__all__ = ["KfConfig", "KfSettings", "PositionKf", "KalmanEstimator"]


class PositionKf:
    """The 12-state filter on a fixed sample grid of dt_s (sample i at time i dt_s).

    x = [p_W, v_W, b_B, th_W]; tilt_sigma_rad = 0 leaves th at zero with zero variance (the
    9-state filter). The kept priors and inputs live in ring buffers of history_samples + 1
    slots, and the per-sample arithmetic is compiled (:mod:`fwa_mj.estimators._kernels`).
    """

    def __init__(self, *, dt_s: float, gravity_mps2: float, accel_noise: float,
                 bias_walk: float, history_samples: int, tilt_sigma_rad: float = 0.0,
                 tilt_time_constant_s: float = 1.0):
        self.dt = float(dt_s)
        self.g = float(gravity_mps2)
        dt = self.dt
        q2, k2 = accel_noise ** 2, bias_walk ** 2
        self.phi = math.exp(-dt / tilt_time_constant_s) if tilt_sigma_rad > 0 else 1.0
        self.tilt_sigma = float(tilt_sigma_rad)
        Q = np.zeros((N_STATE, N_STATE))
        for a in range(3):
            Q[a, a] = q2 * dt ** 3 / 3.0
            Q[a, 3 + a] = Q[3 + a, a] = q2 * dt ** 2 / 2.0
            Q[3 + a, 3 + a] = q2 * dt
            Q[6 + a, 6 + a] = k2 * dt
            # first-order Gauss-Markov tilt error: stationary variance sigma^2
            Q[9 + a, 9 + a] = tilt_sigma_rad ** 2 * (1.0 - self.phi ** 2)
        self.Q = Q
        self.x = np.zeros(N_STATE)
        self.P = np.eye(N_STATE)
        self.i = 0  # the state is at time i dt
        self.h_max = int(history_samples)
        cap = self.h_max + 1
        self._rx = np.zeros((cap, N_STATE))         # prior x of sample j at slot j % cap
        self._rP = np.zeros((cap, N_STATE, N_STATE))
        self._rf = np.zeros((cap, 3))               # input f_B of sample j at slot j % cap
        self._rR = np.zeros((cap, 3, 3))
        self._F = np.zeros((N_STATE, N_STATE))
        self._T = np.zeros((N_STATE, N_STATE))
        self._fused: list[tuple[int, Fix]] = []
        self.nis: list[tuple[str, float, float, Array]] = []  # source, t, NIS, whitened
        self.dropped = 0
        self.z0 = 0.0  # the barometer's reference height
        self._pos_idx = np.array([0, 1, 2], dtype=np.int64)
        self._baro_idx = np.array([2], dtype=np.int64)
        self._ws = {m: (np.zeros((N_STATE, m)), np.zeros((N_STATE, m))) for m in (1, 3)}

    @property
    def _base(self) -> int:
        """The oldest sample whose prior is kept."""
        return max(0, self.i - self.h_max)

    def reset(self, p_W: Array, v_W: Array, sigma_p: float, sigma_v: float,
              sigma_b: float) -> None:
        self.x = np.concatenate([p_W, v_W, np.zeros(6)]).astype(float)
        self.P = np.diag([sigma_p ** 2] * 3 + [sigma_v ** 2] * 3 + [sigma_b ** 2] * 3
                         + [self.tilt_sigma ** 2] * 3)
        self.i = 0
        self._rx[0], self._rP[0] = self.x, self.P
        self._fused, self.nis = [], []
        self.dropped = 0
        self.z0 = float(p_W[2])

    def predict_many(self, f_B: Array, R: Array) -> None:
        """Propagate over the (n, 3) specific forces f_B with the (n, 3, 3) attitudes R,
        keeping each input and the next prior."""
        args = (self.x, self.P, self.Q, np.ascontiguousarray(f_B, dtype=float),
                np.ascontiguousarray(R, dtype=float), self.dt, self.g, self.phi,
                self._rx, self._rP, self._rf, self._rR, int(self.i), self._F, self._T)
        kf_predict_block(*args)
        self.i += f_B.shape[0]
        base = self._base
        if self._fused and self._fused[0][0] < base:
            self._fused = [(j, f) for j, f in self._fused if j >= base]

    def predict(self, f_B: Array, R: Array) -> None:
        """Propagate one sample and keep its input and the next prior."""
        self.predict_many(np.asarray(f_B, dtype=float).reshape(1, 3),
                          np.asarray(R, dtype=float).reshape(1, 3, 3))

    def _fuse(self, fix: Fix, record: bool) -> None:
        if fix.source == "barometer":
            idx = self._baro_idx
            z = np.asarray(fix.value, dtype=float) + self.z0  # height above the start -> p_z
        else:
            idx = self._pos_idx
            z = np.asarray(fix.value, dtype=float)
        r2 = np.maximum(np.asarray(fix.sigma, dtype=float), 1e-9) ** 2
        white = np.empty(idx.shape[0])
        PHt, K = self._ws[idx.shape[0]]
        args = (self.x, self.P, idx, np.ascontiguousarray(z), np.ascontiguousarray(r2), white,
                PHt, K, self._T)
        nis = kf_fuse(*args)
        if record:
            self.nis.append((fix.source, fix.t, float(nis), white))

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
        # back to the prior at im, fuse what was fused there and the fix, then forward again,
        # fusing the later fixes at their samples (kept priors are the pre-fusion ones)
        cap = self.h_max + 1
        self.x, self.P = self._rx[im % cap].copy(), self._rP[im % cap].copy()
        for j, f in self._fused:
            if j == im:
                self._fuse(f, False)
        self._fuse(fix, True)
        self._fused.append((im, fix))
        later = sorted({j for j, _ in self._fused if im < j < self.i})
        j0 = im
        for j in [*later, self.i]:
            args = (self.x, self.P, self.Q, self.dt, self.g, self.phi, self._rx, self._rP,
                    self._rf, self._rR, int(j0), int(j), self._F, self._T)
            kf_repropagate(*args)
            for jj, f in self._fused:
                if jj == j:
                    self._fuse(f, False)
            j0 = j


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
        tau = (cfg.tilt_time_constant_s if cfg.tilt_time_constant_s is not None
               else 1.0 / max(sc.estimator.attitude.kp_radps, 1e-3))
        self.kf = PositionKf(dt_s=self.dt_s, gravity_mps2=sc.aircraft.gravity_mps2,
                             accel_noise=cfg.accel_noise_mps2_rthz, bias_walk=walk,
                             history_samples=int(math.ceil(cfg.history_s / self.dt_s)),
                             tilt_sigma_rad=cfg.tilt_sigma_rad, tilt_time_constant_s=tau)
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
        v_B = quat_to_rotmat(self.attitude.q).T @ self.kf.x[3:6]  # for the centripetal option
        Rs = attitude_step(self.attitude, self.dt_s, reading, v_B)
        if Rs is not None and reading.imu is not None and Rs.shape[0]:
            self.kf.predict_many(reading.imu.accel_B, Rs)
        for fix in reading.fixes:
            self.kf.correct(fix)
        x = self.kf.x
        self._v.append(x[3:6].copy())
        self._b.append(x[6:9].copy())
        c = reading.chain
        return Measurement(t, x[0:3].copy(), x[3:6].copy(), self.attitude.euler,
                           self.attitude.omega.copy(), c.applied_F_B, c.applied_M_B, c.v_air_B)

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
    checks=needs_position, metrics=metrics,
    metrics_doc=ESTIMATION_DOC))
