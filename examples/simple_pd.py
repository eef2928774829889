"""A worked example of a user's own controller: the rig flies any class with this shape.

    controller:
      kind: custom
      entry: "../examples/simple_pd.py:SimplePd"   # a .py file (relative to the scenario) or
      params: {wn: 4.0, zeta: 0.9}                 # an importable 'package.module:Class'

The class is built as ``SimplePd(params, context)``: `params` is the scenario's mapping as
written, `context` a :class:`fwa_mj.control.base.ControllerContext` (nominal mass, inertia,
actuator limits, control period). It needs ``reset(measurement)`` and
``update(t, measurement, reference) -> Command``; everything else is up to you.

This one is a plain PD on position (with the reference's velocity and acceleration as
feed-forward) mapped to a body force, and a PD on attitude holding zero roll and pitch and the
initial yaw. It is deliberately simple: it is here to show the protocol, not to win.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fwa_mj.control.base import Command, ControllerContext, Measurement, Reference
from fwa_mj.rotations import euler_to_rotmat


class SimplePd:
    def __init__(self, params: dict[str, Any], ctx: ControllerContext):
        unknown = set(params) - {"wn", "zeta", "attitude_wn"}
        if unknown:
            raise ValueError(f"SimplePd: unknown params {sorted(unknown)}")
        wn = float(params.get("wn", 4.0))
        zeta = float(params.get("zeta", 0.9))
        wa = float(params.get("attitude_wn", 20.0))
        self.kp, self.kd = wn * wn, 2 * zeta * wn
        self.akp, self.akd = wa * wa, 2 * zeta * wa
        self.ctx = ctx
        self.yaw0 = 0.0

    def reset(self, measurement: Measurement) -> None:
        self.yaw0 = float(measurement.euler[2])

    def update(self, t: float, measurement: Measurement, reference: Reference) -> Command:
        m, g = self.ctx.mass_kg, self.ctx.gravity_mps2
        U = (reference.a_W + self.kp * (reference.p_W - measurement.p_W)
             + self.kd * (reference.v_W - measurement.v_W))
        R = euler_to_rotmat(*(float(a) for a in measurement.euler))
        F_B = R.T @ (m * (U + np.array([0.0, 0.0, g])))
        euler_ref = np.array([0.0, 0.0, self.yaw0])
        M_B = np.asarray(self.ctx.inertia_kgm2) * (
            self.akp * (euler_ref - measurement.euler) - self.akd * measurement.omega_B)
        lim_F, lim_M = np.asarray(self.ctx.force_limit_N), np.asarray(self.ctx.moment_limit_Nm)
        return Command(F_B=np.clip(F_B, -lim_F, lim_F), M_B=np.clip(M_B, -lim_M, lim_M),
                       euler_ref=euler_ref, U_W=U)
