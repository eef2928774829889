"""The controller protocol: what the rig asks of any controller, the article's or the user's.

A controller is a plain object with ``reset(measurement)`` and
``update(t, measurement, reference) -> Command``. It never sees the simulator. It is built from
``(params, context)``: its own parameters and a :class:`ControllerContext` holding what a flight
computer would know (nominal aircraft, actuator limits, control period; for a controller that
commands actuators, the actuators and the aircraft's aerodynamic database).

What a controller outputs is declared, by its component (``ControllerComponent.output``, or
``controller.output`` for the ``custom`` controller), and checked against the plant at load
time (docs/design.md, "Components"): :data:`WRENCH`, a body wrench (``Command.F_B``,
``Command.M_B``) that the plant's actuators (or its allocator) deliver as well as they can, or
the name of an actuator set the plant describes (:class:`ActuatorSet`; ``Command.actuators``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = ["WRENCH", "Measurement", "Reference", "SignalInterrupt", "Command", "Actuator",
           "ActuatorSet", "ControllerContext", "Controller"]

#: the output of a controller that asks for a body wrench (F_B, M_B); any other output is the
#: name of an actuator set (:class:`ActuatorSet`)
WRENCH = "wrench"


@dataclass
class Measurement:
    """What the sensors report at time t (true values plus the rig's seeded noise).

    p_W (3,) m; v_W (3,) m/s; euler (3,) rad (roll, pitch, yaw); omega_B (3,) rad/s;
    applied_F_B (3,) N and applied_M_B (3,) N m: the wrench the actuators delivered over the
    previous control period (actuator feedback; zeros at t = 0). v_air_B (3,) m/s: the air
    data, the air's velocity relative to the body in the body frame (a headwind V reads
    (-V, 0, 0); the plant's own wind, with the scenario's ``noise.air_velocity_sigma_mps``);
    None only in a Measurement built by hand without it.
    """

    t: float
    p_W: Array
    v_W: Array
    euler: Array
    omega_B: Array
    applied_F_B: Array
    applied_M_B: Array
    v_air_B: Array | None = None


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
    """A controller's output for one control period: a body wrench or actuator commands, as
    the controller's declared output says (the module doc; anything else ends the run as
    invalid).

    F_B (3,) N and M_B (3,) N m: body force and moment asked of the actuators (output
    :data:`WRENCH`). actuators (k,): the command of each actuator of the declared
    :class:`ActuatorSet`, in its order and units (e.g. the flapping mode's f Hz, A_L, A_R,
    elevator, rudder rad); a value beyond its bound is clipped by the plant and counted.
    Optional, recorded when present: euler_ref (3,) rad, the attitude the controller aims at
    (the attitude error metrics need it); U_W (3,) m/s^2, a cascaded controller's virtual
    acceleration; telemetry: the controller's own signals by name (its component declares
    them, :class:`fwa_mj.registry.Telemetry`; an undeclared numeric one is recorded too).
    failed: set when the controller cannot go on (e.g. an MPC failure streak).
    """

    F_B: Array | None = None
    M_B: Array | None = None
    euler_ref: Array | None = None
    U_W: Array | None = None
    telemetry: Mapping[str, Any] | None = None
    failed: str | None = None
    actuators: Array | None = None


@dataclass(frozen=True)
class Actuator:
    """One actuator a controller can command, as its flight computer knows it.

    name; unit of its command and state; lower, upper: the range a command is clipped to;
    initial: its state at t = 0. How its state follows the command: time_constant_s, a first
    order lag (None: none); rate_limit_per_s, the largest rate of its state, unit per second
    (None: none); doc says the rest in words (e.g. a servo's own bandwidth, a torque limit
    that makes the drive lag).
    """

    name: str
    unit: str
    lower: float
    upper: float
    initial: float
    time_constant_s: float | None = None
    rate_limit_per_s: float | None = None
    doc: str = ""


@dataclass(frozen=True)
class ActuatorSet:
    """The actuators of a controller output other than :data:`WRENCH`, in command order.

    name: the output's name (what a controller declares, e.g. ``flapping``); doc: what they
    are. The arrays below are (k,) in that order.
    """

    name: str
    actuators: tuple[Actuator, ...]
    doc: str = ""

    def __len__(self) -> int:
        return len(self.actuators)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.actuators)

    @property
    def units(self) -> tuple[str, ...]:
        return tuple(a.unit for a in self.actuators)

    @property
    def lower(self) -> Array:
        return np.array([a.lower for a in self.actuators], dtype=float)

    @property
    def upper(self) -> Array:
        return np.array([a.upper for a in self.actuators], dtype=float)

    @property
    def initial(self) -> Array:
        return np.array([a.initial for a in self.actuators], dtype=float)


@dataclass(frozen=True)
class ControllerContext:
    """What a flight computer knows: nominal aircraft, limits and the control period.

    output: what the controller is declared to output (:data:`WRENCH` or an actuator set's
    name). For an actuator output the plant's component describes the rest: actuators, the
    :class:`ActuatorSet` (names, units, bounds, dynamics, values at t = 0); aero_database, the
    aircraft's aerodynamic database as the flight computer has it (for the flapping actuators
    the cycle-averaged wrench map, :class:`fwa_mj.plants.flapping.wrench_map.WrenchMap`, built
    with ``plant.mujoco.allocation.coefficients`` when the scenario gives them: the flight
    computer's model, not the plant's), or None. Both None for a wrench output.
    """

    mass_kg: float
    gravity_mps2: float
    inertia_kgm2: tuple[float, float, float]
    force_limit_N: tuple[float, float, float]
    moment_limit_Nm: tuple[float, float, float]
    control_period_s: float
    extra: dict[str, Any] = field(default_factory=dict)
    output: str = WRENCH
    actuators: ActuatorSet | None = None
    aero_database: Any = None


@runtime_checkable
class Controller(Protocol):
    """Any controller the rig can fly."""

    def reset(self, measurement: Measurement) -> None:
        """Initialise internal states from the first measurement."""

    def update(self, t: float, measurement: Measurement, reference: Reference) -> Command:
        """The command for the control period starting at t."""
