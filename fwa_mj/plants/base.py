"""What every plant provides to the runner (the runner owns the loop; the plant owns its physics).

A plant is stepped one control period at a time with a body wrench held constant over the period
(zero-order hold), or, where its component declares an actuator output
(``PlantComponent.outputs``), with the commands of those actuators. It applies its own actuator
limits (and lag, where it has one), reports what the actuators actually delivered, the true
state and the air's velocity relative to the body. Disturbances reach it as callables.

:class:`Plant` is the protocol the runner uses, every hook of it declared; :class:`PlantBase`
gives the optional hooks their no-op defaults, so a new plant writes only what it has.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from fwa_mj.imu import ImuSamples
from fwa_mj.rotations import vector_to_body

Array = NDArray[np.float64]

__all__ = ["PlantState", "Plant", "PlantBase", "stroke_angle"]


@dataclass
class PlantState:
    """True state of the aircraft's centre of mass.

    p_W (3,) m; v_W (3,) m/s; q_WB (4,) wxyz; omega_B (3,) rad/s (body frame).
    """

    p_W: Array
    v_W: Array
    q_WB: Array
    omega_B: Array

    def copy(self) -> PlantState:
        return PlantState(self.p_W.copy(), self.v_W.copy(), self.q_WB.copy(), self.omega_B.copy())


class Plant(Protocol):
    """The runner's view of a plant: every call the runner makes."""

    #: control period ts the plant is stepped with, s
    control_period_s: float

    def reset(self, state: PlantState) -> None:
        """Put the aircraft in `state` at t = 0."""

    def step(self, t: float, F_B: Array, M_B: Array) -> None:
        """Advance one control period from t with the commanded (3,) F_B (N), (3,) M_B (N m)."""

    def step_actuators(self, t: float, u: Array) -> None:
        """Advance one control period from t with the (k,) commands of the actuator set the
        controller outputs (one its component declares; values beyond a bound are clipped)."""

    def air_velocity_B(self, t: float, state: PlantState) -> Array:
        """(3,) the air's velocity relative to the body at t in `state`, body frame, m/s (the
        plant's own wind minus the body's velocity: a headwind V gives (-V, 0, 0))."""

    def state(self) -> PlantState:
        """The true state now (a copy the caller may keep)."""

    def applied(self) -> tuple[Array, Array]:
        """(F_B, M_B) the actuators delivered over the last period (after limits and lag)."""

    def warnings(self) -> str | None:
        """A reason to stop (non-finite state, simulator warning), or None."""

    def log_step(self, k: int) -> None:
        """Keep row k of the plant's own telemetry (called after each period is flown)."""

    def history(self, n: int) -> dict[str, Any]:
        """The plant's own histories, n rows each (merged into RunResult.extra)."""

    def imu_samples(self) -> ImuSamples | None:
        """The IMU's true samples of the last period (docs/design.md §13), or None."""


class PlantBase:
    """No-op defaults for the optional hooks of :class:`Plant`."""

    control_period_s: float

    def step_actuators(self, t: float, u: Array) -> None:
        """A plant that takes only a body wrench: never called (the loader refuses an
        actuator output its component does not declare)."""
        raise NotImplementedError(f"{type(self).__name__} takes no actuator commands")

    def air_velocity_B(self, t: float, state: PlantState) -> Array:
        """Still air by default: -R_WB^T v_W."""
        return vector_to_body(state.q_WB, -state.v_W)

    def warnings(self) -> str | None:
        """Nothing to report by default."""
        return None

    def log_step(self, k: int) -> None:
        """No per-period telemetry by default."""

    def history(self, n: int) -> dict[str, Any]:
        """No histories of its own by default."""
        return {}

    def imu_samples(self) -> ImuSamples | None:
        """No IMU by default."""
        return None


def stroke_angle(t: Array, *, amplitude_rad: float, bias_rad: float, frequency_hz: float,
                 hold: bool) -> Array:
    """(n,) scheduled stroke angle phi_w(t) = A sin(2 pi f t) + bias, rad
    (docs/design.md §9); the bias alone when the wings are held."""
    t = np.asarray(t, float)
    if hold:
        return np.full(t.shape, bias_rad)
    return amplitude_rad * np.sin(2.0 * math.pi * frequency_hz * t) + bias_rad
