"""Total-energy control for the ornithopter (docs/autopilot.md, "Energy").

The flap frequency is the aircraft's throttle and the pitch its energy-exchange control, as in
the fixed-wing TECS (ArduPilot's AP_TECS, PX4's TECS; written here from their published
structure, not their code). With the air-path climb angle gamma and the airspeed V, the
specific (per unit weight) total energy rate over V is ``gamma + V'/g`` and the energy balance
rate ``gamma - V'/g``; against their commands (gamma_cmd from the climb rate, V'_cmd from the
airspeed error over a time constant):

    e_T = (gamma_cmd - gamma) + (V'_cmd - V') / g     -> flap frequency
    e_B = (gamma_cmd - gamma) - (V'_cmd - V') / g     -> pitch

The map knows what the loops would otherwise have to find by integrating: each period the
trim of the commanded condition (airspeed, climb angle, load factor 1 / cos(bank), the
reference's acceleration along the path) is read from the aerodynamic database's inverse
(angle of attack, frequency and elevator that give the wanted thrust-minus-drag and lift with
no pitching moment), and the loops add to it:

    f   = f_trim + W / (dX/df) (k_T e_T + k_T,i int e_T)
    pitch (nose up) = gamma_cmd + alpha_trim + k_B e_B + k_B,i int e_B

dX/df, the thrust-minus-drag per hertz at the present condition, comes from the database's
derivatives. With the LADRC option (:class:`EnergyEso`) an extended state observer of the
specific energy estimates what the trim and the frequency correction do not explain and the
law cancels it, in place of the integral.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.control.ornithopter.config import EnergyConfig, LadrcOptionConfig, PitchConfig
from fwa_mj.control.ornithopter.eso import FirstOrderEso

Array = NDArray[np.float64]

__all__ = ["EnergyControl", "EnergyOutput", "Trim"]

#: time constant of the filtered airspeed derivative, s (a few beats)
_VDOT_TAU_S = 0.3
#: the largest along-path acceleration the airspeed loop commands, m/s^2
_MAX_ACCEL_MPS2 = 1.5
#: trims of the amplitude schedule are cached on this airspeed grid, m/s
_SCHEDULE_STEP_MPS = 0.1
#: the smallest thrust-per-hertz the frequency law divides by, N/Hz
_MIN_DXDF = 0.05
#: the amplitude step of the schedule's search for elevator headroom, rad
_AMPLITUDE_STEP_RAD = math.radians(5.0)
#: the steepest flight path angle the climb search tries, rad, and its bisection steps
_CLIMB_SEARCH_RAD = 0.35
_CLIMB_SEARCH_STEPS = 8


@dataclass(frozen=True)
class Trim:
    """The commanded condition's trim: alpha_rad, frequency_hz, elevator_rad, the symmetric
    amplitude_rad flown and the load_factor 1 / cos(bank)."""

    alpha_rad: float
    frequency_hz: float
    elevator_rad: float
    amplitude_rad: float
    load_factor: float

    def settings(self) -> Array:
        """(5,) the trim's settings (f, A_L, A_R, elevator, rudder)."""
        A = self.amplitude_rad
        return np.array([self.frequency_hz, A, A, self.elevator_rad, 0.0])


@dataclass(frozen=True)
class EnergyOutput:
    """frequency_hz commanded; amplitude_rad the symmetric stroke amplitude; pitch_up_rad the
    commanded nose-up pitch; alpha_trim_rad, elevator_trim_rad: the commanded condition's
    trim; load_factor: 1 / cos(bank) of the commanded bank."""

    frequency_hz: float
    amplitude_rad: float
    pitch_up_rad: float
    alpha_trim_rad: float
    elevator_trim_rad: float
    load_factor: float


