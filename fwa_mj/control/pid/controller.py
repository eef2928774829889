"""Cascaded PID baseline (docs/design.md §7), tuned to be a fair opponent for LADRC-MPC.

Tuning rationale
----------------
* Same information as LADRC-MPC: the position loop sees only the measured position (its rate
  comes from a (filtered) difference of that measurement, as LADRC's comes from its LESO) and
  the reference position. Neither gets the reference acceleration; by default neither gets the
  reference velocity either (LADRC's tracking differentiator rebuilds a lagging one from the
  reference position; `velocity_feedforward: true` hands the PID the exact one). The attitude
  loop sees the measured Euler angles and the gyro, exactly as the MPC.
* Same bandwidth class: each position axis is a double integrator y'' = U; the PID's closed loop
  is placed at (s^2 + 2 zeta w s + w^2)(s + alpha w) with w = position_bandwidth_radps
  (default 15 rad/s = LADRC's wc = 0.25 w0), zeta = damping, alpha = integral_ratio:
  Kp = w^2 (1 + 2 zeta alpha), Kd = w (2 zeta + alpha), Ki = alpha w^3.
  The attitude loop is placed the same way per axis at attitude_bandwidth_radps on
  theta'' = M / I, i.e. M = I (Kp e + Ki int e - Kd rate).
* Derivative on measurement (no derivative kick at a step); anti-windup by conditional
  integration: an axis stops integrating while the actuators delivered less than was asked
  in the direction the error pushes (actuator feedback, the same signal LADRC's LESO is fed).
* Same force mapping as LADRC-MPC (exact inverse F_B = R^T m (U + g e_z)).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fwa_mj.config import AttitudeRefConfig
from fwa_mj.control.attitude_ref import AttitudeReference
from fwa_mj.control.base import Command, ControllerContext, Measurement, Reference
from fwa_mj.control.pid.config import PidConfig
from fwa_mj.rotations import euler_rates_matrix, euler_to_rotmat

Array = NDArray[np.float64]


def pid_gains(w: float, zeta: float, alpha: float) -> tuple[float, float, float]:
    """(Kp, Ki, Kd) placing a double integrator's PID loop at (s^2+2 zeta w s+w^2)(s+alpha w)."""
    return w * w * (1 + 2 * zeta * alpha), alpha * w ** 3, w * (2 * zeta + alpha)


class CascadedPid:
    """Position PID -> virtual acceleration U -> body force; attitude PID -> body moment."""

    def __init__(self, cfg: PidConfig, att_cfg: AttitudeRefConfig, ctx: ControllerContext):
        self.ctx = ctx
        self.ts = ctx.control_period_s
        self.m, self.g = ctx.mass_kg, ctx.gravity_mps2
        self.I = np.asarray(ctx.inertia_kgm2, float)
        self.F_lim = np.asarray(ctx.force_limit_N, float)
        self.M_lim = np.asarray(ctx.moment_limit_Nm, float)
        self.kp, self.ki, self.kd = pid_gains(cfg.position_bandwidth_radps, cfg.damping,
                                              cfg.integral_ratio)
        self.akp, self.aki, self.akd = pid_gains(cfg.attitude_bandwidth_radps, cfg.damping,
                                                 cfg.integral_ratio)
        # derivative filter: given, or a tenth of the position loop's time constant
        tf = cfg.derivative_filter_s
        self._alpha = 0.0 if tf <= 0 else float(np.exp(-self.ts / tf))
        self.velocity_feedforward = cfg.velocity_feedforward
        self.attitude_reference = AttitudeReference(att_cfg, self.g)
        self.reset_state()

    def reset_state(self) -> None:
        self._int_p = np.zeros(3)
        self._int_a = np.zeros(3)
        self._p_prev: Array | None = None
        self._v_est = np.zeros(3)
        self._U_cmd_prev = np.zeros(3)
        self._M_cmd_prev = np.zeros(3)
        self._R_prev = np.eye(3)
        self._last_valid: Measurement | None = None

    def _hold_missing(self, meas: Measurement) -> Measurement:
        """A missing (NaN) reading is replaced by the last valid one, as a simple flight
        computer holds its last sample; the rate estimate then reads zero over the gap."""
        fields = ("p_W", "v_W", "euler", "omega_B")
        if all(np.isfinite(getattr(meas, f)).all() for f in fields):
            self._last_valid = meas
            return meas
        last = self._last_valid
        vals = {f: (getattr(meas, f) if np.isfinite(getattr(meas, f)).all() or last is None
                    else getattr(last, f)) for f in fields}
        vals = {f: np.nan_to_num(v) for f, v in vals.items()}
        return Measurement(meas.t, vals["p_W"], vals["v_W"], vals["euler"], vals["omega_B"],
                           meas.applied_F_B, meas.applied_M_B, meas.v_air_B)

    def reset(self, measurement: Measurement) -> None:
        self.reset_state()
        self._p_prev = measurement.p_W.copy()
        self.attitude_reference.reset(float(measurement.euler[2]))

    def update(self, t: float, measurement: Measurement, reference: Reference) -> Command:
        measurement = self._hold_missing(measurement)
        ts = self.ts
        p = measurement.p_W
        if self._p_prev is None:
            self._p_prev = p.copy()
        v_raw = (p - self._p_prev) / ts
        self._p_prev = p.copy()
        self._v_est = self._alpha * self._v_est + (1 - self._alpha) * v_raw
        # --- position loop (per axis), derivative on measurement + reference-velocity feedforward
        e = reference.p_W - p
        U_applied = (self._R_prev @ measurement.applied_F_B) / self.m
        U_applied[2] -= self.g
        short = self._U_cmd_prev - U_applied  # > 0: actuators gave less than asked
        integrate = ~((np.abs(short) > 1e-9) & (np.sign(short) == np.sign(e)))
        self._int_p += np.where(integrate, e * ts, 0.0)
        v_ff = reference.v_W if self.velocity_feedforward else 0.0
        U = self.kp * e + self.ki * self._int_p + self.kd * (v_ff - self._v_est)
        self._U_cmd_prev = U
        phi, theta, psi = (float(a) for a in measurement.euler)
        R = euler_to_rotmat(phi, theta, psi)
        self._R_prev = R
        F_B = R.T @ (self.m * (U + np.array([0.0, 0.0, self.g])))
        F_B = np.clip(F_B, -self.F_lim, self.F_lim)
        # --- attitude loop
        euler_ref = self.attitude_reference(reference, psi)
        rates = euler_rates_matrix(phi, theta) @ measurement.omega_B
        ea = euler_ref - measurement.euler
        a_short = self._M_cmd_prev - measurement.applied_M_B
        a_int = ~((np.abs(a_short) > 1e-9) & (np.sign(a_short) == np.sign(ea)))
        self._int_a += np.where(a_int, ea * ts, 0.0)
        M_des = self.I * (self.akp * ea + self.aki * self._int_a - self.akd * rates)
        self._M_cmd_prev = M_des  # unclipped: the anti-windup compares it with what was delivered
        M_B = np.clip(M_des, -self.M_lim, self.M_lim)
        return Command(F_B=F_B, M_B=M_B, euler_ref=euler_ref, U_W=U)
