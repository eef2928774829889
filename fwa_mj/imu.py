"""The IMU (docs/design.md §13): true samples from the plant, a MEMS error model, Allan deviation.

A plant delivers the *true* gyro rate and specific force at the ``imu`` site for the samples of
the period it just flew (:class:`ImuSamples`): the MuJoCo plant reads its MJCF ``gyro`` and
``accelerometer`` sensors inside the physics loop, the reduced plant computes
``f_B = R_WB^T (a_W + g e_z)`` from its state. :class:`ImuErrorModel` turns those into what a
MEMS part reports, per axis::

    y = sat((1 + s) x + b0 + b(t) + n),   b' = K w_b,   n ~ N(0, N^2 / dt)

with s the scale-factor error, b0 the turn-on bias (both drawn once), b(t) a bias random walk
of density K, n white noise of density N, and sat the full-scale range. Each sensor has its own
generator. :func:`allan_deviation` is the overlapping Allan deviation that checks it: white
noise gives N / sqrt(tau), the bias walk K sqrt(tau / 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = ["ImuSamples", "ImuErrorModel", "allan_deviation", "specific_force_B"]


@dataclass(frozen=True)
class ImuSamples:
    """IMU samples of one control period, oldest first.

    t (n,) s, the sample times; gyro_B (n, 3) rad/s; accel_B (n, 3) m/s^2, specific force
    (what an accelerometer measures: +g up at rest, zero in free fall), both in the IMU's axes
    (the body axes).
    """

    t: Array
    gyro_B: Array
    accel_B: Array


def specific_force_B(R_WB: Array, a_W: Array, gravity_mps2: float) -> Array:
    """(3,) specific force f_B = R_WB^T (a_W + g e_z), m/s^2 (world z up, docs/design.md §1)."""
    out: Array = R_WB.T @ (np.asarray(a_W, dtype=float) + np.array([0.0, 0.0, gravity_mps2]))
    return out


class ImuErrorModel:
    """One three-axis sensor's errors (gyro or accelerometer), sample by sample.

    dt_s: sample interval. noise_density: N (unit/sqrt(Hz)); bias_walk: K (unit/s/sqrt(Hz));
    turn_on_bias: 1-sigma of b0; scale_factor_sigma: 1-sigma of s; range: |y| saturates here.
    rng: this sensor's own generator (docs/design.md §13: one per source).
    """

    def __init__(self, *, dt_s: float, noise_density: float, bias_walk: float,
                 turn_on_bias: float, scale_factor_sigma: float, range_: float,
                 rng: np.random.Generator):
        self.dt_s = float(dt_s)
        self._rng = rng
        self._sigma_white = float(noise_density) / math.sqrt(self.dt_s)
        self._sigma_walk = float(bias_walk) * math.sqrt(self.dt_s)
        self._range = float(range_)
        self.scale = 1.0 + float(scale_factor_sigma) * rng.standard_normal(3)
        self.bias = float(turn_on_bias) * rng.standard_normal(3)  # b0 + b(t), now

    def measure(self, truth: Array) -> Array:
        """(n, 3) readings of the (n, 3) true values, advancing the bias walk n samples."""
        x = np.asarray(truth, dtype=float)
        n = x.shape[0]
        walk = np.cumsum(self._rng.standard_normal((n, 3)) * self._sigma_walk, axis=0)
        bias = self.bias + walk
        if n:
            self.bias = bias[-1].copy()
        y = x * self.scale + bias + self._rng.standard_normal((n, 3)) * self._sigma_white
        out: Array = np.clip(y, -self._range, self._range)
        return out


def allan_deviation(y: Array, dt_s: float, m: NDArray[np.int64]) -> Array:
    """Overlapping Allan deviation of the samples y (n,) at cluster sizes m (taus m dt_s).

    sigma^2(tau) = 1 / (2 tau^2 (n - 2m)) sum_k (theta_{k+2m} - 2 theta_{k+m} + theta_k)^2 with
    theta the integral of y (IEEE Std 952 form); returns (len(m),) in y's unit.
    """
    y = np.asarray(y, dtype=float)
    theta = np.concatenate([[0.0], np.cumsum(y) * dt_s])
    out = np.empty(len(m))
    for i, mi in enumerate(m):
        tau = mi * dt_s
        d = theta[2 * mi:] - 2.0 * theta[mi:-mi] + theta[:-2 * mi]
        out[i] = math.sqrt(float(np.mean(d * d)) / (2.0 * tau * tau))
    return out
