"""The measurement chain between the plant's true state and the controller.

Truth plus seeded Gaussian noise, then outliers, dropout (held or missing readings) and
latency (docs/design.md §9, §10). Each noise source has its own generator spawned from the
run's seed, so turning one on never changes another's sequence; all draws are made for the
whole run up front.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fwa_mj.config import Scenario
from fwa_mj.control.base import Measurement
from fwa_mj.plants.base import PlantState

Array = NDArray[np.float64]

__all__ = ["MeasurementChain"]


class MeasurementChain:
    """Readings for control periods 0..n-1 of one run of `sc`.

    Order: noise -> outliers -> dropout (held or NaN) -> delay. The actuator feedback
    (applied_F_B, applied_M_B) is the flight computer's own and is never delayed or noisy.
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
             M_app: Array) -> Measurement:
        """The reading of period k at time t from the true state s and its Euler angles."""
        nz = self.noise
        meas = Measurement(t=t, p_W=s.p_W + nz[0][k], v_W=s.v_W + nz[1][k],
                           euler=euler + nz[2][k], omega_B=s.omega_B + nz[3][k],
                           applied_F_B=F_app, applied_M_B=M_app)
        if self._drop[0] <= k < self._drop[1]:
            if self._missing or self._last is None:
                nan = np.full(3, np.nan)
                meas = Measurement(t, nan, nan.copy(), nan.copy(), nan.copy(), F_app, M_app)
            else:
                last = self._last
                meas = Measurement(last.t, last.p_W, last.v_W, last.euler, last.omega_B,
                                   F_app, M_app)
        else:
            self._last = meas
        if self._delay == 0:
            return meas
        self._queue.append(meas)
        if len(self._queue) > self._delay + 1:
            self._queue.pop(0)
        old = self._queue[0]  # the reading of `delay` periods ago (the oldest at the start)
        return Measurement(old.t, old.p_W, old.v_W, old.euler, old.omega_B, F_app, M_app)
