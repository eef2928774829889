"""The ornithopter autopilot (docs/autopilot.md): total-energy control on the flap frequency and
the pitch, pitch by elevator with the map's moment balance fed forward, lateral path following
to a bank, bank by differential amplitude and rudder allocated together through the map.

Each control period, in order (every signal is a per-wingbeat mean, :mod:`.beat`):

1. **Air data** from the air-relative velocity: airspeed V, angle of attack alpha, sideslip beta
   and the air-path climb angle gamma (docs/autopilot.md, "Frames and signs").
2. **Guidance** (:mod:`.guidance`): along-track, cross-track and height errors against the
   reference; a bank command from the lateral acceleration the path needs, a climb-rate
   command, an airspeed command.
3. **Energy** (:mod:`.energy`): the trim that flies the commanded airspeed, climb and load
   factor (the map's inverse: angle of attack, frequency, elevator), then TECS corrections:
   the total energy rate error moves the frequency, the balance error the pitch.
4. **Pitch**: the elevator that zeroes the map's pitching moment at the present condition and
   commanded frequency, plus a PD on the pitch error through the map's elevator derivative.
5. **Lateral**: the roll and yaw moments the turn needs (the airframe's rate moments cancelled
   at the commanded turn rate, the bank error through the airframe's own roll damping, the
   sideslip and yaw rate through the rudder), solved for the amplitude difference and the
   rudder together; a turn that would need more rudder than ``rudder_share`` of its range
   flies the sideslip whose moments supply the rest.

The controller outputs actuator settings (f Hz, A_L, A_R, elevator, rudder rad), never a
wrench: the aircraft has no motors to make one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from fwa_mj.control.base import Command, Measurement, Reference
from fwa_mj.control.ornithopter.beat import BeatMean, beat_periods
from fwa_mj.control.ornithopter.config import TecsConfig
from fwa_mj.control.ornithopter.energy import EnergyControl
from fwa_mj.control.ornithopter.guidance import PathGuidance
from fwa_mj.control.ornithopter.lateral import LateralControl
from fwa_mj.control.ornithopter.pitch import PitchControl

Array = NDArray[np.float64]

__all__ = ["OrnithopterTecs", "AirData", "air_data", "ActuatorLimits"]

#: slowest drive the beat window is sized for, Hz (the longest window)
_SLOWEST_BEAT_HZ = 1.0


class AeroDatabase(Protocol):
    """What the autopilot asks of the aircraft's aerodynamic database
    (fwa_mj/plants/flapping/wrench_map.py, docs/aero_database.md)."""

    def wrench(self, V: float, u: Array, alpha: float = 0.0, beta: float = 0.0) -> Array: ...

    def derivatives(self, V: float, u: Array, alpha: float = 0.0,
                    beta: float = 0.0) -> Any: ...

    def trim(self, V: float, **kw: Any) -> Any: ...

    def inverse(self, V: float, X_w: float, Z_w: float, M_y: float, *, amplitude_rad: float,
                guess: Sequence[float]) -> tuple[float, float, float]: ...


@dataclass(frozen=True)
class ActuatorLimits:
    """(5,) lower and upper bounds of (f Hz, A_L, A_R, elevator, rudder rad)."""

    lower: Array
    upper: Array


@dataclass(frozen=True)
class AirData:
    """Beat-mean air data: V m/s airspeed; alpha, beta, gamma rad (nose-up angle of attack,
    sideslip with the air from the left positive, air-path climb angle)."""

    V: float
    alpha: float
    beta: float
    gamma: float


def rotation(phi: float, theta: float, psi: float) -> Array:
    """R_WB of Z-Y-X Euler angles (docs/design.md §1), (3, 3)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([[cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
                     [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
                     [-st, ct * sf, ct * cf]])


def air_data(v_rel_W: Array, euler: Array) -> AirData:
    """Air data of the (3,) body velocity relative to the air, world frame, at the (3,) Euler
    angles. Body frame FLU: v_B = V (cos a cos b, sin b, -sin a cos b)."""
    V = math.sqrt(float(v_rel_W @ v_rel_W))
    if V < 1e-6:
        return AirData(0.0, 0.0, 0.0, 0.0)
    v_B = rotation(float(euler[0]), float(euler[1]), float(euler[2])).T @ v_rel_W
    alpha = math.atan2(-float(v_B[2]), float(v_B[0]))
    beta = math.asin(max(-1.0, min(1.0, float(v_B[1]) / V)))
    gamma = math.asin(max(-1.0, min(1.0, float(v_rel_W[2]) / V)))
    return AirData(V, alpha, beta, gamma)


def euler_rates(euler: Array, omega_B: Array) -> Array:
    """(3,) Euler angle rates of the (3,) body rates (article Eq. 8), rad/s."""
    phi, theta = float(euler[0]), float(euler[1])
    p, q, r = (float(x) for x in omega_B)
    ct = math.cos(theta)
    ct = ct if abs(ct) > 1e-6 else 1e-6
    tt = math.sin(theta) / ct
    sf, cf = math.sin(phi), math.cos(phi)
    return np.array([p + (q * sf + r * cf) * tt, q * cf - r * sf, (q * sf + r * cf) / ct])


class OrnithopterTecs:
    """The autopilot (module doc). cfg: its settings; aero: the flight computer's aerodynamic
    database; limits: the actuators' bounds; mass_kg, gravity_mps2, inertia_kgm2 (3,): the
    nominal aircraft; ts: the control period, s; frequency_tau_s, amplitude_tau_s: the drive's
    lags (the LADRC option's observers take the applied control); initial (5,): the settings
    at t = 0."""

    def __init__(self, cfg: TecsConfig, aero: AeroDatabase, limits: ActuatorLimits, *,
                 mass_kg: float, gravity_mps2: float, inertia_kgm2: Sequence[float],
                 ts: float, frequency_tau_s: float = 0.0, amplitude_tau_s: float = 0.0,
                 initial: Array | None = None):
        self.cfg = cfg
        self.aero = aero
        self.limits = limits
        self.ts = float(ts)
        self.g = float(gravity_mps2)
        self._beat = BeatMean(15, int(math.ceil(1.0 / (_SLOWEST_BEAT_HZ * ts))))
        self.guidance = PathGuidance(cfg.guidance, g=self.g, ts=self.ts)
        self.energy = EnergyControl(cfg.energy, cfg.pitch, cfg.ladrc, aero, limits,
                                    mass_kg=mass_kg, g=self.g, ts=self.ts,
                                    frequency_tau_s=frequency_tau_s)
        self.pitch = PitchControl(cfg.pitch, cfg.ladrc, limits, inertia_kgm2=inertia_kgm2[1],
                                  ts=self.ts)
        self.lateral = LateralControl(cfg.lateral, cfg.ladrc, limits,
                                      inertia_kgm2=inertia_kgm2[0], g=self.g, ts=self.ts,
                                      amplitude_tau_s=amplitude_tau_s)
        # the settings at t = 0 (the actuators' initial states; mid-range when not given)
        self._u0: Array = (0.5 * (limits.lower + limits.upper) if initial is None
                           else np.asarray(initial, dtype=float).copy())
        self._u: Array = self._u0.copy()
        self._f_drive = float(self._u[0])
        self._f_lag = self.ts / (self.ts + frequency_tau_s) if frequency_tau_s > 0 else 1.0

    def reset(self, measurement: Measurement) -> None:
        self._beat.reset()
        self.guidance.reset(measurement.p_W)
        self.energy.reset()
        self.pitch.reset()
        self.lateral.reset()
        self._u = self._u0.copy()
        self._f_drive = float(self._u[0])

    # ---- per period

    def _readings(self, m: Measurement) -> tuple[Array, Array, Array, Array, Array, float]:
        """Beat-mean position, velocity, air-relative velocity (world), Euler angles, body
        rates, and the lag taken back (s)."""
        euler = np.asarray(m.euler, dtype=float)
        v_air_B = getattr(m, "v_air_B", None)
        R = rotation(float(euler[0]), float(euler[1]), float(euler[2]))
        # without an air-data reading the air is taken as still
        v_rel = (-(R @ np.asarray(v_air_B, dtype=float)) if v_air_B is not None
                 else np.asarray(m.v_W, dtype=float))
        raw = np.concatenate([m.p_W, m.v_W, v_rel, euler, m.omega_B])
        n = beat_periods(self._f_drive, self.ts, self._beat.most) if self.cfg.beat.average \
            else 1
        mean = self._beat.push(raw, n)
        lag = 0.5 * (n - 1) * self.ts if self.cfg.beat.lead else 0.0
        p = mean[0:3] + lag * mean[3:6]
        eul = mean[9:12] + lag * euler_rates(mean[9:12], mean[12:15])
        return p, mean[3:6], mean[6:9], eul, mean[12:15], lag

    def update(self, t: float, measurement: Measurement, reference: Reference) -> Command:
        p, v, v_rel, eul, omega, _ = self._readings(measurement)
        air = air_data(v_rel, eul)
        wind_W = v - v_rel
        g_cmd = self.guidance.update(t, p, v, eul, air, wind_W, reference,
                                     climb_limit_mps=self.energy.climb_limit(air.V))
        trim = self.energy.trim(g_cmd, self._u)
        # one set of derivatives a period, at the present condition and the trim's settings
        derivs = self.aero.derivatives(max(air.V, 0.5), trim.settings(), air.alpha, air.beta)
        e_out = self.energy.update(air, float(p[2]), g_cmd, trim, derivs)
        de = self.pitch.update(eul, omega, air, e_out, self.aero, derivs,
                               frequency_hz=self._f_drive)
        delta, dr = self.lateral.update(eul, omega, air, g_cmd, e_out, derivs)
        A = e_out.amplitude_rad
        u = np.array([e_out.frequency_hz, A + delta, A - delta, de, dr])
        u = np.minimum(np.maximum(u, self.limits.lower), self.limits.upper)
        self._u = u
        # the drive's frequency as it follows its command (its first-order slew): the beat
        # window's length and the pitch balance's frequency
        self._f_drive += (float(u[0]) - self._f_drive) * self._f_lag
        euler_ref = np.array([g_cmd.bank_rad, -e_out.pitch_up_rad, float(eul[2])])
        telemetry = {"airspeed_mps": air.V, "alpha_rad": air.alpha, "beta_rad": air.beta,
                     "gamma_rad": air.gamma, "airspeed_cmd_mps": g_cmd.airspeed_mps,
                     "along_track_m": g_cmd.along_track_m, "cross_track_m": g_cmd.cross_track_m,
                     "beta_cmd_rad": self.lateral.beta_cmd,
                     "alpha_trim_rad": e_out.alpha_trim_rad}
        return Command(euler_ref=euler_ref, telemetry=telemetry, actuators=u.copy())
