"""The wrench actuation mode (``plant.mujoco.actuation: wrench``, the default and the article's
assumption; docs/design.md §9): six ideal motors at the com give the clipped, optionally
lagged body wrench, while the wings flap on the fixed schedule of ``plant.mujoco.flapping``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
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
    _DI_NSERVO,
    _DI_SERVO,
    _DI_WRENCH_LEN,
    RK4_WEIGHTS,
    SCHEME_STAGES,
    _bind_servo,
    _book_work_kernel,
    _book_work_nb,
    _drive_views_nb,
    _hold_target_nb,
    _stage_power_nb,
    servo_scheme,
)
from fwa_mj.plants.mujoco.model.check import MOTORS, SERVO_JOINTS

# the shared pieces of the plant's kernel (this module is imported by the plant at build time,
# after plant.py is loaded; numba reads these as globals when it compiles the mode's kernels;
# its on-disk cache keys on the source of every kernel module, fwa_mj/_jit.py)
from fwa_mj.plants.mujoco.plant import (
    _FB_APPLIED,
    _FB_CMD,
    _FB_HEAD,
    _FB_LAG,
    _FB_LAGSTATE,
    _FB_PER_ELEMENT,
    _FB_SCHED,
    _IB_HEAD,
    _IB_MOTOR,
    _IB_NE,
    _IB_SEEN,
    _OK,
    _actuate_nb,
    _air_and_disturbance_nb,
    _air_and_disturbance_numpy,
    _check_state_nb,
    _servo_targets_nb,
    _servo_views,
    _servo_views_nb,
    _span,
    _substep_numpy,
)

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.plants.mujoco.plant import MujocoPlant

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["WrenchActuation", "KERNEL_WRENCH"]

_MOTORS = MOTORS  # the six body-wrench motors (names shared with model/check.py)
#: this mode's kernel number in the compiled period loop (fwa_mj/plants/mujoco/stepping/loop.py)
KERNEL_WRENCH = 0


class WrenchActuation:
    """Six ideal motors at the com (docs/design.md §9): limits and optional first-order lag.

    The wings flap on the schedule's servos; their work is booked per physics step as the
    flapping mode books it (:func:`_book_work`, in the kernel :func:`_substep_wrench`), so the
    wing power both modes report is the same accounting: the work of the period's steps over
    its length."""

    n_float = _D_LEN
    n_int = _DI_WRENCH_LEN
    loop_kernel: int | None = KERNEL_WRENCH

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

    def bind(self, plant: MujocoPlant, fd: Array, di: IntArray) -> None:
        self._cmd = plant._cmd
        self._applied_sum = plant._applied_sum
        self._plant, self._fd, self._di = plant, fd, di
        self._book: Callable[..., None] | None = None  # _book_work_kernel's choice
        self._dt = plant.timestep_s
        self._power_W = np.zeros(2)
        m = plant.model
        names = list(plant._joint_qadr)  # empty when the wings are held
        if names and names != list(SERVO_JOINTS):
            raise ValueError(f"the wing servos must be {', '.join(SERVO_JOINTS)}, in this "
                             "order (the work booking indexes them)")
        di[_DI_NSERVO] = len(names)
        for i, name in enumerate(names):
            a = _bind_servo(m, fd, di, i, name)
            if int(plant._servo_act[i]) != a.id:
                raise ValueError("the schedule's servo actuators are not in joint order")
            di[_DI_SERVO + i] = a.id
        fd[_D_DT] = self._dt
        fd[_D_TLIM] = math.inf  # the schedule's servos have no torque limit
        fd[_D_SCHEME] = SCHEME_STAGES if plant.stage_coupled else servo_scheme(m)

    def substep(self, backend: str) -> Callable[..., int]:
        return _substep_wrench_nb if backend == "numba" else _substep_wrench_numpy

    def stage_kernel(self, backend: str) -> Callable[..., None] | None:
        """The kernel of RK4's later stages (:func:`_stage_wrench`), for
        ``plant.mujoco.coupling: stage``."""
        return _stage_wrench_nb if backend == "numba" else _stage_wrench_numpy

    def reset(self) -> None:
        self._applied[:] = 0.0
        self._rows = {}
        self._fd[_D_HAVE_PREV] = 0.0
        self._fd[_D_WORK:_D_WORK + 4] = 0.0
        self._power_W[:] = 0.0

    def after_steps(self) -> None:
        """Book the work of the last step taken."""
        p = self._plant
        if self._book is None:
            self._book = _book_work_kernel(self._fd, self._di, p.data.qpos, p.data.qvel)
        self._book(self._fd, self._di, p.data.qpos, p.data.qvel)

    def command(self, t: float, F_B: Array, M_B: Array) -> None:
        self._demand[0:3], self._demand[3:6] = F_B, M_B
        np.minimum(np.maximum(F_B, -self._F_lim), self._F_lim, out=self._cmd[0:3])
        np.minimum(np.maximum(M_B, -self._M_lim), self._M_lim, out=self._cmd[3:6])
        self._applied_sum[:] = 0.0
        self._fd[_D_WORK:_D_WORK + 4] = 0.0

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


def _book_schedule_servos(fb: Array, ib: IntArray, ctrl: Array, qpos: Array,
                          qvel: Array) -> None:
    """The wrench mode's servo work: book the last step's (:func:`_book_work`) and keep the
    targets the schedule wrote into ctrl for this step (nothing when the wings are held);
    with the targets evaluated per stage (SCHEME_STAGES), book this step's first stage
    (:func:`_stage_power`; :func:`_stage_wrench` books the other three)."""
    fd, di = _drive_views_nb(fb, ib)
    if di[_DI_NSERVO] == 0:
        return
    if fd[_D_SCHEME] == SCHEME_STAGES:
        _stage_power_nb(fd, di, _span(di, _DI_SERVO, di[_DI_NSERVO]), ctrl, qpos, qvel,
                        RK4_WEIGHTS[0])
        return
    _book_work_nb(fd, di, qpos, qvel)
    for i in range(4):
        _hold_target_nb(fd, di, i, ctrl[di[_DI_SERVO + i]], qpos, qvel)
    fd[_D_HAVE_PREV] = 1.0


_book_schedule_servos_nb = jit(_book_schedule_servos)


def _substep_wrench(k: int, t: float, fb: Array, ib: IntArray, dist_tab: Array,
                    wind_tab: Array, ctrl: Array, qpos: Array, qvel: Array,
                    warn: NDArray[np.int32], site_xpos: Array, site_xmat: Array, xipos: Array,
                    cvel: Array, subtree_com: Array, xfrc: Array) -> int:
    """The plant's per-step kernel (:func:`fwa_mj.plants.mujoco.plant._substep_numba`: checks,
    schedule and motors, aerodynamics, disturbance) and the wing servos' work booking
    (compiled). _substep_numba's statements are written out here rather than called: the
    nested call, with its 16 arguments, cost about 0.2 us a physics step."""
    code = _check_state_nb(qpos, qvel, warn, _span(ib, _IB_SEEN, _IB_HEAD - _IB_SEEN))
    if code != _OK:
        return code
    sp, servo_act, servo_sel, servo_ff = _servo_views_nb(fb, ib)
    _actuate_nb(t, sp, servo_act, servo_sel, servo_ff, _span(ib, _IB_MOTOR, 6),
                _span(fb, _FB_CMD, 6), _span(fb, _FB_LAG, 2), _span(fb, _FB_LAGSTATE, 6),
                _span(fb, _FB_APPLIED, 6), _span(fb, _FB_SCHED, 6), ctrl)
    _air_and_disturbance_nb(k, fb, ib, dist_tab, wind_tab, site_xpos, site_xmat, xipos, cvel,
                            subtree_com, xfrc, True)
    _book_schedule_servos_nb(fb, ib, ctrl, qpos, qvel)
    return _OK


def _substep_wrench_numpy(k: int, t: float, fb: Array, ib: IntArray, dist_tab: Array,
                          wind_tab: Array, ctrl: Array, qpos: Array, qvel: Array,
                          warn: NDArray[np.int32], site_xpos: Array, site_xmat: Array,
                          xipos: Array, cvel: Array, subtree_com: Array, xfrc: Array) -> int:
    """:func:`_substep_wrench` with the vectorised numpy aerodynamics (called from Python)."""
    code = _substep_numpy(k, t, fb, ib, dist_tab, wind_tab, ctrl, qpos, qvel, warn,
                          site_xpos, site_xmat, xipos, cvel, subtree_com, xfrc)
    if code == _OK:
        _book_schedule_servos_nb(fb, ib, ctrl, qpos, qvel)
    return code


_substep_wrench_nb = jit(_substep_wrench)


def _stage_wrench(i: int, t: float, k: int, fb: Array, ib: IntArray, dist_tab: Array,
                  wind_tab: Array, ctrl: Array, qpos: Array, qvel: Array, site_xpos: Array,
                  site_xmat: Array, xipos: Array, cvel: Array, subtree_com: Array,
                  xfrc: Array) -> None:
    """RK4 stage i (1, 2, 3) of physics step k, at the stage's time t and state, when the
    inputs are coupled per stage (:mod:`fwa_mj.plants.mujoco.stepping.stages`, docs/design.md
    §9): the wing servos' targets from the schedule at t, the aerodynamics and the disturbance
    into xfrc_applied (the step's wind and disturbance rows, held over the step), and the stage's
    share of the servo work. The motors keep the step's command (the controller's zero-order
    hold). Stage 0 is the step kernel's (:func:`_substep_wrench`), at the same state; it
    filled the wind buffer from row k, so the stages leave it (:func:`_air_and_disturbance`).
    Stage 2 is at the time of stage 1 (RK4's c = 1/2 for both): the targets stage 1 wrote into
    ctrl are the schedule's at t and stay (MuJoCo does not write ctrl)."""
    sp, servo_act, servo_sel, servo_ff = _servo_views_nb(fb, ib)
    if i != 2:
        _servo_targets_nb(t, sp, servo_act, servo_sel, servo_ff, _span(fb, _FB_SCHED, 6),
                          ctrl)
    _air_and_disturbance_nb(k, fb, ib, dist_tab, wind_tab, site_xpos, site_xmat, xipos, cvel,
                            subtree_com, xfrc, False)
    fd, di = _drive_views_nb(fb, ib)
    _stage_power_nb(fd, di, _span(di, _DI_SERVO, di[_DI_NSERVO]), ctrl, qpos, qvel,
                    RK4_WEIGHTS[i])


def _stage_wrench_numpy(i: int, t: float, k: int, fb: Array, ib: IntArray, dist_tab: Array,
                        wind_tab: Array, ctrl: Array, qpos: Array, qvel: Array,
                        site_xpos: Array, site_xmat: Array, xipos: Array, cvel: Array,
                        subtree_com: Array, xfrc: Array) -> None:
    """:func:`_stage_wrench` with the vectorised numpy aerodynamics (called from Python)."""
    sp, servo_act, servo_sel, servo_ff = _servo_views(fb, ib)
    if i != 2:  # stage 2 is at stage 1's time (see _stage_wrench)
        _servo_targets_nb(t, sp, servo_act, servo_sel, servo_ff, fb[_FB_SCHED:_FB_SCHED + 6],
                          ctrl)
    _air_and_disturbance_numpy(k, fb, ib, dist_tab, wind_tab, site_xpos, site_xmat, xipos,
                               cvel, subtree_com, xfrc, False)
    ne = int(ib[_IB_NE])
    di = ib[_IB_HEAD + 6 * ne:]
    _stage_power_nb(fb[_FB_HEAD + _FB_PER_ELEMENT * ne:], di,
                    di[_DI_SERVO:_DI_SERVO + di[_DI_NSERVO]], ctrl, qpos, qvel, RK4_WEIGHTS[i])


_stage_wrench_nb = jit(_stage_wrench)