class EnergyControl:
    """TECS on the map's trim (module doc)."""

    def __init__(self, cfg: EnergyConfig, pitch: PitchConfig, ladrc: LadrcOptionConfig,
                 aero: Any, limits: Any, *, mass_kg: float, g: float, ts: float,
                 frequency_tau_s: float = 0.0):
        self.cfg, self.pitch_cfg, self.ladrc = cfg, pitch, ladrc
        self.aero, self.limits = aero, limits
        self.m, self.g, self.ts = float(mass_kg), float(g), float(ts)
        self.W = self.m * self.g
        self._schedule: dict[int, float] = {}
        self._climb: dict[int, float] = {}
        self._eso = FirstOrderEso(ladrc.energy_w0_radps, ts) if ladrc.enabled else None
        # the drive's frequency follows its command with this lag: the observer is fed the
        # correction the drive has applied, not the one commanded (the article's LESO rule)
        self._lag = ts / (ts + frequency_tau_s) if frequency_tau_s > 0 else 1.0
        self.reset()

    def reset(self) -> None:
        self._iT = 0.0
        self._iB = 0.0
        self._V_prev: float | None = None
        self._Vdot = 0.0
        self._x: tuple[float, float, float] | None = None
        self._df_applied = 0.0
        self._b0 = 0.0
        self._E_dot_ff = 0.0
        if self._eso is not None:
            self._eso.started = False

    def amplitude(self, V: float) -> float:
        """The symmetric amplitude flown at airspeed V: the setting, or the least-power trim's
        whose elevator stays within ``elevator_headroom`` of its range (cached on a 0.1 m/s
        grid): near the top of the envelope the least-power trim leaves the elevator a few
        degrees, and a larger amplitude at a lower frequency pitches the nose down less."""
        if self.cfg.amplitude_deg is not None:
            return math.radians(self.cfg.amplitude_deg)
        key = int(round(V / _SCHEDULE_STEP_MPS))
        A = self._schedule.get(key)
        if A is None:
            A = self._schedule_amplitude(max(key * _SCHEDULE_STEP_MPS, 0.5))
            self._schedule[key] = A
        return A

    def _schedule_amplitude(self, V: float) -> float:
        cap = self.cfg.elevator_headroom * float(self.limits.upper[3])
        best = self.aero.trim(V)
        A = float(best.settings[1])
        if abs(float(best.settings[3])) <= cap:
            return A
        least, A_least = abs(float(best.settings[3])), A
        A_hi = float(self.limits.upper[1])
        while A + _AMPLITUDE_STEP_RAD <= A_hi:  # least power first: the smallest amplitude
            A += _AMPLITUDE_STEP_RAD
            t = self.aero.trim(V, amplitude_rad=A)
            de = abs(float(t.settings[3]))
            if t.feasible and de <= cap:
                return A
            if t.feasible and de < least:
                least, A_least = de, A
        return A_least

    def climb_limit(self, V: float) -> float:
        """The steepest steady climb rate at airspeed V whose trim (at the amplitude flown)
        keeps the frequency within ``climb_headroom`` of its range, m/s: the rest of the range
        is the energy loop's to regulate with (cached on a 0.1 m/s grid; 0 when no climb
        is left)."""
        key = int(round(V / _SCHEDULE_STEP_MPS))
        rate = self._climb.get(key)
        if rate is None:
            rate = self._search_climb(max(key * _SCHEDULE_STEP_MPS, 0.5))
            self._climb[key] = rate
        return rate

    def _search_climb(self, V: float) -> float:
        lo_f, hi_f = float(self.limits.lower[0]), float(self.limits.upper[0])
        f_cap = lo_f + self.cfg.climb_headroom * (hi_f - lo_f)
        A = self.amplitude(V)

        def holds(gamma: float) -> bool:
            t = self.aero.trim(V, gamma_rad=gamma, amplitude_rad=A)
            return bool(t.feasible) and float(t.settings[0]) <= f_cap

        if not holds(0.0):
            return 0.0
        g_lo, g_hi = 0.0, _CLIMB_SEARCH_RAD
        if holds(g_hi):
            return V * math.sin(g_hi)
        for _ in range(_CLIMB_SEARCH_STEPS):  # bisection on the flight path angle
            mid = 0.5 * (g_lo + g_hi)
            g_lo, g_hi = (mid, g_hi) if holds(mid) else (g_lo, mid)
        return V * math.sin(g_lo)

    def _vdot(self, V: float) -> float:
        if self._V_prev is None:
            self._V_prev = V
        a = min(1.0, self.ts / _VDOT_TAU_S)
        self._Vdot += ((V - self._V_prev) / self.ts - self._Vdot) * a
        self._V_prev = V
        return self._Vdot

    def trim(self, g_cmd: Any, u_prev: Array) -> Trim:
        """The trim of the commanded condition (module doc): the database's inverse at the
        commanded airspeed, climb angle, load factor and along-path acceleration."""
        n = 1.0 / max(math.cos(g_cmd.bank_rad), 0.2)
        A = self.amplitude(g_cmd.airspeed_mps)
        X_w = self.W * math.sin(g_cmd.gamma_rad) + self.m * g_cmd.accel_mps2
        Z_w = n * self.W * math.cos(g_cmd.gamma_rad)
        guess = self._x if self._x is not None else (0.0, float(u_prev[0]), 0.0)
        alpha0, f0, de0 = self.aero.inverse(g_cmd.airspeed_mps, X_w, Z_w, 0.0,
                                            amplitude_rad=A, guess=guess)
        self._x = (alpha0, f0, de0)
        return Trim(alpha0, f0, de0, A, n)

    def update(self, air: Any, height_m: float, g_cmd: Any, trim: Trim,
               derivs: Any) -> EnergyOutput:
        """The frequency and the pitch command about `trim`; derivs: the database's
        derivatives at the present condition and the trim's settings."""
        c, g, ts = self.cfg, self.g, self.ts
        V = max(float(air.V), 0.5)
        Vdot = self._vdot(V)
        Vdot_cmd = max(-_MAX_ACCEL_MPS2, min(_MAX_ACCEL_MPS2,
                                             (g_cmd.airspeed_mps - V) / c.speed_s
                                             + g_cmd.accel_mps2))
        gam_err = g_cmd.gamma_rad - float(air.gamma)
        acc_err = (Vdot_cmd - Vdot) / g
        eT, eB = gam_err + acc_err, gam_err - acc_err
        alpha = float(air.alpha)
        d = derivs.d_u
        dXdf = max(math.cos(alpha) * float(d[0, 0]) - math.sin(alpha) * float(d[2, 0]),
                   _MIN_DXDF)
        f0 = trim.frequency_hz
        lo, hi = float(self.limits.lower[0]), float(self.limits.upper[0])
        lim = c.integrator_limit
        if self._eso is None:
            f = f0 + self.W / dXdf * (c.total_gain * eT + c.total_integral_radps * self._iT)
            # integrate unless the frequency sits at the bound the error pushes it to
            if not ((f >= hi and eT > 0) or (f <= lo and eT < 0)):
                self._iT = max(-lim, min(lim, self._iT + eT * ts))
        else:
            f = f0 + self._eso_frequency(V, height_m, g_cmd, eT, dXdf)
        f = max(lo, min(hi, f))
        self._df_applied += (f - f0 - self._df_applied) * self._lag
        pitch_up = (g_cmd.gamma_rad + trim.alpha_rad + c.balance_gain * eB
                    + c.balance_integral_radps * self._iB)
        p_lo, p_hi = math.radians(self.pitch_cfg.min_deg), math.radians(self.pitch_cfg.max_deg)
        if not ((pitch_up >= p_hi and eB > 0) or (pitch_up <= p_lo and eB < 0)):
            self._iB = max(-lim, min(lim, self._iB + eB * ts))
        pitch_up = max(p_lo, min(p_hi, pitch_up))
        return EnergyOutput(f, trim.amplitude_rad, pitch_up, trim.alpha_rad,
                            trim.elevator_rad, trim.load_factor)

    def _eso_frequency(self, V: float, height_m: float, g_cmd: Any, eT: float,
                       dXdf: float) -> float:
        """The LADRC form of the frequency law: an observer of the specific total energy
        E = h + V^2 / (2 g), driven by the trim's energy rate and the correction applied, whose
        extended state is the rate nothing modelled explains; the law cancels it."""
        eso = self._eso
        assert eso is not None
        E = height_m + V * V / (2.0 * self.g)
        b0 = V * dXdf / self.W
        # what the trim and the correction applied last period were expected to give
        eso.update(E, self._E_dot_ff + self._b0 * self._df_applied)
        self._b0 = b0
        self._E_dot_ff = V * (math.sin(g_cmd.gamma_rad) + g_cmd.accel_mps2 / self.g)
        return (self.cfg.total_gain * V * eT - eso.disturbance) / b0
