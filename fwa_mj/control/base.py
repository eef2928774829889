"""The controller protocol: what the rig asks of any controller, the article's or the user's.

A controller is a plain object with ``reset(measurement)`` and
``update(t, measurement, reference) -> Command``. It never sees the simulator. It is built from
``(params, context)``: its own parameters and a :class:`ControllerContext` holding what a flight
computer would know (nominal aircraft, actuator limits, control period).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass
class Measurement:
    """What the sensors report at time t (true values plus the rig's seeded noise).

    p_W (3,) m; v_W (3,) m/s; euler (3,) rad (roll, pitch, yaw); omega_B (3,) rad/s;
    applied_F_B (3,) N and applied_M_B (3,) N m: the wrench the actuators delivered over the
    previous control period (actuator feedback; zeros at t = 0).
    """

    t: float
    p_W: Array
    v_W: Array
    euler: Array
    omega_B: Array
    applied_F_B: Array
    applied_M_B: Array


@dataclass
class Reference:
    """Desired position and its first two derivatives at time t (world frame, m, m/s, m/s^2)."""

    p_W: Array
    v_W: Array
    a_W: Array


@dataclass
class MpcStats:
    """One attitude-QP solve: status name, iterations, wall time and whether it fell back."""

    status: str
    iterations: int
    solve_s: float
    fallback: bool


@dataclass
class Command:
    """A controller's output for one control period.

    F_B (3,) N and M_B (3,) N m: body force and moment asked of the actuators.
    The optional fields are telemetry the runner records when present: eso_z (3, 3) LESO
    states [z1, z2, z3] per channel x/y/z; U_W (3,) virtual control, m/s^2; euler_ref (3,) rad;
    mpc: the attitude solve's statistics.
    """

    F_B: Array
    M_B: Array
    euler_ref: Array | None = None
    U_W: Array | None = None
    eso_z: Array | None = None
    mpc: MpcStats | None = None
    failed: str | None = None  # set when the controller cannot go on (e.g. MPC failure streak)


@dataclass(frozen=True)
class ControllerContext:
    """What a flight computer knows: nominal aircraft, limits and the control period."""

    mass_kg: float
    gravity_mps2: float
    inertia_kgm2: tuple[float, float, float]
    force_limit_N: tuple[float, float, float]
    moment_limit_Nm: tuple[float, float, float]
    control_period_s: float
    extra: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class Controller(Protocol):
    """Any controller the rig can fly."""

    def reset(self, measurement: Measurement) -> None:
        """Initialise internal states from the first measurement."""

    def update(self, t: float, measurement: Measurement, reference: Reference) -> Command:
        """The command for the control period starting at t."""
