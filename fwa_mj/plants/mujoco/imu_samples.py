"""The MuJoCo plant's IMU (docs/design.md §13): the samples the per-step kernel takes inside
the physics loop (:mod:`fwa_mj.plants.mujoco.stepping.evaluate`) and the period's
:class:`fwa_mj.imu.ImuSamples` made from them."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fwa_mj.imu import ImuSamples
from fwa_mj.plants.mujoco.stepping.layout import imu_views_offsets
from fwa_mj.rotations import quat_to_rotmat

Array = NDArray[np.float64]

__all__ = ["ImuRecord"]


class ImuRecord:
    """The period's IMU buffer (``buffer``, the kernel's) and its views: a sample every
    `every` physics steps of dt (every = 0: no IMU, an empty buffer), n_steps a period."""

    def __init__(self, every: int, n_steps: int, dt: float, gravity_mps2: float):
        self.every = every
        n = n_steps // every if every else 0
        self.n = n
        self._dt_sample = every * dt
        self._g = gravity_mps2
        t, g, a, v, q, end = imu_views_offsets(n)
        self.buffer = b = np.zeros(end)
        self.t, self.gyro = b[t:g], b[g:a].reshape(n, 3)
        #: the MJCF accelerometer at each sample's first RK4 stage
        self.accel_instant = b[a:v].reshape(n, 3)
        self._v, self._q = b[v:q].reshape(n + 1, 3), b[q:end].reshape(n + 1, 4)

    def samples(self, v_end: Array, q_end: Array) -> ImuSamples:
        """The period's samples, given the free joint's velocity and attitude at its end: the
        gyro at each sample's start, and the specific force as a delta-velocity
        accelerometer, R^T ((v_{j+1} - v_j) / dt + g e_z) with R at the interval's middle."""
        self._v[-1] = v_end
        self._q[-1] = q_end
        acc = np.empty_like(self.accel_instant)
        for j in range(acc.shape[0]):
            q = self._q[j] + self._q[j + 1]  # the interval's middle (2nd order)
            R = quat_to_rotmat(q / np.linalg.norm(q))
            a_W = (self._v[j + 1] - self._v[j]) / self._dt_sample
            a_W[2] += self._g
            acc[j] = R.T @ a_W
        return ImuSamples(self.t.copy(), self.gyro.copy(), acc)
