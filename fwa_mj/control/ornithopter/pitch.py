"""Pitch by elevator (docs/autopilot.md, "Pitch").

The flap drive pitches the aircraft nose-down by about 0.13 N m per hertz and the elevator's
whole authority at 5 m/s is about 0.15 N m, so a pitch loop that learnt the drive's moment by
integrating its error would saturate on every throttle change. The map knows it: each period
the elevator that zeroes the beat-mean pitching moment at the present airspeed, angle of attack
and sideslip, with the commanded frequency and amplitudes, is fed forward (one Newton step of
the map from the trim's elevator), and a PD law (natural frequency w, damping zeta, a small
integral) on the pitch error adds what moves the body to the commanded attitude:

    M_y = I_y (w^2 (theta_cmd - theta) - 2 zeta w q) (+ integral),  de = de_ff + M_y / (dM_y/dde)

Signs (docs/design.md §1): theta > 0 and M_y > 0 are nose-down, q > 0 pitches the nose down;
a positive elevator gives a nose-down moment. With the LADRC option a third-order observer of
the pitch (article Eq. 16) estimates the pitch acceleration nothing modelled explains and the
law cancels it (article Eq. 17) in place of the integral.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.control.ornithopter.config import LadrcOptionConfig, PitchConfig
from fwa_mj.control.ornithopter.eso import SecondOrderEso

Array = NDArray[np.float64]

__all__ = ["PitchControl", "elevator_for_balance"]

#: the smallest elevator effectiveness the law divides by, N m/rad
_MIN_DMDE = 1e-3
#: bound of the pitch integrator, rad s
_I_LIMIT = 0.1


def elevator_for_balance(aero: Any, V: float, u: Array, alpha: float, beta: float,
                         dM_de: float) -> tuple[float, float]:
    """(elevator rad that zeroes the map's pitching moment at (V, alpha, beta) and settings u,
    the elevator effectiveness used, N m/rad): one Newton step from u's elevator with the
    effectiveness dM_de (the database's dM_y/d elevator)."""
    M = float(aero.wrench(V, u, alpha, beta)[4])
    dM = dM_de if dM_de > _MIN_DMDE else _MIN_DMDE
    return float(u[3]) - M / dM, dM


class PitchControl:
    """Elevator law (module doc); inertia_kgm2: I_y of the nominal aircraft."""

    def __init__(self, cfg: PitchConfig, ladrc: LadrcOptionConfig, limits: Any, *,
                 inertia_kgm2: float, ts: float):
        self.cfg = cfg
        self.I = float(inertia_kgm2)
        self.ts = float(ts)
        self.lo, self.hi = float(limits.lower[3]), float(limits.upper[3])
        self._eso = SecondOrderEso(ladrc.pitch_w0_radps, ts) if ladrc.enabled else None
        self.reset()

    def reset(self) -> None:
        self._i = 0.0
        self._b0u = 0.0
        if self._eso is not None:
            self._eso.started = False

    def update(self, euler: Array, omega: Array, air: Any, e_out: Any, aero: Any,
               derivs: Any, frequency_hz: float | None = None) -> float:
        """The elevator, rad. frequency_hz: the drive's frequency as it is now (it follows its
        command with a lag, and the balance is of the moment the drive makes now, not of the
        one it will make); None: the commanded one."""
        c, ts = self.cfg, self.ts
        A = e_out.amplitude_rad
        f = e_out.frequency_hz if frequency_hz is None else frequency_hz
        u = np.array([f, A, A, e_out.elevator_trim_rad, 0.0])
        de_ff, dM = elevator_for_balance(aero, max(float(air.V), 0.5), u, float(air.alpha),
                                         float(air.beta), float(derivs.d_u[4, 3]))
        theta_cmd = -e_out.pitch_up_rad
        theta, q = float(euler[1]), float(omega[1])
        w, z = c.natural_radps, c.damping
        if self._eso is None:
            err = theta_cmd - theta
            M = self.I * (w * w * err - 2.0 * z * w * q + w * w * c.integral_ratio * w * self._i)
            de = de_ff + M / dM
            if self.lo < de < self.hi:  # no integration at a bound
                self._i = max(-_I_LIMIT, min(_I_LIMIT, self._i + err * ts))
        else:
            eso = self._eso
            eso.update(theta, self._b0u)
            b0 = dM / self.I
            acc = w * w * (theta_cmd - eso.z1) - 2.0 * z * w * eso.z2 - eso.z3
            de = de_ff + acc / b0
        de = max(self.lo, min(self.hi, de))
        self._b0u = (de - de_ff) * dM / self.I
        return de
