"""The article's controller: LADRC position loop over an MPC attitude loop (article Fig. 2).

Per control period: the LESO is fed the virtual control the actuators actually delivered over
the previous period (actuator feedback through the inverse force mapping; docs/design.md §4), the
LADRC law gives the virtual acceleration U (article Eq. 17 with -z3/b0), the force mapping turns it
into the body force F_B (docs/design.md §4: exact inverse by default, corrected Eq. 14 optionally),
the attitude reference law (docs/design.md §5) gives the Euler references and the MPC (article §3.2)
the body moment M_B.

Compiled (numba installed; ``compiled=False`` for the Python reference): everything up to the
attitude reference is one call, :func:`fwa_mj.control.ladrc_mpc._kernels.ladrc_period`, bit
for bit the reference (docs/performance.md, "One control period").
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fwa_mj import _jit
from fwa_mj._jit import vec3
from fwa_mj.config import AttitudeRefConfig
from fwa_mj.control.attitude_ref import AttitudeReference
from fwa_mj.control.base import Command, ControllerContext, Measurement, Reference
from fwa_mj.control.ladrc_mpc import _kernels
from fwa_mj.control.ladrc_mpc.config import LadrcConfig, MpcConfig
from fwa_mj.control.ladrc_mpc.ladrc import (
    LadrcPosition,
    force_exact,
    force_small_angle,
    virtual_from_force,
)
from fwa_mj.control.ladrc_mpc.mpc import AttitudeMpc
from fwa_mj.rotations import euler_rates_matrix, euler_to_rotmat

Array = NDArray[np.float64]


class LadrcMpc:
    """LADRC (position) + MPC (attitude), the article's LADRC-MPC.

    compiled: the per-period arithmetic in compiled kernels (None: when numba is installed);
    False runs the Python reference, which the compiled path equals bit for bit.
    """

    def __init__(self, ladrc: LadrcConfig, mpc: MpcConfig, attitude: AttitudeRefConfig,
                 ctx: ControllerContext, *, compiled: bool | None = None):
        self.ctx = ctx
        self.m, self.g = ctx.mass_kg, ctx.gravity_mps2
        self.F_lim = np.asarray(ctx.force_limit_N, float)
        self.small_angle = ladrc.force_mapping == "small_angle"
        self.compiled = _jit.HAVE_NUMBA if compiled is None else bool(compiled)
        self.position = LadrcPosition(ladrc, ctx, compiled=self.compiled)
        self.attitude = AttitudeMpc(mpc, ctx.inertia_kgm2, ctx.moment_limit_Nm,
                                    ctx.control_period_s, compiled=self.compiled)
        pos = self.position
        self._prm = np.array([self.m, self.g, pos.ts, pos.b0, *pos._r3, *pos._h3])
        self.max_failures = mpc.max_failures
        self.preview = mpc.preview
        self.linearize_about_reference = mpc.linearize_about == "reference"
        self._steps = (np.arange(1, mpc.Np + 1, dtype=float) * ctx.control_period_s)[:, None]
        self.attitude_reference = AttitudeReference(attitude, self.g)
        self._R_prev = np.eye(3)
        self._x6 = np.zeros(6)
        self._euler_ok = np.zeros(3)

    def reset(self, measurement: Measurement) -> None:
        self.position.reset(measurement.p_W, measurement.v_W)
        self.attitude.reset(measurement.applied_M_B)
        self.attitude_reference.reset(float(measurement.euler[2]))
        phi, theta, psi = (float(a) for a in measurement.euler)
        self._R_prev = euler_to_rotmat(phi, theta, psi)
        self._euler_ok = measurement.euler.copy() if np.isfinite(measurement.euler).all() \
            else np.zeros(3)
        self._ladrc_period = None  # chosen again for the new buffers
        if self.compiled:  # the kernel's state buffers, contiguous float64
            self._R_prev = np.ascontiguousarray(self._R_prev, dtype=np.float64)
            self._euler_ok = vec3(self._euler_ok).copy()

    def update(self, t: float, measurement: Measurement, reference: Reference) -> Command:
        if self.compiled:
            return self._update_compiled(measurement, reference)
        # A missing attitude reading (NaN, sensor dropout): the force mapping keeps the last
        # valid attitude; the MPC is handed the NaN and falls back on its plan (docs/design.md §6);
        # the LESO runs open loop on a missing position.
        euler = measurement.euler
        if np.isfinite(euler).all():
            self._euler_ok = euler
        phi, theta, psi = (float(a) for a in self._euler_ok)
        # What the actuators delivered last period, as a virtual acceleration (docs/design.md §4).
        U_applied = virtual_from_force(measurement.applied_F_B, self._R_prev, self.m, self.g)
        U = self.position.update(measurement.p_W, reference.p_W, U_applied)
        R = euler_to_rotmat(phi, theta, psi)
        self._R_prev = R
        if self.small_angle:
            F_B = force_small_angle(U, measurement.euler, self.m, self.g)
        else:
            F_B = force_exact(U, R, self.m, self.g)
        F_B = np.clip(F_B, -self.F_lim, self.F_lim)
        # the demanded world force m (U + g e_z), for attitude laws that aim it (force_direction)
        force_W = self.m * (U + np.array([0.0, 0.0, self.g]))
        euler_ref, ref_rates = self.attitude_reference.with_rates(reference, psi, force_W)
        rates = euler_rates_matrix(phi, theta) @ measurement.omega_B
        x6 = self._x6
        x6[0::2] = euler
        x6[1::2] = rates
        # y_d(t+j|t) of Eq. 27: the reference extrapolated along its rates, or held
        y_ref = euler_ref + self._steps * ref_rates if self.preview else euler_ref
        return self._attitude_step(x6, y_ref, ref_rates, U, F_B, euler_ref,
                                   self.position.z.copy())

    def _update_compiled(self, measurement: Measurement, reference: Reference) -> Command:
        """:meth:`update`'s steps in one kernel up to the attitude reference, the same
        arithmetic (the kernel's docstring lists them)."""
        pos = self.position
        out = np.empty((4, 3))  # U_W, F_B, force_W, Euler rates: fresh rows for the Command
        euler = vec3(measurement.euler)
        flags = (_kernels.FRESH if pos._fresh else 0) | (
            _kernels.SMALL_ANGLE if self.small_angle else 0)
        args = (pos._zs, pos._v, pos._X, pos._Y, pos._G, pos._k, self._prm, self.F_lim,
                self._R_prev, self._euler_ok, euler, vec3(measurement.omega_B),
                vec3(measurement.applied_F_B), vec3(measurement.p_W), vec3(reference.p_W),
                flags, out, self._x6)
        _kernels.ladrc_period(*args)
        pos._fresh = False
        U, F_B, force_W = out[0], out[1], out[2]
        euler_ref, ref_rates = self.attitude_reference.with_rates(
            reference, float(self._euler_ok[2]), force_W)
        y_ref = euler_ref + self._steps * ref_rates if self.preview else euler_ref
        return self._attitude_step(self._x6, y_ref, ref_rates, U, F_B, euler_ref,
                                   pos._zs.copy())

    def _attitude_step(self, x6: Array, y_ref: Array, ref_rates: Array, U: Array, F_B: Array,
                       euler_ref: Array, eso_z: Array) -> Command:
        """The MPC's moment (article §3.2) and the period's Command with its telemetry."""
        M_B, stats = self.attitude.solve(
            x6, y_ref, ref_rates if self.linearize_about_reference else None)
        failed = None
        if self.attitude.consecutive_failures >= self.max_failures:
            failed = (f"MPC failure streak: {self.attitude.consecutive_failures} consecutive "
                      f"QP failures (last status '{stats.status}')")
        telemetry = {"eso_z": eso_z, "mpc_solve_s": stats.solve_s,
                     "mpc_iterations": stats.iterations, "mpc_fallback": stats.fallback}
        return Command(F_B=F_B, M_B=M_B, euler_ref=euler_ref, U_W=U, telemetry=telemetry,
                       failed=failed)
