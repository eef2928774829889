"""The flapping mode's per-physics-step kernels (docs/design.md §12): the flap drive (phase,
frequency and amplitudes) and the tail servos at a step's first evaluation and at RK4's later
stages, with the wing servos' work booking (:mod:`.servos`). The mode's per-period side is
:class:`fwa_mj.plants.mujoco.actuation.flapping.FlappingActuation`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fwa_mj._jit import jit
from fwa_mj.plants.mujoco.actuation.servos import (
    _D_AA,
    _D_AF,
    _D_AL,
    _D_ALC,
    _D_AR,
    _D_ARC,
    _D_DE,
    _D_DEC,
    _D_DMAX,
    _D_DR,
    _D_DT,
    _D_F,
    _D_FC,
    _D_HAVE_PREV,
    _D_KP,
    _D_KV,
    _D_PHASE,
    _D_SCHEME,
    _D_STEP0,
    _D_TLIM,
    _D_TORQUE_LIMITED,
    _DI_DADR,
    _DI_ELEV,
    _DI_QADR,
    _DI_RUD,
    _STAGE_C,
    RK4_WEIGHTS,
    SCHEME_STAGES,
    _hold_target_nb,
    _stage_power_nb,
)
from fwa_mj.plants.mujoco.stepping.kernels import (
    S_BIAS,
    S_INVTANH,
    S_KAPPA,
    S_PHALF,
    S_PMID,
    air_and_disturbance,
)
from fwa_mj.plants.mujoco.stepping.layout import FB_SP, IB_NSERVO, IB_SERVO_ACT, IB_SERVO_SEL

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["step_flapping", "stage_flapping", "KERNEL_FLAPPING"]

#: this mode's kernels in the plant's per-step evaluation
#: (fwa_mj/plants/mujoco/stepping/evaluate.py)
KERNEL_FLAPPING = 1


def _drive_targets(phase: float, f: float, amp_l: float, amp_r: float, fb: Array,
                   ib: IntArray, ff: Array, ctrl: Array) -> None:
    """The wing servos' targets at drive phase `phase`, frequency f and the sides' amplitudes
    into ctrl: flap A sin(phase) + bias, feathering as the wrench mode's schedule
    (:func:`fwa_mj.plants.mujoco.stepping.kernels.flap_schedule`), each with its velocity and
    acceleration feedforward (ff rows: kv/kp, J/kp)."""
    w = 2.0 * math.pi * f
    s = math.sin(phase)
    c = math.cos(phase)
    k = fb[FB_SP + S_KAPPA]
    th = math.tanh(k * c)
    sech2 = 1.0 - th * th
    ud = -k * w * s
    udd = -k * w * w * c
    half, inv = fb[FB_SP + S_PHALF], fb[FB_SP + S_INVTANH]
    mid, bias = fb[FB_SP + S_PMID], fb[FB_SP + S_BIAS]
    pitch = mid + half * th * inv
    pitch_d = half * inv * sech2 * ud
    pitch_dd = half * inv * (sech2 * udd - 2.0 * sech2 * th * ud * ud)
    for i in range(ib[IB_NSERVO]):
        if ib[IB_SERVO_SEL + i] == 0:
            A = amp_l if i % 2 == 0 else amp_r
            q0, q1, q2 = A * s + bias, A * w * c, -A * w * w * s
        else:
            q0, q1, q2 = pitch, pitch_d, pitch_dd
        ctrl[ib[IB_SERVO_ACT + i]] = q0 + ff[i, 0] * q1 + ff[i, 1] * q2


_drive_targets_nb = jit(_drive_targets)


def _drive(fd: Array, di: IntArray, fb: Array, ib: IntArray, ff: Array, ctrl: Array,
           qpos: Array, qvel: Array) -> None:
    """Flap drive and tail servos for one physics step (docs/design.md §12).

    Writes the wing servo targets at the current phase with each side's amplitude
    (:func:`_drive_targets`) and the tail servo targets, counts each flap hinge whose servo
    torque kp (u - q) - kv q' at this step's start is at the drive's torque limit (what MuJoCo
    clamps to ``forcerange``; the whole step's torque with Euler and implicitfast, RK4's first
    stage), keeps each wing servo's target for the step's work booking (done when the step
    ends, :func:`fwa_mj.plants.mujoco.actuation.servos._book_work`), then advances the drive:
    frequency and amplitudes first order (exact step), tail targets rate-limited, phase by the
    trapezoid of f. With the inputs coupled per RK4 stage (SCHEME_STAGES) the step's starting
    drive state is kept for :func:`_stage_drive` and the first stage's servo work booked
    instead.
    """
    phase, f = fd[_D_PHASE], fd[_D_F]
    dt = fd[_D_DT]
    _drive_targets_nb(phase, f, fd[_D_AL], fd[_D_AR], fb, ib, ff, ctrl)
    stages = fd[_D_SCHEME] == SCHEME_STAGES
    for i in range(ib[IB_NSERVO]):
        u = ctrl[ib[IB_SERVO_ACT + i]]
        if i < 2:  # the flap hinges: MuJoCo clamps this step's servo torque to the limit
            tau = fd[_D_KP + i] * (u - qpos[di[_DI_QADR + i]]) - fd[_D_KV + i] * qvel[
                di[_DI_DADR + i]]
            if abs(tau) >= fd[_D_TLIM]:
                fd[_D_TORQUE_LIMITED + i] += 1.0
        if not stages:  # the held target, for the booking after the step
            _hold_target_nb(fd, di, i, u, qpos, qvel)
    if stages:
        for j in range(6):  # phase, f, A_L, A_R, elevator, rudder
            fd[_D_STEP0 + j] = fd[_D_PHASE + j]
        _stage_power_nb(fd, di, ib, ctrl, qpos, qvel, RK4_WEIGHTS[0])
    else:
        fd[_D_HAVE_PREV] = 1.0
    ctrl[di[_DI_ELEV]] = fd[_D_DE]
    ctrl[di[_DI_RUD]] = fd[_D_DR]
    af, aa, dmax = fd[_D_AF], fd[_D_AA], fd[_D_DMAX]
    f_new = fd[_D_FC] + (f - fd[_D_FC]) * af
    fd[_D_F] = f_new
    fd[_D_AL] = fd[_D_ALC] + (fd[_D_AL] - fd[_D_ALC]) * aa
    fd[_D_AR] = fd[_D_ARC] + (fd[_D_AR] - fd[_D_ARC]) * aa
    for j in range(2):
        step = fd[_D_DEC + j] - fd[_D_DE + j]
        fd[_D_DE + j] += min(max(step, -dmax), dmax)
    phase += math.pi * (f + f_new) * dt
    if phase >= 2.0 * math.pi:
        phase -= 2.0 * math.pi
    fd[_D_PHASE] = phase


_drive_nb = jit(_drive)


def _stage_drive(fd: Array, di: IntArray, fb: Array, ib: IntArray, ff: Array, ctrl: Array,
                 c: float) -> None:
    """The drive's targets a fraction c of the way through the step :func:`_drive` began
    (RK4's later stages): frequency and amplitudes on their exact first-order paths
    (x_c + (x0 - x_c) a^c), the phase by the trapezoid of f over c dt, the tail targets on
    the step's rate-limited ramp; at c = 1 they are the step's end values :func:`_drive`
    stored."""
    dt = fd[_D_DT]
    phase0, f0 = fd[_D_STEP0], fd[_D_STEP0 + 1]
    f = fd[_D_FC] + (f0 - fd[_D_FC]) * fd[_D_AF] ** c
    phase = phase0 + math.pi * (f0 + f) * c * dt
    aa = fd[_D_AA] ** c
    amp_l = fd[_D_ALC] + (fd[_D_STEP0 + 2] - fd[_D_ALC]) * aa
    amp_r = fd[_D_ARC] + (fd[_D_STEP0 + 3] - fd[_D_ARC]) * aa
    _drive_targets_nb(phase, f, amp_l, amp_r, fb, ib, ff, ctrl)
    dmax = fd[_D_DMAX]
    for j in range(2):
        d0 = fd[_D_STEP0 + 4 + j]
        ctrl[di[_DI_ELEV + j]] = d0 + c * min(max(fd[_D_DEC + j] - d0, -dmax), dmax)


_stage_drive_nb = jit(_stage_drive)


def _step_flapping(tk: float, row: Array, aero: bool, fb: Array, ib: IntArray, ff: Array,
                   fd: Array, di: IntArray, elem_i: IntArray, elem_f: Array, wind: Array,
                   elem_out: Array, parts: Array, ctrl: Array, qpos: Array, qvel: Array,
                   site_xpos: Array, site_xmat: Array, xipos: Array, cvel: Array,
                   subtree_com: Array, xfrc: Array) -> None:
    """A physics step's first evaluation in the flapping mode: the flap drive and the tail
    servos (:func:`_drive`), then the aerodynamics and the disturbance of the step's table
    row (:func:`fwa_mj.plants.mujoco.stepping.kernels.air_and_disturbance`)."""
    _drive_nb(fd, di, fb, ib, ff, ctrl, qpos, qvel)
    air_and_disturbance(row, True, aero, fb, ib, elem_i, elem_f, wind, elem_out, parts,
                        site_xpos, site_xmat, xipos, cvel, subtree_com, xfrc)


step_flapping = jit(_step_flapping)


def _stage_flapping(i: int, t: float, row: Array, aero: bool, fb: Array, ib: IntArray,
                    ff: Array, fd: Array, di: IntArray, elem_i: IntArray, elem_f: Array,
                    wind: Array, elem_out: Array, parts: Array, ctrl: Array, qpos: Array,
                    qvel: Array, site_xpos: Array, site_xmat: Array, xipos: Array,
                    cvel: Array, subtree_com: Array, xfrc: Array) -> None:
    """RK4 stage i (1, 2, 3) of a physics step in the flapping mode (the wrench mode's
    :func:`fwa_mj.plants.mujoco.actuation.wrench.stage_wrench` with the drive): the drive's
    servo and tail targets at the stage's fraction of the step (:func:`_stage_drive`), the
    aerodynamics and the disturbance, the stage's servo work. The element wind is the step's
    first evaluation's, and stage 2 keeps the targets stage 1 wrote at the same fraction of
    the step (c = 1/2). t is not used: the drive runs on its phase."""
    if i != 2:
        _stage_drive_nb(fd, di, fb, ib, ff, ctrl, _STAGE_C[i - 1])
    air_and_disturbance(row, False, aero, fb, ib, elem_i, elem_f, wind, elem_out, parts,
                        site_xpos, site_xmat, xipos, cvel, subtree_com, xfrc)
    _stage_power_nb(fd, di, ib, ctrl, qpos, qvel, RK4_WEIGHTS[i])


stage_flapping = jit(_stage_flapping)
