"""The wrench actuation mode (``plant.mujoco.actuation: wrench``, the default and the article's
assumption; docs/design.md §9): six ideal motors at the com give the clipped, optionally
lagged body wrench, while the wings flap on the fixed schedule of ``plant.mujoco.flapping``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from fwa_mj._jit import jit
from fwa_mj.plants.mujoco.actuation.history import actuator_history
from fwa_mj.plants.mujoco.actuation.servos import (
    _D_DT,
    _D_HAVE_PREV,
    _D_LEN,
    _D_SCHEME,
    _D_TLIM,
    _D_WORK,
    _DI_LEN,
    RK4_WEIGHTS,
    SCHEME_STAGES,
    _bind_servo,
    _hold_target_nb,
    _stage_power_nb,
    servo_scheme,
)
from fwa_mj.plants.mujoco.model.check import MOTORS, SERVO_JOINTS
from fwa_mj.plants.mujoco.stepping.kernels import actuate, air_and_disturbance, servo_targets
from fwa_mj.plants.mujoco.stepping.layout import IB_NSERVO, IB_SERVO_ACT

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.plants.mujoco.plant import MujocoPlant

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["WrenchActuation", "KERNEL_WRENCH"]

_MOTORS = MOTORS  # the six body-wrench motors (names shared with model/check.py)
#: this mode's kernels in the per-step evaluation (fwa_mj/plants/mujoco/stepping/evaluate.py)
KERNEL_WRENCH = 0


class WrenchActuation:
    """Six ideal motors at the com (docs/design.md §9): limits and optional first-order lag.

    The wings flap on the schedule's servos; their work is booked per physics step as the
    flapping mode books it (the servos' booking, in :func:`step_wrench`), so the wing power
    both modes report is the same accounting: the work of the period's steps over its
    length."""

    kernel = KERNEL_WRENCH

    def __init__(self, sc: Scenario):
        lim = sc.plant.limits
        self._F_lim = np.asarray(lim.force_N, dtype=float)
        self._M_lim = np.asarray(lim.moment_Nm, dtype=float)
        self._applied = np.zeros(6)
        self._demand = np.zeros(6)
        self._rows: dict[str, list[Array]] = {}

    def configure(self, spec: mujoco.MjSpec, sc: Scenario) -> None:
        lim = sc.plant.limits
        for name, value in zip(_MOTORS, (*lim.force_N, *lim.moment_Nm), strict=True):
            act = spec.actuator(name)
            act.ctrlrange = np.array([-value, value])
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE

    def motor_ids(self, model: mujoco.MjModel) -> IntArray:
        return np.array([model.actuator(n).id for n in _MOTORS], dtype=np.int64)

    def bind(self, plant: MujocoPlant) -> tuple[Array, IntArray]:
        self._cmd = plant._cmd
        self._applied_sum = plant._applied_sum
        fd, di = np.zeros(_D_LEN), np.zeros(_DI_LEN, dtype=np.int64)
        self._plant, self._fd, self._di = plant, fd, di
        self._dt = plant.timestep_s
        self._power_W = np.zeros(2)
        m = plant.model
        names = list(plant._joint_qadr)  # empty when the wings are held
        if names and names != list(SERVO_JOINTS):
            raise ValueError(f"the wing servos must be {', '.join(SERVO_JOINTS)}, in this "
                             "order (the work booking indexes them)")
        for i, name in enumerate(names):
            a = _bind_servo(m, fd, di, i, name)
            if int(plant._servo_act[i]) != a.id:
                raise ValueError("the schedule's servo actuators are not in joint order")
        fd[_D_DT] = self._dt
        fd[_D_TLIM] = math.inf  # the schedule's servos have no torque limit
        fd[_D_SCHEME] = SCHEME_STAGES if plant.stage_coupled else servo_scheme(m)
        return fd, di

    def reset(self) -> None:
        self._applied[:] = 0.0
        self._rows = {}
        self._fd[_D_HAVE_PREV] = 0.0
        self._fd[_D_WORK:_D_WORK + 4] = 0.0
        self._power_W[:] = 0.0

    def command(self, t: float, F_B: Array, M_B: Array) -> None:
        self._demand[0:3], self._demand[3:6] = F_B, M_B
        np.minimum(np.maximum(F_B, -self._F_lim), self._F_lim, out=self._cmd[0:3])
        np.minimum(np.maximum(M_B, -self._M_lim), self._M_lim, out=self._cmd[3:6])
        self._applied_sum[:] = 0.0
        self._fd[_D_WORK:_D_WORK + 4] = 0.0

    def command_actuators(self, t: float, u: Array) -> None:
        """The six motors take a body wrench only (the loader refuses an actuator output on
        this mode: ``PlantComponent.outputs``)."""
        raise NotImplementedError("actuation: wrench takes a body wrench only")

    def finish(self, steps: int) -> None:
        if steps:
            self._applied[:] = self._applied_sum / steps
            w = self._fd[_D_WORK:_D_WORK + 4]
            scale = 1.0 / (steps * self._dt)
            self._power_W[0] = (w[0] + w[2]) * scale  # left wing: flap + feathering servo
            self._power_W[1] = (w[1] + w[3]) * scale

    def applied(self) -> tuple[Array, Array]:
        return self._applied[0:3].copy(), self._applied[3:6].copy()

    def power_W(self) -> Array:
        """(2,) the left and right wing servos' mean power over the last period, W."""
        return self._power_W.copy()

    def log_step(self, k: int) -> None:
        """The motors' demand, delivered wrench and residual (demand beyond the limits) of
        the period, and each wing's servo power over it (work booked per step / period)."""
        rows = self._rows
        rows.setdefault("command", []).append(self._demand.copy())
        rows.setdefault("achieved", []).append(self._applied.copy())
        rows.setdefault("residual", []).append(self._demand - self._cmd)
        rows.setdefault("wing_power_W", []).append(self._power_W.copy())

    def history(self, n: int) -> dict[str, Any]:
        """actuators (:func:`actuator_history`): the six motors Fx ... Mz, no rate limits;
        wing_power_W: each wing's servo work over the period (booked per physics step,
        :func:`_book_work`) divided by its length, as in the flapping mode."""
        lim = np.r_[self._F_lim, self._M_lim]
        return {"actuators": actuator_history(_MOTORS, ("N",) * 3 + ("N m",) * 3, -lim, lim,
                                              self._rows, n)}


def _book_schedule_servos(fd: Array, di: IntArray, ib: IntArray, ctrl: Array, qpos: Array,
                          qvel: Array) -> None:
    """The wrench mode's servo work at a step's first evaluation: keep the targets the
    schedule wrote into ctrl for this step, whose work is booked when the step ends
    (:func:`fwa_mj.plants.mujoco.actuation.servos._book_work`; nothing when the wings are
    held); with the targets evaluated per stage (SCHEME_STAGES), book this step's first stage
    (:func:`_stage_power`; :func:`stage_wrench` books the other three)."""
    if ib[IB_NSERVO] == 0:
        return
    if fd[_D_SCHEME] == SCHEME_STAGES:
        _stage_power_nb(fd, di, ib, ctrl, qpos, qvel, RK4_WEIGHTS[0])
        return
    for i in range(4):
        _hold_target_nb(fd, di, i, ctrl[ib[IB_SERVO_ACT + i]], qpos, qvel)
    fd[_D_HAVE_PREV] = 1.0


_book_schedule_servos_nb = jit(_book_schedule_servos)


def _step_wrench(tk: float, row: Array, aero: bool, fb: Array, ib: IntArray, ff: Array,
                 fd: Array, di: IntArray, elem_i: IntArray, elem_f: Array, wind: Array,
                 elem_out: Array, parts: Array, ctrl: Array, qpos: Array, qvel: Array,
                 site_xpos: Array, site_xmat: Array, xipos: Array, cvel: Array,
                 subtree_com: Array, xfrc: Array) -> None:
    """A physics step's first evaluation in the wrench mode, at the step's start time tk and
    state: the schedule's servo targets and the motors (:func:`actuate`), the aerodynamics and
    the disturbance of the step's table row, the wing servos' work booking."""
    actuate(tk, fb, ib, ff, ctrl)
    air_and_disturbance(row, True, aero, fb, ib, elem_i, elem_f, wind, elem_out, parts,
                        site_xpos, site_xmat, xipos, cvel, subtree_com, xfrc)
    _book_schedule_servos_nb(fd, di, ib, ctrl, qpos, qvel)


step_wrench = jit(_step_wrench)


def _stage_wrench(i: int, t: float, row: Array, aero: bool, fb: Array, ib: IntArray,
                  ff: Array, fd: Array, di: IntArray, elem_i: IntArray, elem_f: Array,
                  wind: Array, elem_out: Array, parts: Array, ctrl: Array, qpos: Array,
                  qvel: Array, site_xpos: Array, site_xmat: Array, xipos: Array, cvel: Array,
                  subtree_com: Array, xfrc: Array) -> None:
    """RK4 stage i (1, 2, 3) of a physics step, at the stage's time t and state, when the
    inputs are coupled per stage (docs/design.md §9, "Stage coupling"): the wing servos'
    targets from the schedule at t, the aerodynamics and the disturbance into xfrc_applied (the
    step's table row, held over the step), and the stage's share of the servo work. The
    motors keep the step's command (the controller's zero-order hold). Stage 0 is
    :func:`step_wrench`'s, at the same state; it filled the element wind from the row, so the
    stages leave it. Stage 2 is at the time of stage 1 (RK4's c = 1/2 for both): the targets
    stage 1 wrote into ctrl are the schedule's at t and stay (MuJoCo does not write ctrl)."""
    if i != 2:
        servo_targets(t, fb, ib, ff, ctrl)
    air_and_disturbance(row, False, aero, fb, ib, elem_i, elem_f, wind, elem_out, parts,
                        site_xpos, site_xmat, xipos, cvel, subtree_com, xfrc)
    _stage_power_nb(fd, di, ib, ctrl, qpos, qvel, RK4_WEIGHTS[i])


stage_wrench = jit(_stage_wrench)
