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

from fwa_mj.rotations import quat_multiply, quat_to_euler, quat_to_rotmat

Array = NDArray[np.float64]

__all__ = ["MahonyFilter"]


class MahonyFilter:
    """Attitude q_WB (wxyz) and gyro bias b_B (rad/s) from gyro + accelerometer samples.

    kp_radps, ki_radps2: Mahony's gains; yaw_kp_radps: the heading correction's gain.
    linear_g_mps2: divide f by this constant instead of |f| (the error is then linear in f,
    and a zero-mean vibration of f averages out); None: Mahony's normalisation.
    """

    def __init__(self, kp_radps: float, ki_radps2: float, yaw_kp_radps: float, *,
                 linear_g_mps2: float | None = None):
        self.kp, self.ki, self.yaw_kp = float(kp_radps), float(ki_radps2), float(yaw_kp_radps)
        self.linear_g = linear_g_mps2
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.bias = np.zeros(3)
        self.omega = np.zeros(3)  # the last bias-corrected rate, rad/s
        self._yaw_err: float | None = None

    def reset(self, q_WB: Array, bias_B: Array | None = None) -> None:
        self.q = np.asarray(q_WB, dtype=float) / np.linalg.norm(q_WB)
        self.bias = np.zeros(3) if bias_B is None else np.asarray(bias_B, dtype=float).copy()
        self.omega = np.zeros(3)
        self._yaw_err = None

    def heading_fix(self, yaw_rad: float) -> None:
        """A measured heading: its error against the estimate now drives the yaw correction."""
        est = float(quat_to_euler(self.q)[2])
        self._yaw_err = math.remainder(yaw_rad - est, 2.0 * math.pi)

    def update(self, dt_s: float, gyro_B: Array, accel_B: Array) -> Array:
        """Propagate over the (n, 3) samples, each held for dt_s; returns (n, 3, 3) R_WB of
        the estimate at the middle of each sample's interval, for a filter that rotates the
        specific force with it (the start's R would leave an error of order |omega| dt g / 2
        per sample, 2.5e-3 m/s^2 at 0.5 rad/s and 1 kHz, that integrates into velocity)."""
        Rs = np.empty((gyro_B.shape[0], 3, 3))
        for j, (w_m, f) in enumerate(zip(gyro_B, accel_B, strict=True)):
            R = quat_to_rotmat(self.q)
            v_hat = R[2, :]  # R^T e_z: where the estimate puts "up" in the body axes
            nf = math.sqrt(float(f @ f)) if self.linear_g is None else self.linear_g
            e = np.cross(f / nf, v_hat) if nf > 1e-9 else np.zeros(3)
            if self._yaw_err is not None:
                e = e + (self.yaw_kp / max(self.kp, 1e-12)) * self._yaw_err * v_hat
            self.bias -= self.ki * e * dt_s
            w = w_m - self.bias + self.kp * e
            self.omega = w_m - self.bias
            Rs[j] = quat_to_rotmat(_integrate(self.q, w, 0.5 * dt_s))
            self.q = _integrate(self.q, w, dt_s)
        if self._yaw_err is not None:  # the error was worked off over these samples
            self._yaw_err = None
        return Rs

    @property
    def euler(self) -> Array:
        return quat_to_euler(self.q)


def _integrate(q: Array, w: Array, dt: float) -> Array:
    """q (x) exp((0, w dt) / 2): exact for a rate held over dt."""
    ang = math.sqrt(float(w @ w)) * dt
    if ang < 1e-12:
        return q
    axis = w * (dt / ang)
    half = 0.5 * ang
    dq = np.array([math.cos(half), *(math.sin(half) * axis)])
    out = quat_multiply(q, dq)
    return out / np.linalg.norm(out)
