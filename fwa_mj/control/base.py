"""The controller protocol: what the rig asks of any controller, the article's or the user's.

A controller is a plain object with ``reset(measurement)`` and
``update(t, measurement, reference) -> Command``. It never sees the simulator. It is built from
``(params, context)``: its own parameters and a :class:`ControllerContext` holding what a flight
computer would know (nominal aircraft, actuator limits, control period).
"""

from __future__ import annotations

from collections.abc import Mapping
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


class SignalInterrupt(KeyboardInterrupt):
    """Raise from a controller whose code caught a real SIGINT itself (OSQP installs its own
    handler during a solve, so the rig's stop flag never sees that Ctrl-C): the run ends as
    interrupted. Any other KeyboardInterrupt a controller raises while no signal arrived is a
    bug in the controller and ends the run as invalid (fwa_mj/sim.py)."""


@dataclass
class Command:
    """A controller's output for one control period.

    F_B (3,) N and M_B (3,) N m: body force and moment asked of the actuators.
    Optional, recorded when present: euler_ref (3,) rad, the attitude the controller aims at
    (the attitude error metrics need it); U_W (3,) m/s^2, a cascaded controller's virtual
    acceleration; telemetry: the controller's own signals by name (its component declares
    them, :class:`fwa_mj.registry.Telemetry`; an undeclared numeric one is recorded too).
    failed: set when the controller cannot go on (e.g. an MPC failure streak).
    """

    F_B: Array
    M_B: Array
    euler_ref: Array | None = None
    U_W: Array | None = None
    telemetry: Mapping[str, Any] | None = None
    failed: str | None = None
    actuators: Array | None = None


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
