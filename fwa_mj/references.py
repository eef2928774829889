"""Position references: each answers ``sample(t) -> Reference`` (p, v, a in the world frame).

Kinds: step, helix (docs/design.md §8 spiral), lissajous (circle, ellipse, figure-8 as special
cases), figure8, waypoints (minimum-jerk segments, at rest at each waypoint).
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from fwa_mj.config import (
    CruiseRef,
    FigureEightRef,
    HelixRef,
    LissajousRef,
    StepRef,
    WaypointsRef,
)
from fwa_mj.control.base import Reference

Array = NDArray[np.float64]

__all__ = ["Trajectory", "make_reference", "StepTrajectory", "HelixTrajectory",
           "LissajousTrajectory", "WaypointTrajectory"]


class Trajectory(Protocol):
    def sample(self, t: float) -> Reference:
        """Position (m), velocity (m/s) and acceleration (m/s^2) at t (s)."""


class StepTrajectory:
    """`start` before `time_s`, `target` from then on (velocity and acceleration zero)."""

    def __init__(self, cfg: StepRef):
        self._start = np.asarray(cfg.start_m, float)
        self._target = np.asarray(cfg.target_m, float)
        self._t = cfg.time_s
        self._zero = np.zeros(3)

    def sample(self, t: float) -> Reference:
        p = self._target if t >= self._t else self._start
        return Reference(p.copy(), self._zero.copy(), self._zero.copy())


class CruiseTrajectory:
    """Straight flight with a height step and a speed step (:class:`fwa_mj.config.CruiseRef`).

    Along the heading: s(t) = V t + dV (t - t_v) for t >= t_v; height z0 + vz t + dh for
    t >= t_h. The steps are steps of the reference (its acceleration is zero away from them);
    a controller shapes them into something its aircraft can fly.
    """

    def __init__(self, cfg: CruiseRef):
        h = math.radians(cfg.heading_deg)
        self._dir = np.array([math.cos(h), math.sin(h), 0.0])
        self._p0 = np.asarray(cfg.start_m, float)
        self._V, self._vz = cfg.speed_mps, cfg.climb_mps
        self._dh, self._th = cfg.height_step_m, cfg.height_step_time_s
        self._dV, self._tv = cfg.speed_step_mps, cfg.speed_step_time_s

    def sample(self, t: float) -> Reference:
        late = t - self._tv
        s = self._V * t + (self._dV * late if late >= 0 else 0.0)
        V = self._V + (self._dV if late >= 0 else 0.0)
        z = self._vz * t + (self._dh if t >= self._th else 0.0)
        p = self._p0 + s * self._dir + np.array([0.0, 0.0, z])
        v = V * self._dir + np.array([0.0, 0.0, self._vz])
        return Reference(p, v, np.zeros(3))


class HelixTrajectory:
    """x = cx + r cos(w t + ph), y = cy + r sin(w t + ph), z = cz + vz t (docs/design.md §8)."""

    def __init__(self, cfg: HelixRef):
        self._r, self._w, self._vz = cfg.radius_m, cfg.omega_radps, cfg.climb_mps
        self._c = np.asarray(cfg.center_m, float)
        self._ph = cfg.phase_rad

    def sample(self, t: float) -> Reference:
        r, w = self._r, self._w
        th = w * t + self._ph
        c, s = math.cos(th), math.sin(th)
        p = self._c + np.array([r * c, r * s, self._vz * t])
        v = np.array([-r * w * s, r * w * c, self._vz])
        a = np.array([-r * w * w * c, -r * w * w * s, 0.0])
        return Reference(p, v, a)


class LissajousTrajectory:
    """p_i = c_i + A_i sin(2 pi t / T_i + ph_i) per axis."""

    def __init__(self, amplitude: Array, period: Array, phase: Array, center: Array):
        self._A = np.asarray(amplitude, float)
        self._w = 2.0 * math.pi / np.asarray(period, float)
        self._ph = np.asarray(phase, float)
        self._c = np.asarray(center, float)

    @classmethod
    def from_config(cls, cfg: LissajousRef) -> LissajousTrajectory:
        return cls(np.array(cfg.amplitude_m), np.array(cfg.period_s), np.array(cfg.phase_rad),
                   np.array(cfg.center_m))

    @classmethod
    def figure8(cls, cfg: FigureEightRef) -> LissajousTrajectory:
        T = cfg.period_s
        a = cfg.size_m
        return cls(np.array([a, a / 2.0, 0.0]), np.array([T, T / 2.0, T]), np.zeros(3),
                   np.array(cfg.center_m))

    def sample(self, t: float) -> Reference:
        th = self._w * t + self._ph
        s, c = np.sin(th), np.cos(th)
        return Reference(self._c + self._A * s, self._A * self._w * c,
                         -self._A * self._w * self._w * s)


class WaypointTrajectory:
    """Minimum-jerk segments between consecutive waypoints, each `segment_s` long.

    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (zero velocity and acceleration at both ends);
    the last waypoint is held after the final segment.
    """

    def __init__(self, cfg: WaypointsRef):
        self._P = np.asarray(cfg.points_m, float)
        self._T = cfg.segment_s

    def sample(self, t: float) -> Reference:
        n_seg = len(self._P) - 1
        k = int(t // self._T) if t > 0 else 0
        if k >= n_seg:
            return Reference(self._P[-1].copy(), np.zeros(3), np.zeros(3))
        tau = (t - k * self._T) / self._T
        d = self._P[k + 1] - self._P[k]
        s = tau ** 3 * (10 - 15 * tau + 6 * tau * tau)
        ds = 30 * tau * tau * (1 - tau) ** 2 / self._T
        dds = 60 * tau * (1 - tau) * (1 - 2 * tau) / self._T ** 2
        return Reference(self._P[k] + s * d, ds * d, dds * d)


def make_reference(cfg: object) -> Trajectory:
    """The trajectory for a reference config section."""
    if isinstance(cfg, StepRef):
        return StepTrajectory(cfg)
    if isinstance(cfg, HelixRef):
        return HelixTrajectory(cfg)
    if isinstance(cfg, CruiseRef):
        return CruiseTrajectory(cfg)
    if isinstance(cfg, LissajousRef):
        return LissajousTrajectory.from_config(cfg)
    if isinstance(cfg, FigureEightRef):
        return LissajousTrajectory.figure8(cfg)
    if isinstance(cfg, WaypointsRef):
        return WaypointTrajectory(cfg)
    raise TypeError(f"no trajectory for {type(cfg).__name__}")
