"""How the MuJoCo plant is actuated (``plant.mujoco.actuation``, docs/design.md §9 and §12).

An actuation mode owns everything between the controller's body wrench demand and MuJoCo's
``ctrl``: the MJCF edits it needs before compilation, its actuator ids, its per-physics-step
kernel, its per-period command and what it reports as delivered. The plant calls one
:class:`Actuation` and never tests the mode's name.

- :class:`WrenchActuation` (``wrench``, the default and the article's assumption): six ideal
  motors at the com give the clipped, optionally lagged body wrench; the wings flap on the
  fixed schedule of ``plant.mujoco.flapping``. Bit for bit the plant of docs/design.md §9.
- :class:`FlappingActuation` (``flapping``): the six motors are removed. The flap drive
  integrates the wing phase ``phase' = 2 pi f`` every physics step (a frequency change never
  makes a wing jump), slews the frequency first order (``frequency_tau_s``), moves each side's
  amplitude first order (``amplitude_tau_s``, about a beat) and drives the flapping hinges
  through their position servos, whose torque is limited (``forcerange``). The tail becomes an
  all-moving elevator (hinge about body y) and rudder (hinge about body z) on position servos
  with ``ctrlrange`` +-range and a slew-rate limit. Per control period the body wrench demand
  goes through the control allocator (:mod:`fwa_mj.plants.flapping`) to the five commands
  (f, A_L, A_R, elevator, rudder).

Each mode is a module of this package (:mod:`.wrench`, :mod:`.flapping`); the wing servos'
work booking they share is :mod:`.servos`, the ``actuators`` history they report
:mod:`.history`.

Sign conventions (docs/design.md §12): elevator > 0 is leading edge up (tail force up, nose-down
moment M_y > 0 in forward flight); rudder > 0 is leading edge right (tail force to the right,
nose-left moment M_z > 0); A_L > A_R gives more lift on the left wing (roll moment M_x > 0 in
forward flight).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from fwa_mj.plants.mujoco.actuation.flapping import FlappingActuation
from fwa_mj.plants.mujoco.actuation.history import actuator_history
from fwa_mj.plants.mujoco.actuation.wrench import WrenchActuation

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.plants.mujoco.plant import MujocoPlant

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["Actuation", "make_actuation", "MODES", "actuator_history"]


class Actuation(Protocol):
    """What the MuJoCo plant asks of an actuation mode (docs/design.md §12)."""

    #: extra floats / ints the mode keeps at the end of the plant's packed buffers
    n_float: int
    n_int: int
    #: which kernel the compiled period loop (:mod:`fwa_mj.plants.mujoco.stepping.loop`) runs
    #: for this mode (KERNEL_WRENCH, KERNEL_FLAPPING); None: the mode steps from Python
    loop_kernel: int | None

    def configure(self, spec: mujoco.MjSpec, sc: Scenario) -> None:
        """Edit the model before it is compiled (actuators, ranges, joints)."""

    def motor_ids(self, model: mujoco.MjModel) -> IntArray:
        """(6,) ids of the body-wrench motors the shared kernel writes (zeros: none)."""

    def bind(self, plant: MujocoPlant, fd: Array, di: IntArray) -> None:
        """Look ids up in the compiled model and fill the mode's part of the buffers."""

    def substep(self, backend: str) -> Callable[..., int]:
        """The per-physics-step kernel ('numba' or 'numpy' aerodynamics)."""

    def stage_kernel(self, backend: str) -> Callable[..., None] | None:
        """The kernel of RK4's stages 1-3 when the inputs are coupled per stage
        (:mod:`fwa_mj.plants.mujoco.stepping.stages`); None: the mode holds its inputs over a
        step."""

    def reset(self) -> None:
        """Actuators at rest, in their nominal state (t = 0)."""

    def after_steps(self) -> None:
        """A run of physics steps has ended (a period, or a held run)."""

    def command(self, t: float, F_B: Array, M_B: Array) -> None:
        """Turn the body wrench demand of the period starting at t into actuator commands."""

    def finish(self, steps: int) -> None:
        """The period's `steps` physics steps are done: update what was delivered."""

    def applied(self) -> tuple[Array, Array]:
        """(F_B (3,) N, M_B (3,) N m) the actuators delivered over the last period."""

    def log_step(self, k: int) -> None:
        """Keep row k of the mode's telemetry."""

    def history(self, n: int) -> dict[str, Any]:
        """The mode's histories, n rows each; every mode gives ``actuators``
        (:func:`actuator_history`), the one form metrics and recordings read."""


def _flapping(sc: Scenario, wind_tunnel: bool) -> FlappingActuation:
    if wind_tunnel:
        return FlappingActuation(sc, None)
    from fwa_mj.plants.mujoco.analysis.tunnel import allocator_for

    return FlappingActuation(sc, allocator_for(sc))


#: the actuation modes by their ``plant.mujoco.actuation`` name: factory(scenario, wind_tunnel)
MODES: dict[str, Callable[[Scenario, bool], Actuation]] = {
    "wrench": lambda sc, wind_tunnel: WrenchActuation(sc),
    "flapping": _flapping,
}


def make_actuation(sc: Scenario, *, wind_tunnel: bool = False) -> Actuation:
    """The actuation mode of the scenario (``plant.mujoco.actuation``). wind_tunnel: a flapping
    plant without an allocator (settings set directly; the map is built on such a plant)."""
    return MODES[sc.plant.mujoco.actuation](sc, wind_tunnel)
