"""Mahony's explicit complementary filter on SO(3) (docs/design.md §13).

Mahony, Hamel & Pflimlin, "Nonlinear complementary filters on the special orthogonal group",
IEEE TAC 53(5), 2008, Eq. 32 (explicit form, one vector measurement)::

    e     = v_a x v_hat,            v_a = f_B / |f_B|,  v_hat = R_hat^T e_z
    omega = omega_gyro - b_hat + kp e,    b_hat' = -ki e,    q_hat' = q_hat (x) (0, omega) / 2

The accelerometer is taken to point along gravity, which is true only when the aircraft is not
accelerating: in flapping flight the wingbeat's specific force swings far from g every beat,
and what this does to the estimate is what ``mujoco_hover_imu`` measures: normalising f / |f|
sample by sample rectifies a vibration that swings |f| into a steady tilt, which
``accel_reference: linear`` (f / g) avoids. With motion capture,
its heading corrects yaw (gain yaw_kp, about world z); otherwise yaw is the integrated gyro.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fwa_mj.estimators._kernels import mahony_block
from fwa_mj.rotations import quat_to_euler

Array = NDArray[np.float64]

__all__ = ["MahonyFilter"]


class MahonyFilter:
    """Attitude q_WB (wxyz) and gyro bias b_B (rad/s) from gyro + accelerometer samples.

    kp_radps, ki_radps2: Mahony's gains; yaw_kp_radps: the heading correction's gain.
    linear_g_mps2: divide f by this constant instead of |f| (the error is then linear in f,
    and a zero-mean vibration of f averages out); None: Mahony's normalisation.
    gate_mps2: skip the accelerometer term of a sample whose | |f| - g | exceeds this
    (accelerometer gating: the usual guard against reading a manoeuvre or a wingbeat as
    tilt; None: off). centripetal: subtract omega x v_B from f (the centripetal specific force
    of a steady turn, v_B the body-frame velocity passed to :meth:`update`), the usual
    compensation for Mahony reading a turn's steady acceleration as tilt.
    The loop over samples is the compiled :func:`fwa_mj.estimators._kernels.mahony_block`.
    """

    def __init__(self, kp_radps: float, ki_radps2: float, yaw_kp_radps: float, *,
                 linear_g_mps2: float | None = None, gate_mps2: float | None = None,
                 gravity_mps2: float = 9.80665, centripetal: bool = False):
        self.kp, self.ki, self.yaw_kp = float(kp_radps), float(ki_radps2), float(yaw_kp_radps)
        self.linear_g = linear_g_mps2
        self.gate = gate_mps2
        self.g = float(gravity_mps2)
        self.centripetal = bool(centripetal)
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.bias = np.zeros(3)
        self.omega = np.zeros(3)  # the last bias-corrected rate, rad/s
        self._yaw_err: float | None = None
        self._q_mid = np.zeros(4)
        self._R = np.zeros((3, 3))
        self._Rs = np.zeros((0, 3, 3))
        self._no_v = np.zeros(3)

    def reset(self, q_WB: Array, bias_B: Array | None = None) -> None:
        self.q = np.asarray(q_WB, dtype=float) / np.linalg.norm(q_WB)
        self.bias = np.zeros(3) if bias_B is None else np.asarray(bias_B, dtype=float).copy()
        self.omega = np.zeros(3)
        self._yaw_err = None

    def heading_fix(self, yaw_rad: float) -> None:
        """A measured heading: its error against the estimate now drives the yaw correction."""
        est = float(quat_to_euler(self.q)[2])
        self._yaw_err = math.remainder(yaw_rad - est, 2.0 * math.pi)

    def update(self, dt_s: float, gyro_B: Array, accel_B: Array,
               v_B: Array | None = None) -> Array:
        """Propagate over the (n, 3) samples, each held for dt_s; returns (n, 3, 3) R_WB of
        the estimate at the middle of each sample's interval, for a filter that rotates the
        specific force with it (the start's R would leave an error of order |omega| dt g / 2
        per sample, 2.5e-3 m/s^2 at 0.5 rad/s and 1 kHz, that integrates into velocity).
        The returned array is reused by the next call. v_B (3,) m/s: the body-frame velocity
        for the centripetal compensation (ignored when it is off)."""
        n = gyro_B.shape[0]
        if self._Rs.shape[0] != n:
            self._Rs = np.empty((n, 3, 3))
        yaw_err = self._yaw_err
        args = (self.q, self.bias, self.omega, np.ascontiguousarray(gyro_B, dtype=float),
                np.ascontiguousarray(accel_B, dtype=float), float(dt_s), self.kp,
                self.ki, self.yaw_kp / max(self.kp, 1e-12),
                0.0 if yaw_err is None else float(yaw_err), yaw_err is not None,
                0.0 if self.linear_g is None else float(self.linear_g),
                0.0 if self.gate is None else float(self.gate), self.g,
                self._no_v if v_B is None else np.ascontiguousarray(v_B, dtype=float),
                bool(self.centripetal and v_B is not None), self._Rs, self._q_mid, self._R)
        mahony_block(*args)
        self._yaw_err = None  # the error was worked off over these samples
        return self._Rs

    @property
    def euler(self) -> Array:
        return quat_to_euler(self.q)
