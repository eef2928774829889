"""The measurement chain between the plant's true state and the controller.

Truth plus seeded Gaussian noise, then outliers, dropout (held or missing readings) and
latency (docs/design.md §9, §10); and the §13 sensors (:class:`SensorSuite`): the IMU's
error models over the plant's true samples, motion capture, GNSS and a barometer, each with its
rate, noise, latency and loss. Each noise source has its own generator spawned from the
run's seed, so turning one on never changes another's sequence; all draws are made for the
whole run up front.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.config import Scenario
from fwa_mj.control.base import Measurement
from fwa_mj.imu import ImuErrorModel, ImuSamples
from fwa_mj.plants.base import PlantState
from fwa_mj.rotations import vector_to_body

Array = NDArray[np.float64]

__all__ = ["MeasurementChain", "SensorSuite", "SensorReading", "Fix", "source_rng"]


class MeasurementChain:
    """Readings for control periods 0..n-1 of one run of `sc`.

    Order: noise -> outliers -> dropout (held or NaN) -> delay. The actuator feedback
    (applied_F_B, applied_M_B) is the flight computer's own and is never delayed or noisy.
    The air data (v_air_B) is a sensor like the others: its noise and outliers come from a
    generator of its own (:func:`source_rng` 'air_data'), so turning it on changes no other
    reading; dropout and delay take it with the rest.
    """

    def __init__(self, sc: Scenario, n: int):
        seq = np.random.SeedSequence(sc.seed)
        gens = [np.random.default_rng(s) for s in seq.spawn(5)]
        cfg = sc.noise
        sig = [np.asarray(s, float) for s in (cfg.position_sigma_m, cfg.velocity_sigma_mps,
                                              cfg.attitude_sigma_rad, cfg.body_rate_sigma_radps)]
        self.noise = [g.standard_normal((n, 3)) * s for g, s in zip(gens[:4], sig, strict=True)]
        f = sc.faults
        if f.outlier_probability > 0:
            g = gens[4]
            for i, s in enumerate(sig):
                hit = g.random(n) < f.outlier_probability
                signs = np.where(g.random((n, 3)) < 0.5, -1.0, 1.0)
                self.noise[i] += hit[:, None] * signs * (f.outlier_sigma * s)
        air_sig = np.asarray(cfg.air_velocity_sigma_mps, float)
        self.air_noise: Array | None = None  # None: no noise (most runs; nothing drawn)
        if np.any(air_sig > 0):
            g = source_rng(sc.seed, "air_data")
            self.air_noise = g.standard_normal((n, 3)) * air_sig
            if f.outlier_probability > 0:
                hit = g.random(n) < f.outlier_probability
                signs = np.where(g.random((n, 3)) < 0.5, -1.0, 1.0)
                self.air_noise += hit[:, None] * signs * (f.outlier_sigma * air_sig)
        ts = sc.control_period_s
        self._drop = (-1, -1)
        if f.dropout_start_s is not None:
            k0 = int(math.ceil(f.dropout_start_s / ts - 1e-9))
            self._drop = (k0, k0 + int(round(f.dropout_duration_s / ts)))
        self._missing = f.dropout_mode == "missing"
        self._delay = f.sensor_delay_periods
        self._queue: list[Measurement] = []
        self._last: Measurement | None = None

    def read(self, k: int, t: float, s: PlantState, euler: Array, F_app: Array,
             M_app: Array, v_air_B: Array | None = None) -> Measurement:
        """The reading of period k at time t from the true state s, its Euler angles and the
        true air velocity relative to the body v_air_B (3,) m/s, body frame (None: still
        air, -R_WB^T v_W)."""
        nz = self.noise
        if v_air_B is None:
            v_air_B = vector_to_body(s.q_WB, -s.v_W)
        air = v_air_B + self.air_noise[k] if self.air_noise is not None else v_air_B.copy()
        meas = Measurement(t=t, p_W=s.p_W + nz[0][k], v_W=s.v_W + nz[1][k],
                           euler=euler + nz[2][k], omega_B=s.omega_B + nz[3][k],
                           applied_F_B=F_app, applied_M_B=M_app, v_air_B=air)
        if self._drop[0] <= k < self._drop[1]:
            if self._missing or self._last is None:
                nan = np.full(3, np.nan)
                meas = Measurement(t, nan, nan.copy(), nan.copy(), nan.copy(), F_app, M_app,
                                   nan.copy())
            else:
                last = self._last
                meas = Measurement(last.t, last.p_W, last.v_W, last.euler, last.omega_B,
                                   F_app, M_app, last.v_air_B)
        else:
            self._last = meas
        if self._delay == 0:
            return meas
        self._queue.append(meas)
        if len(self._queue) > self._delay + 1:
            self._queue.pop(0)
        old = self._queue[0]  # the reading of `delay` periods ago (the oldest at the start)
        return Measurement(old.t, old.p_W, old.v_W, old.euler, old.omega_B, F_app, M_app,
                           old.v_air_B)


# ------------------------------------------------------------------ §13: IMU and position fixes
# Generators of the §13 sources: children of the run's SeedSequence after the five above, so
# turning a §13 source on never changes the noise of the chain above (or of another source).
_SOURCE_INDEX = {"gyro": 5, "accel": 6, "mocap": 7, "gnss": 8, "barometer": 9,
                 "turbulence": 10, "air_data": 11}


def source_rng(seed: int, source: str) -> np.random.Generator:
    """The generator of one §13 sensor source (docs/design.md §13: one per source)."""
    child = np.random.SeedSequence(seed).spawn(max(_SOURCE_INDEX.values()) + 1)
    return np.random.default_rng(child[_SOURCE_INDEX[source]])


@dataclass(frozen=True)
class Fix:
    """One reading of a position source, as it reaches the flight computer.

    source: 'mocap', 'gnss' or 'barometer'; t: when it was taken (s); value: (3,) p_W (m) for
    mocap and GNSS, (1,) height (m) for the barometer; sigma: its noise sigma, same shape;
    yaw: mocap's heading (rad) with yaw_sigma, else None.
    """

    source: str
    t: float
    value: Array
    sigma: Array
    yaw: float | None = None
    yaw_sigma: float = 0.0


@dataclass(frozen=True)
class SensorReading:
    """Everything the estimator gets at control period k (time t).

    chain: today's measurement (truth through ``noise`` and ``faults``); imu: the IMU's
    readings of the period just flown (None without an IMU or at k = 0); fixes: the position
    fixes that reached the flight computer since the last period, oldest first.
    """

    t: float
    chain: Measurement
    imu: ImuSamples | None
    fixes: tuple[Fix, ...]


class _Source:
    """A position source sampled on the control grid, with latency and random loss."""

    def __init__(self, name: str, cfg: Any, ts: float, seed: int, sigma: Array,
                 yaw_sigma: float | None):
        self.name = name
        self.every = int(round(1.0 / (cfg.rate_hz * ts)))
        self.latency_s = float(cfg.latency_s)
        self.loss = float(cfg.dropout_probability)
        self.sigma = sigma
        self.yaw_sigma = yaw_sigma
        self._rng = source_rng(seed, name)
        self._pending: list[Fix] = []

    def sample(self, k: int, t: float, value: Array, yaw: float) -> None:
        if k % self.every:
            return
        noise = self._rng.standard_normal(self.sigma.shape) * self.sigma
        dyaw = float(self._rng.standard_normal()) * (self.yaw_sigma or 0.0)
        lost = self._rng.random() < self.loss  # drawn always: loss never shifts the noise
        if not lost:
            self._pending.append(Fix(self.name, t, value + noise, self.sigma,
                                     None if self.yaw_sigma is None else yaw + dyaw,
                                     self.yaw_sigma or 0.0))

    def arrived(self, t: float) -> list[Fix]:
        """The fixes whose latency has passed by t."""
        out = [f for f in self._pending if f.t + self.latency_s <= t + 1e-9]
        self._pending = [f for f in self._pending if f.t + self.latency_s > t + 1e-9]
        return out


class SensorSuite:
    """The §13 sensors of a run of `sc`: the IMU's error models and the position sources.

    Each period, :meth:`read` gets the plant's true IMU samples of the period just flown and
    the true state now, and returns the :class:`SensorReading` the estimator sees.
    """

    def __init__(self, sc: Scenario):
        sn, ts = sc.sensors, sc.control_period_s
        self.imu_enabled = bool(sn.imu.enabled)
        self.gyro: ImuErrorModel | None = None
        self.accel: ImuErrorModel | None = None
        if self.imu_enabled:
            dt = 1.0 / sn.imu.rate_hz
            g, a = sn.imu.gyro, sn.imu.accel
            self.gyro = ImuErrorModel(
                dt_s=dt, noise_density=g.noise_density_radps_rthz,
                bias_walk=g.bias_walk_radps2_rthz, turn_on_bias=g.turn_on_bias_radps,
                scale_factor_sigma=g.scale_factor_sigma, range_=g.range_radps,
                rng=source_rng(sc.seed, "gyro"))
            self.accel = ImuErrorModel(
                dt_s=dt, noise_density=a.noise_density_mps2_rthz,
                bias_walk=a.bias_walk_mps3_rthz, turn_on_bias=a.turn_on_bias_mps2,
                scale_factor_sigma=a.scale_factor_sigma, range_=a.range_mps2,
                rng=source_rng(sc.seed, "accel"))
        self.sources: list[_Source] = []
        if sn.mocap.enabled:
            self.sources.append(_Source("mocap", sn.mocap, ts, sc.seed,
                                        np.asarray(sn.mocap.sigma_m, float),
                                        sn.mocap.yaw_sigma_rad))
        if sn.gnss.enabled:
            self.sources.append(_Source("gnss", sn.gnss, ts, sc.seed,
                                        np.asarray(sn.gnss.sigma_m, float), None))
        if sn.barometer.enabled:
            self.sources.append(_Source("barometer", sn.barometer, ts, sc.seed,
                                        np.array([sn.barometer.sigma_m]), None))
        self._h0 = float(sc.initial.position_m[2])  # the barometer reads height above the start
        self.raw_gyro: list[Array] = []  # the readings, kept for the recording and tests
        self.raw_accel: list[Array] = []
        self.raw_t: list[Array] = []

    @property
    def active(self) -> bool:
        return self.imu_enabled or bool(self.sources)

    def read(self, k: int, t: float, s: PlantState, yaw: float, chain: Measurement,
             imu_true: ImuSamples | None) -> SensorReading:
        imu = None
        if imu_true is not None and self.gyro is not None and self.accel is not None:
            imu = ImuSamples(imu_true.t, self.gyro.measure(imu_true.gyro_B),
                             self.accel.measure(imu_true.accel_B))
            self.raw_t.append(imu.t)
            self.raw_gyro.append(imu.gyro_B)
            self.raw_accel.append(imu.accel_B)
        fixes: list[Fix] = []
        for src in self.sources:
            value = (np.array([s.p_W[2] - self._h0]) if src.name == "barometer"
                     else s.p_W.copy())
            src.sample(k, t, value, yaw)
            fixes.extend(src.arrived(t))
        fixes.sort(key=lambda f: f.t)
        return SensorReading(t, chain, imu, tuple(fixes))

    def history(self) -> dict[str, Array]:
        """imu_t (m,), imu_gyro_B (m, 3), imu_accel_B (m, 3): every IMU reading of the run."""
        if not self.raw_t:
            return {}
        return {"imu_t": np.concatenate(self.raw_t), "imu_gyro_B": np.concatenate(self.raw_gyro),
                "imu_accel_B": np.concatenate(self.raw_accel)}
