"""What the MuJoCo plant does inside ``mj_step`` (docs/design.md §9 and §11): one function,
:func:`evaluate`, called at every evaluation of the forward dynamics and at the end of every
physics step, by the plugin's compiled callback (:mod:`.plugin`) or, without it, from Python
(:mod:`.stepper`).

MuJoCo's RK4 (``mj_RungeKutta``) evaluates the forward dynamics four times a step, at the
stage states X1 = X0, X2, X3 (half a step on) and X4 (a whole step on); the other integrators
once. At each evaluation the plant's plugin is called from ``mj_passive`` (after the
kinematics, ``mj_comPos`` and ``mj_comVel`` of that evaluation's state, before the actuators
read ``ctrl`` and ``mj_fwdAcceleration`` reads ``xfrc_applied``), and after the step's
integration from ``mj_advance``. So, with ``ci`` the plant's context (:mod:`.layout`):

- the step's first evaluation (stage 0, at the step's start time t_k and state): the
  actuation mode's step kernel (the wing schedule and the motors, or the flap drive and the
  tail), the aerodynamics (article Eqs. 4-7) and the disturbance (article Eq. 9) of the
  step's table row into ``xfrc_applied``, the wing servos' work booking; the per-part wrench
  of the run's first step kept for the telemetry, a held run's records, the IMU's state
  sample;
- RK4's later stages, when the inputs are coupled per stage (``CI_STAGES``): the mode's stage
  kernel at the stage's time and state (the servo targets, the aerodynamics and the
  disturbance, the stage's servo work; docs/design.md §9, "Stage coupling"); otherwise the
  inputs are held over the step;
- the first evaluation after a sampling step's first also reads that step's IMU sensors
  (MuJoCo computes the sensors at a step's first evaluation only, so they are still there);
- at the step's end (:data:`ADVANCE`): the held schemes' servo work of the step, the state
  check (a MuJoCo warning or a non-finite state breaks the run: the step at which it was seen
  is kept and the kernel does nothing more until the plant re-arms it), a held run's pin.

The numbers are those of the plant's earlier per-step path: the same kernels in the same
order on the same arrays (MuJoCo's own kinematics of each evaluation are what
``mj_kinematics``, ``mj_comPos``, ``mj_comVel`` gave there).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj._jit import jit
from fwa_mj.plants.mujoco.actuation.drive import stage_flapping, step_flapping
from fwa_mj.plants.mujoco.actuation.servos import _STAGE_C, _book_work_nb
from fwa_mj.plants.mujoco.actuation.wrench import KERNEL_WRENCH, stage_wrench, step_wrench
from fwa_mj.plants.mujoco.stepping.kernels import check_state
from fwa_mj.plants.mujoco.stepping.layout import (
    ADVANCE,
    CI_ACCEL,
    CI_AERO,
    CI_ARMED,
    CI_BAD_K,
    CI_CODE,
    CI_GYRO,
    CI_IMU_EVERY,
    CI_IMU_PENDING,
    CI_K,
    CI_MODE,
    CI_N,
    CI_NIMU,
    CI_PIN,
    CI_QADR,
    CI_REC_ELEM,
    CI_REC_PARTS,
    CI_STAGE,
    CI_STAGES,
    CI_TAB_STRIDE,
    CI_VADR,
    FB_DT,
    FB_PIN,
    FB_PIN_OMEGA,
    FB_SNAP_PARTS,
    FB_T0,
    IB_BROKE,
    IB_SEEN,
    OK,
    imu_views_offsets,
)

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["evaluate", "imu_offsets"]

imu_offsets = jit(imu_views_offsets)


def _stop(ci: IntArray, code: int, k: int, ib: IntArray, broke: Array, qpos: Array,
          qvel: Array, warn: Any) -> None:
    """The run broke at step k's start (code: MJ_WARNING, NONFINITE): keep why and where, the
    state and MuJoCo's warning counts then (broke, ib's IB_BROKE: MuJoCo goes on with the
    call's other steps, without the plant's inputs), and do nothing more until the plant
    re-arms the context."""
    ci[CI_CODE] = code
    ci[CI_BAD_K] = k
    ci[CI_ARMED] = 0
    nq = qpos.shape[0]
    for i in range(nq):
        broke[i] = qpos[i]
    for i in range(qvel.shape[0]):
        broke[nq + i] = qvel[i]
    for i in range(warn.shape[0]):
        ib[IB_BROKE + i] = warn[i, 1]


_stop_nb = jit(_stop)


def _imu_sensors(ci: IntArray, imu: Array, sd: Array) -> None:
    """The pending IMU sample's gyro and accelerometer from the sensors MuJoCo computed at its
    step's first evaluation (they are recomputed only at the next step's)."""
    n = ci[CI_NIMU]
    _, g0, a0, _, _, _ = imu_offsets(n)
    j = ci[CI_IMU_PENDING] - 1
    ga, aa = ci[CI_GYRO], ci[CI_ACCEL]
    for c in range(3):
        imu[g0 + 3 * j + c] = sd[ga + c]
        imu[a0 + 3 * j + c] = sd[aa + c]
    ci[CI_IMU_PENDING] = 0


_imu_sensors_nb = jit(_imu_sensors)


def _imu_state(ci: IntArray, imu: Array, k: int, tk: float, qpos: Array, qvel: Array) -> None:
    """At a sampling step's start: the sample's time and the free joint's velocity and
    attitude (the delta-velocity accelerometer's bounds, docs/design.md §13); its sensors
    are read at the next evaluation (:func:`_imu_sensors`)."""
    every = ci[CI_IMU_EVERY]
    if every <= 0 or k % every != 0:
        return
    j = k // every
    n = ci[CI_NIMU]
    t0, _, _, v0, q0, _ = imu_offsets(n)
    qa, va = ci[CI_QADR], ci[CI_VADR]
    imu[t0 + j] = tk
    for c in range(3):
        imu[v0 + 3 * j + c] = qvel[va + c]
    for c in range(4):
        imu[q0 + 4 * j + c] = qpos[qa + 3 + c]
    ci[CI_IMU_PENDING] = j + 1


_imu_state_nb = jit(_imu_state)


def _records(ci: IntArray, k: int, fb: Array, parts: Array, elem_out: Array,
             rec_parts: Array, rec_elem: Array) -> None:
    """Keep the first step's per-part wrench (the period's telemetry) and a held run's
    per-step records of the parts' wrenches and the elements' forces and points."""
    if k == 0:
        for p in range(3):
            for j in range(6):
                fb[FB_SNAP_PARTS + 6 * p + j] = parts[p, j]
    if k < ci[CI_REC_PARTS]:
        rec_parts[k, :, :] = parts
    if k < ci[CI_REC_ELEM]:
        rec_elem[k, :, :] = elem_out


_records_nb = jit(_records)


def _end_of_step(ci: IntArray, fb: Array, ib: IntArray, fd: Array, di: IntArray,
                 broke: Array, qpos: Array, qvel: Array, warn: Any) -> None:
    """A physics step has been integrated: book its servo work (the held schemes), check the
    state, put a held run's free joint back at its pin (the check of the run's last step sees
    the state the step left, the others the state the next step starts from), count it."""
    k = ci[CI_K]
    _book_work_nb(fd, di, qpos, qvel)
    last = k == ci[CI_N] - 1
    if last:
        code = check_state(qpos, qvel, warn, ib[IB_SEEN:IB_BROKE])
        if code != OK:
            _stop_nb(ci, code, k + 1, ib, broke, qpos, qvel, warn)
            return
    if ci[CI_PIN] != 0:
        qa, va = ci[CI_QADR], ci[CI_VADR]
        for c in range(7):
            qpos[qa + c] = fb[FB_PIN + c]
        for c in range(3):
            qvel[va + c] = 0.0
            qvel[va + 3 + c] = fb[FB_PIN_OMEGA + c]  # a free joint's angular rate is local
    if not last:
        code = check_state(qpos, qvel, warn, ib[IB_SEEN:IB_BROKE])
        if code != OK:
            _stop_nb(ci, code, k + 1, ib, broke, qpos, qvel, warn)
            return
    ci[CI_K] = k + 1
    ci[CI_STAGE] = 0


_end_of_step_nb = jit(_end_of_step)


def _evaluate(code: int, ci: IntArray, fb: Array, ib: IntArray, tab: Array, imu: Array,
              rec_parts: Array, rec_elem: Array, elem_i: IntArray, elem_f: Array, wind: Array,
              elem_out: Array, parts: Array, ff: Array, fd: Array, di: IntArray, broke: Array,
              qpos: Array, qvel: Array, ctrl: Array, site_xpos: Array, site_xmat: Array,
              xipos: Array, cvel: Array, subtree_com: Array, xfrc: Array, warn: Any,
              sd: Array) -> None:
    """One evaluation of the forward dynamics (code EVALUATE) or a step's end (ADVANCE): the
    module doc. The arrays are the plant's (:mod:`.layout`) and MuJoCo's: qpos, qvel, ctrl,
    site_xpos (nsite, 3), site_xmat (nsite, 9), xipos, cvel, subtree_com, xfrc_applied
    (nbody, .), warn (mjNWARNING, 2) int32 (lastinfo, number), sensordata."""
    if ci[CI_ARMED] == 0:
        return
    if code == ADVANCE:
        _end_of_step_nb(ci, fb, ib, fd, di, broke, qpos, qvel, warn)
        return
    stage = ci[CI_STAGE]
    ci[CI_STAGE] = stage + 1
    if ci[CI_IMU_PENDING] != 0:
        _imu_sensors_nb(ci, imu, sd)
    k = ci[CI_K]
    tk = fb[FB_T0] + k * fb[FB_DT]
    row = tab[k * ci[CI_TAB_STRIDE]]
    aero = ci[CI_AERO] == 0
    wrench = ci[CI_MODE] == KERNEL_WRENCH
    if stage == 0:
        if wrench:
            step_wrench(tk, row, aero, fb, ib, ff, fd, di, elem_i, elem_f, wind, elem_out,
                        parts, ctrl, qpos, qvel, site_xpos, site_xmat, xipos, cvel,
                        subtree_com, xfrc)
        else:
            step_flapping(tk, row, aero, fb, ib, ff, fd, di, elem_i, elem_f, wind, elem_out,
                          parts, ctrl, qpos, qvel, site_xpos, site_xmat, xipos, cvel,
                          subtree_com, xfrc)
        _records_nb(ci, k, fb, parts, elem_out, rec_parts, rec_elem)
        _imu_state_nb(ci, imu, k, tk, qpos, qvel)
    elif stage < 4 and ci[CI_STAGES] != 0:
        t = tk + _STAGE_C[stage - 1] * fb[FB_DT]
        if wrench:
            stage_wrench(stage, t, row, aero, fb, ib, ff, fd, di, elem_i, elem_f, wind,
                         elem_out, parts, ctrl, qpos, qvel, site_xpos, site_xmat, xipos, cvel,
                         subtree_com, xfrc)
        else:
            stage_flapping(stage, t, row, aero, fb, ib, ff, fd, di, elem_i, elem_f, wind,
                           elem_out, parts, ctrl, qpos, qvel, site_xpos, site_xmat, xipos,
                           cvel, subtree_com, xfrc)


evaluate = jit(_evaluate)
