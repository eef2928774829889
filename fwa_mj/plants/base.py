"""What every plant provides to the runner (the runner owns the loop; the plant owns its physics).

A plant is stepped one control period at a time with a body wrench held constant over the period
(zero-order hold). It applies its own actuator limits (and lag, where it has one), reports what
the actuators actually delivered, and reports the true state. Disturbances reach it as callables.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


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
    """The runner's view of a plant."""

    #: control period ts the plant is stepped with, s
    control_period_s: float

    def reset(self, state: PlantState) -> None:
        """Put the aircraft in `state` at t = 0."""

    def step(self, t: float, F_B: Array, M_B: Array) -> None:
        """Advance one control period from t with the commanded (3,) F_B (N), (3,) M_B (N m)."""

    def state(self) -> PlantState:
        """The true state now (a copy the caller may keep)."""

    def applied(self) -> tuple[Array, Array]:
        """(F_B, M_B) the actuators delivered over the last period (after limits and lag)."""

    def warnings(self) -> str | None:
        """A reason to stop (non-finite state, simulator warning), or None."""
