"""Attitude reference law (docs/design.md §5; the article does not say how it picks its Euler
references).

heading: yaw follows the heading of the reference's horizontal velocity, held while that speed
is below `min_speed_mps`, unwrapped next to the current yaw; roll and pitch from
`constant_deg` (zero by default). constant: all three from `constant_deg`.
coordinated_turn: heading plus the bank of a coordinated turn, phi = atan(V psi' / g).
force_direction (docs/design.md §12, underactuated flight): yaw as heading, pitch from
`constant_deg`, and the roll that leaves the demanded world force F_W (the controller passes it)
no component along body y, which a flapping aircraft cannot make: with
G = R_y(theta)^T R_z(psi)^T F_W, tan(phi) = -G_y / G_z (clipped to +-max_bank_deg). A left force
demand banks the aircraft left (phi < 0); in a steady turn this is the coordinated-turn bank.
Without a force (a controller that does not pass one) it is the heading law.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fwa_mj.config import AttitudeRefConfig
from fwa_mj.control.base import Reference
from fwa_mj.rotations import unwrap_near

Array = NDArray[np.float64]


class AttitudeReference:
    """Euler-angle reference (roll, pitch, yaw) in rad from the position reference."""

    def __init__(self, cfg: AttitudeRefConfig, gravity_mps2: float):
        self._mode = cfg.mode
        self._const = np.radians(np.asarray(cfg.constant_deg, float))
        self._vmin = cfg.min_speed_mps
        self._g = gravity_mps2
        self._psi_hold = float(self._const[2])
        self._max_bank = math.radians(cfg.max_bank_deg)

    def reset(self, yaw: float) -> None:
        """Hold the current yaw until the reference starts moving."""
        self._psi_hold = yaw if self._mode != "constant" else float(self._const[2])

    def __call__(self, ref: Reference, yaw_now: float, force_W: Array | None = None) -> Array:
        """(3,) Euler reference (roll, pitch, yaw), rad; see :meth:`with_rates`."""
        return self.with_rates(ref, yaw_now, force_W)[0]

    def with_rates(self, ref: Reference, yaw_now: float,
                   force_W: Array | None = None) -> tuple[Array, Array]:
        """(3,) Euler reference and (3,) its rate of change (rad, rad/s).

        force_W: (3,) N the world force the position loop demands (used by force_direction).

        The yaw rate of the heading law is psi' = (vx ay - vy ax) / V^2 from the reference's
        velocity and acceleration; the roll and pitch references are treated as constant
        (the coordinated-turn bank changes only as fast as the reference's curvature).
        """
        rates = np.zeros(3)
        if self._mode == "constant":
            out = self._const.copy()
            out[2] = unwrap_near(out[2], yaw_now)
            return out, rates
        vx, vy = float(ref.v_W[0]), float(ref.v_W[1])
        speed2 = vx * vx + vy * vy
        moving = speed2 >= self._vmin * self._vmin
        if moving:
            self._psi_hold = math.atan2(vy, vx)
            ax, ay = float(ref.a_W[0]), float(ref.a_W[1])
            rates[2] = (vx * ay - vy * ax) / speed2
        psi = unwrap_near(self._psi_hold, yaw_now)
        phi, theta = float(self._const[0]), float(self._const[1])
        if self._mode == "coordinated_turn" and moving:
            # bank so that lift balances the turn: tan(phi) = V psi' / g
            phi = math.atan(math.sqrt(speed2) * rates[2] / self._g)
        if self._mode == "force_direction" and force_W is not None:
            phi = self._bank_for(np.asarray(force_W, dtype=float), psi, theta)
        return np.array([phi, theta, psi]), rates

    def _bank_for(self, force_W: Array, psi: float, theta: float) -> float:
        """Roll that puts force_W in the body x-z plane at yaw psi and pitch theta (module
        doc), clipped to +-max_bank_deg; 0 when the force does not point up in that frame."""
        cp, sp = math.cos(psi), math.sin(psi)
        a = cp * force_W[0] + sp * force_W[1]          # heading frame: R_z(psi)^T F_W
        b = -sp * force_W[0] + cp * force_W[1]
        c = float(force_W[2])
        ct, st = math.cos(theta), math.sin(theta)
        gy, gz = b, st * a + ct * c                   # R_y(theta)^T: y unchanged
        if gz <= 0.0:
            return 0.0
        phi = math.atan2(-gy, gz)
        return min(max(phi, -self._max_bank), self._max_bank)
