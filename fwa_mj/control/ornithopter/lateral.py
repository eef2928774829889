"""Bank and yaw: differential amplitude and rudder, allocated together (docs/autopilot.md,
"Lateral").

The amplitude difference delta = (A_L - A_R) / 2 rolls the aircraft and also yaws it (about
-0.53 N m of yaw per N m of roll over most of the map: the wing with more amplitude also
thrusts more), and the rudder yaws it with a little roll. So the two are solved together for
the wanted roll and yaw moments through the map's 2 x 2 effectiveness at the present
condition:

    [L_delta L_rud; N_delta N_rud] [delta; rudder] = [L_wanted; N_wanted]

Wanted moments: in a turn the body turns at the heading rate psi' of the commanded bank
(r = psi' cos(phi) cos(theta), q = psi' sin(phi) cos(theta)), and the airframe answers with
its rate moments (the map's body-rate derivatives: roll damping, the overbanking moment of the
yaw rate, yaw damping); those are cancelled at the commanded rates, plus:

- roll: ``|L_p| w_bank (phi_cmd - phi)``: the airframe's own roll damping L_p (about
  -0.3 N m s/rad against I_x = 0.015 kg m^2, a 0.05 s roll mode) is the loop's rate term, so
  the bank follows its command at about w_bank;
- yaw: sideslip and yaw-rate errors through the rudder.

A rudder-limited turn: the steady rudder a turn needs at zero sideslip grows with the turn
rate (28 deg of the 30 for a 10 m circle at 5 m/s). Where it exceeds ``rudder_share`` of the
range, the turn flies the sideslip whose weathercock and dihedral moments (the map's sideslip
derivatives) supply the rest, up to ``max_sideslip_deg``: a little slip in place of a rudder at
its stop.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.control.ornithopter.config import LadrcOptionConfig, LateralConfig
from fwa_mj.control.ornithopter.eso import FirstOrderEso

Array = NDArray[np.float64]

__all__ = ["LateralControl"]

#: the smallest |determinant| of the 2 x 2 effectiveness it solves, (N m/rad)^2
_MIN_DET = 1e-9
#: the smallest roll damping the bank law leans on, N m s/rad
_MIN_LP = 0.01
#: bound of the bank and sideslip integrators, rad s
_I_LIMIT = 0.2


class LateralControl:
    """Lateral law (module doc); inertia_kgm2: I_x of the nominal aircraft."""

    def __init__(self, cfg: LateralConfig, ladrc: LadrcOptionConfig, limits: Any, *,
                 inertia_kgm2: float, g: float, ts: float, amplitude_tau_s: float = 0.0):
        self.cfg = cfg
        self.I = float(inertia_kgm2)
        self.g, self.ts = float(g), float(ts)
        self.a_lo, self.a_hi = float(limits.lower[1]), float(limits.upper[1])
        self.r_lo, self.r_hi = float(limits.lower[4]), float(limits.upper[4])
        self.beta_cmd = 0.0
        self._eso = FirstOrderEso(ladrc.bank_w0_radps, ts) if ladrc.enabled else None
        # the amplitudes follow their command with this lag: the observer is fed the roll rate
        # the applied (lagged) command gives, as the article's LESO the applied control
        self._lag = ts / (ts + amplitude_tau_s) if amplitude_tau_s > 0 else 1.0
        self.reset()

    def reset(self) -> None:
        self.beta_cmd = 0.0
        self._rate_fb = 0.0
        self._rate_applied = 0.0
        self._delta_applied = 0.0
        self._i_bank = 0.0
        self._i_beta = 0.0
        if self._eso is not None:
            self._eso.started = False

    def _slip(self, Minv: Array, c: Array, b: Array) -> float:
        """The sideslip a rudder-limited turn flies (module doc), rad."""
        cfg = self.cfg
        dr0 = float((Minv @ -c)[1])
        s = float((Minv @ -b)[1])
        cap = cfg.rudder_share * max(abs(self.r_lo), abs(self.r_hi))
        if abs(dr0) <= cap or abs(s) < 1e-9:
            return 0.0
        beta = (math.copysign(cap, dr0) - dr0) / s
        bmax = math.radians(cfg.max_sideslip_deg)
        return max(-bmax, min(bmax, beta))

    def update(self, euler: Array, omega: Array, air: Any, g_cmd: Any, e_out: Any,
               derivs: Any) -> tuple[float, float]:
        """(delta rad, rudder rad) for this period; derivs: the database's derivatives at the
        present condition."""
        cfg = self.cfg
        phi, theta = float(euler[0]), float(euler[1])
        A = e_out.amplitude_rad
        du, dom, dbe = derivs.d_u, derivs.d_omega, derivs.d_beta
        M = np.array([[du[3, 1] - du[3, 2], du[3, 4]], [du[5, 1] - du[5, 2], du[5, 4]]])
        det = float(M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0])
        if abs(det) < _MIN_DET:
            return 0.0, 0.0
        Minv = np.array([[M[1, 1], -M[0, 1]], [-M[1, 0], M[0, 0]]]) / det
        psidot = g_cmd.turn_rate_radps
        ct = math.cos(theta)
        q_c, r_c = psidot * math.sin(phi) * ct, psidot * math.cos(phi) * ct
        c = np.array([dom[3, 1] * q_c + dom[3, 2] * r_c, dom[5, 1] * q_c + dom[5, 2] * r_c])
        b = np.array([float(dbe[3]), float(dbe[5])])
        self.beta_cmd = self._slip(Minv, c, b)
        ff = -(c + b * self.beta_cmd)
        Lp = max(abs(float(dom[3, 0])), _MIN_LP)
        L_fb = self._bank(phi, g_cmd.bank_rad, Lp)
        beta, r = float(air.beta), float(omega[2])
        e_beta = beta - self.beta_cmd
        N_fb = cfg.sideslip_gain * (e_beta + cfg.sideslip_integral_radps * self._i_beta) \
            + cfg.yaw_rate_gain * (r_c - r)
        want = ff + np.array([L_fb, N_fb])
        delta = float((Minv @ want)[0])
        dmax = min(math.radians(cfg.max_difference_deg), A - self.a_lo, self.a_hi - A)
        dmax = max(dmax, 0.0)
        free_d = abs(delta) < dmax
        delta = max(-dmax, min(dmax, delta))
        # the amplitudes answer with their lag, the rudder at once: the rudder meets the yaw
        # of the amplitude difference the wings fly now (a first-order model of the drive),
        # not of the one just commanded, which would kick the yaw at every bank change
        self._delta_applied += (delta - self._delta_applied) * self._lag
        rud = (float(want[1]) - float(M[1, 0]) * self._delta_applied) / float(M[1, 1]) \
            if abs(float(M[1, 1])) > _MIN_DET else 0.0
        free_r = self.r_lo < rud < self.r_hi
        rud = max(self.r_lo, min(self.r_hi, rud))
        if free_d and free_r:  # integrate only while neither actuator is at a bound
            lim = _I_LIMIT
            self._i_bank = max(-lim, min(lim, self._i_bank + (g_cmd.bank_rad - phi) * self.ts))
            self._i_beta = max(-lim, min(lim, self._i_beta + e_beta * self.ts))
        return delta, rud

    def _bank(self, phi: float, phi_cmd: float, Lp: float) -> float:
        """The roll moment of the bank loop, N m: the airframe's roll damping as its rate term;
        with the LADRC option an observer of phi' = L / |L_p| + d cancels d."""
        w = self.cfg.bank_radps
        if self._eso is None:
            return Lp * w * ((phi_cmd - phi) + w * self.cfg.bank_integral_ratio * self._i_bank)
        eso = self._eso
        eso.update(phi, self._rate_applied)
        rate = w * (phi_cmd - eso.z1) - eso.disturbance
        self._rate_applied += (rate - self._rate_applied) * self._lag
        return Lp * rate
