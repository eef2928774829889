"""A worked example of a controller that flies the ornithopter by its actuators.

    plant:
      kind: mujoco
      mujoco: {actuation: flapping}
    controller:
      kind: custom
      entry: "../examples/flapping_level.py:LevelFlight"
      output: flapping      # Command(actuators=(f Hz, A_L, A_R, elevator, rudder rad))

It holds the level trim that the aircraft's wrench map gives at the reference's speed, with
one simple loop per axis: the flap frequency for height, pitch (by the elevator) for speed, bank
(by differential amplitude) for the cross-track error, the rudder against sideslip. At 5 m/s
this aircraft flies on the back side of its power curve, where height answers the power and
speed the pitch, hence that pairing. Everything it knows comes from its context
(:class:`fwa_mj.control.base.ControllerContext`): ``actuators`` (bounds, values at t = 0),
``aero_database`` (the map, asked only ``wrench(V, u)``) and the nominal mass and inertia. The
loops see means of the readings over the last wingbeat (the wings shake the body at the flap
frequency), and the airspeed from the air-data reading ``Measurement.v_air_B``.

Deliberately simple: it is here to show the actuator path. On the whole of
``flapping_cruise`` (20 s, the side gust included, truth state) it measured 0.26 m position
RMSE, 0.09 m cross-track RMSE, no actuator at a bound (``fwa-mj run flapping_cruise --entry
examples/flapping_level.py:LevelFlight --set controller.output=flapping``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fwa_mj.control.base import Command, ControllerContext, Measurement, Reference

#: (f Hz, A rad, elevator rad) steps of the finite differences on the map
_STEP = np.array([0.05, math.radians(0.5), math.radians(0.5)])
#: the loops' gains (params may set any of them)
DEFAULTS = {
    "height_gain_hz_per_m": 0.5,         # flap frequency per m of height error
    "climb_gain_hz_per_mps": 0.8,        # ... per m/s of climb-rate error
    "height_integral_hz_per_m_s": 0.2,   # ... per m s of its integral
    "along_track_gain_per_s": 0.3,       # airspeed command per m of along-track error
    "speed_gain_rad_per_mps": 0.1,       # pitch command (nose down) per m/s of airspeed error
    "max_pitch_deg": 10.0,
    "pitch_radps": 6.0,                  # natural frequency of the pitch loop
    "pitch_integral_per_s": 1.0,         # its integral corner
    "bank_gain_rad_per_m": 0.05,         # bank command per m of cross-track error
    "bank_rate_gain_rad_per_mps": 0.15,  # ... per m/s of cross-track rate
    "max_bank_deg": 20.0,
    "roll_gain_Nm_per_rad": 0.9,         # roll moment per rad of bank error
    "sideslip_gain_Nm_per_rad": 0.1,     # yaw moment per rad of sideslip
}


class LevelFlight:
    """Level-trim hold with one loop per axis (module doc); params: any of :data:`DEFAULTS`."""

    output = "flapping"  # what update() returns; the scenario's controller.output must agree

    def __init__(self, params: dict[str, Any], ctx: ControllerContext):
        unknown = set(params) - set(DEFAULTS)
        if unknown:
            raise ValueError(f"LevelFlight: unknown params {sorted(unknown)}")
        if ctx.actuators is None or ctx.aero_database is None:
            raise ValueError("LevelFlight commands the flapping actuators: set "
                             "controller.output: flapping (plant.mujoco.actuation: flapping)")
        self.p = {k: float(v) for k, v in {**DEFAULTS, **params}.items()}
        self.ctx = ctx
        self.map = ctx.aero_database
        self.lower, self.upper = ctx.actuators.lower, ctx.actuators.upper
        self.u = ctx.actuators.initial
        self.ts = ctx.control_period_s
        self.trim: np.ndarray | None = None  # (f, A, elevator) of the level trim
        self.V_trim = 0.0
        self.reset_loops()

    def reset_loops(self) -> None:
        self.window: list[np.ndarray] = []
        self.height_integral = 0.0
        self.pitch_integral = 0.0

    # ---- the map

    def _wrench(self, V: float, f: float, A: float, de: float, delta: float = 0.0,
                dr: float = 0.0) -> np.ndarray:
        """(6,) the map's mean wrench with amplitudes A +- delta (left, right)."""
        u = np.clip(np.array([f, A + delta, A - delta, de, dr]), self.lower, self.upper)
        return np.asarray(self.map.wrench(V, u))

    def _slope(self, i: int, V: float, f: float, A: float, de: float, what: str,
               h: float = math.radians(1.0)) -> float:
        """d(wrench[i]) / d(setting `what`: 'delta' or 'rudder') by central differences."""
        key = "delta" if what == "delta" else "dr"
        plus = self._wrench(V, f, A, de, **{key: +h})[i]
        minus = self._wrench(V, f, A, de, **{key: -h})[i]
        return float(plus - minus) / (2 * h)

    def _level_trim(self, V: float) -> np.ndarray:
        """(f, A, elevator): thrust = drag, lift = weight, no pitching moment, body level
        (Newton's method on the map with finite differences)."""
        weight = self.ctx.mass_kg * self.ctx.gravity_mps2
        lo = self.lower[[0, 1, 3]]
        hi = self.upper[[0, 1, 3]]

        def residual(x: np.ndarray) -> np.ndarray:
            w = self._wrench(V, *x)
            return np.array([w[0], w[2] - weight, 10.0 * w[4]])  # moments per 0.1 m

        x = np.array([self.u[0], self.u[1], 0.0])
        for _ in range(30):
            r = residual(x)
            J = np.column_stack([(residual(x + step) - r) / step[i]
                                 for i, step in enumerate(np.diag(_STEP))])
            x = np.clip(x - np.linalg.lstsq(J, r, rcond=None)[0], lo, hi)
        return x

    # ---- per period

    def reset(self, measurement: Measurement) -> None:
        self.reset_loops()

    def _beat_mean(self, reading: np.ndarray) -> np.ndarray:
        """The mean of the readings over the last wingbeat (at the frequency commanded)."""
        self.window.append(reading)
        del self.window[:-max(1, int(round(1.0 / (float(self.u[0]) * self.ts))))]
        return np.mean(self.window, axis=0)

    def update(self, t: float, measurement: Measurement, reference: Reference) -> Command:
        m, p = measurement, self.p
        v_ref = np.array([reference.v_W[0], reference.v_W[1], 0.0])
        if self.trim is None:  # at the reference's speed when the flight starts
            self.V_trim = float(np.linalg.norm(v_ref))
            self.trim = self._level_trim(self.V_trim)
        f0, A0, de0 = self.trim
        air = m.v_air_B if m.v_air_B is not None else -m.v_W
        mean = self._beat_mean(np.concatenate([m.p_W, m.v_W, m.euler, m.omega_B, air]))
        p_W, v_W, (phi, theta, _), q, v_air = (mean[0:3], mean[3:6], mean[6:9], mean[10],
                                                mean[12:15])
        V = max(float(np.linalg.norm(v_air)), 0.5)

        # the errors along and across the reference's direction, and in height
        track = v_ref / max(float(np.linalg.norm(v_ref)), 1e-6)
        left = np.array([-track[1], track[0], 0.0])
        e = reference.p_W - p_W
        e_along, e_cross = float(e @ track), float(e @ left)

        # height by the flap frequency
        self.height_integral = float(np.clip(self.height_integral + e[2] * self.ts, -2, 2))
        f = (f0 + p["height_gain_hz_per_m"] * e[2]
             + p["climb_gain_hz_per_mps"] * (reference.v_W[2] - v_W[2])
             + p["height_integral_hz_per_m_s"] * self.height_integral)

        # speed by pitch (theta > 0 is nose down: nose down to speed up), pitch by the
        # elevator (> 0: nose-down moment) about the map's trim; the integral finds the
        # free-flight balance, which differs from the held-body map's (docs/design.md §12)
        V_cmd = self.V_trim + float(np.clip(p["along_track_gain_per_s"] * e_along, -0.5, 0.5))
        max_pitch = math.radians(p["max_pitch_deg"])
        theta_cmd = float(np.clip(p["speed_gain_rad_per_mps"] * (V_cmd - V), -max_pitch,
                                  max_pitch))
        self.pitch_integral = float(np.clip(self.pitch_integral + (theta_cmd - theta) * self.ts,
                                            -0.2, 0.2))
        wn = p["pitch_radps"]
        M_y = self.ctx.inertia_kgm2[1] * (
            wn * wn * (theta_cmd - theta + p["pitch_integral_per_s"] * self.pitch_integral)
            - 2.0 * 0.8 * wn * q)
        dM_dde = (self._wrench(V, f, A0, de0 + _STEP[2])[4]
                  - self._wrench(V, f, A0, de0 - _STEP[2])[4]) / (2 * _STEP[2])
        de = de0 + M_y / dM_dde

        # cross-track error by bank (phi > 0: right wing down), bank by differential
        # amplitude; the airframe's own roll damping (about 0.3 N m s/rad) is the rate term
        max_bank = math.radians(p["max_bank_deg"])
        phi_cmd = -float(np.clip(p["bank_gain_rad_per_m"] * e_cross
                                 + p["bank_rate_gain_rad_per_mps"]
                                 * float((reference.v_W - v_W) @ left), -max_bank, max_bank))
        delta = (p["roll_gain_Nm_per_rad"] * (phi_cmd - phi)
                 / self._slope(3, V, f, A0, de, "delta"))

        # the rudder against sideslip: beta > 0 with the air from the right (v_air_B is the
        # air's velocity relative to the body, y left); M_z < 0 turns the nose right, into it
        beta = math.asin(max(-1.0, min(1.0, float(v_air[1]) / V)))
        dr = -p["sideslip_gain_Nm_per_rad"] * beta / self._slope(5, V, f, A0, de, "rudder")

        self.u = np.clip(np.array([f, A0 + delta, A0 - delta, de, dr]), self.lower,
                         self.upper)
        return Command(actuators=self.u.copy(),
                       euler_ref=np.array([phi_cmd, theta_cmd, float(m.euler[2])]),
                       telemetry={"airspeed_mps": V, "sideslip_rad": beta})
