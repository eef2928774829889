"""Path following for the ornithopter autopilot (docs/autopilot.md, "Guidance").

The reference is a point moving along a path (p_ref, v_ref, a_ref). Its horizontal velocity
sets the track frame: t along the path, n to its left (z up). Against the beat-mean position:

- cross track: the lateral acceleration the path needs, its own curvature ``a_ref . n`` fed
  forward plus a second-order loop on the cross-track error and its rate, becomes a bank
  command ``phi = -atan(a_lat / g)`` (a left turn banks the left wing down, phi < 0);
- height: the reference height is shaped by Han's tracking differentiator (article Eq. 15)
  with the vertical acceleration and climb-rate bounds, so a 5 m step becomes a climb the
  aircraft can fly without overshoot; the climb-rate command is the shaped rate plus the
  height error over a time constant;
- along track: the airspeed command is the reference's own air-relative speed plus the
  along-track error over a time constant (a point behind the reference flies faster).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.control.base import Reference
from fwa_mj.control.ladrc_mpc.ladrc import fhan
from fwa_mj.control.ornithopter.config import GuidanceConfig

Array = NDArray[np.float64]

__all__ = ["PathGuidance", "GuidanceCommand"]

#: below this horizontal reference speed the track frame follows the aircraft's heading, m/s
_STILL_MPS = 0.1


@dataclass(frozen=True)
class GuidanceCommand:
    """What the guidance asks of the inner loops this period.

    bank_rad: commanded bank (roll, rad; < 0 left wing down); climb_mps: commanded climb rate
    over the ground; gamma_rad: the air-path climb angle that gives it; airspeed_mps;
    accel_mps2: the reference's along-path acceleration (fed forward); turn_rate_radps: the
    heading rate of a coordinated turn at the commanded bank; along_track_m, cross_track_m,
    height_m: the errors (reference minus aircraft; cross track positive when the path lies to
    the left).
    """

    bank_rad: float
    climb_mps: float
    gamma_rad: float
    airspeed_mps: float
    accel_mps2: float
    turn_rate_radps: float
    along_track_m: float
    cross_track_m: float
    height_m: float


class PathGuidance:
    """Guidance (module doc); g m/s^2, ts the control period, s."""

    def __init__(self, cfg: GuidanceConfig, *, g: float, ts: float):
        self.cfg = cfg
        self.g = g
        self.ts = ts
        self._z_td = 0.0
        self._zdot_td = 0.0
        self._started = False

    def reset(self, p_W: Any) -> None:
        self._z_td = float(p_W[2])
        self._zdot_td = 0.0
        self._started = False

    def _height(self, z_ref: float, zdot_ref: float, vmax: float) -> tuple[float, float]:
        """Shaped height and climb rate (TD with the climb-rate bounds on its own state: vmax
        up, max_climb_mps down)."""
        c = self.cfg
        if not self._started:
            self._started = True
            self._zdot_td = zdot_ref
        ts = self.ts
        z, zd = self._z_td, self._zdot_td
        acc = fhan(z - z_ref, zd - zdot_ref, c.max_vertical_accel_mps2, ts)
        self._z_td = z + ts * zd
        self._zdot_td = max(-c.max_climb_mps, min(vmax, zd + ts * acc))
        # the TD tracks the reference's own rate too (its x2 is the rate error), so a ramp is
        # followed without the lag a position-only TD has; the state at this period's time
        return z, zd

    def update(self, t: float, p: Array, v: Array, euler: Array, air: Any, wind_W: Array,
               ref: Reference, climb_limit_mps: float | None = None) -> GuidanceCommand:
        """The commands of this period; climb_limit_mps: the steepest climb the aircraft can
        hold now (the energy loop's, from the database), which bounds the climb commanded
        with max_climb_mps."""
        c = self.cfg
        up = c.max_climb_mps if climb_limit_mps is None else \
            max(0.0, min(c.max_climb_mps, climb_limit_mps))
        vr, ar = ref.v_W, ref.a_W
        sp = math.hypot(float(vr[0]), float(vr[1]))
        if sp > _STILL_MPS:
            tx, ty = float(vr[0]) / sp, float(vr[1]) / sp
        else:
            tx, ty = math.cos(float(euler[2])), math.sin(float(euler[2]))
        nx, ny = -ty, tx
        ex, ey = float(ref.p_W[0] - p[0]), float(ref.p_W[1] - p[1])
        along, cross = ex * tx + ey * ty, ex * nx + ey * ny
        # cross track -> lateral acceleration -> bank
        w, zeta = c.cross_track_radps, c.cross_track_damping
        dvx, dvy = float(vr[0] - v[0]), float(vr[1] - v[1])
        a_lat = (float(ar[0]) * nx + float(ar[1]) * ny + w * w * cross
                 + 2.0 * zeta * w * (dvx * nx + dvy * ny))
        bank_max = math.radians(c.max_bank_deg)
        bank = max(-bank_max, min(bank_max, -math.atan2(a_lat, self.g)))
        # height
        z_td, zdot_td = self._height(float(ref.p_W[2]), float(vr[2]), up)
        climb = zdot_td + (z_td - float(p[2])) / c.altitude_s
        climb = max(-c.max_climb_mps, min(up, climb))
        # along track -> airspeed
        v_air_ref = np.asarray(vr, dtype=float) - wind_W
        V_ref = math.sqrt(float(v_air_ref @ v_air_ref))
        dV = max(-c.max_airspeed_offset_mps, min(c.max_airspeed_offset_mps,
                                                 along / c.along_track_s))
        V_cmd = max(0.5, V_ref + dV)
        gamma = math.asin(max(-0.5, min(0.5, (climb - float(wind_W[2])) / V_cmd)))
        accel = float(ar[0]) * tx + float(ar[1]) * ty
        turn_rate = -self.g * math.tan(bank) / max(float(air.V), 1.0)
        return GuidanceCommand(bank, climb, gamma, V_cmd, accel, turn_rate, along, cross,
                               z_td - float(p[2]))
