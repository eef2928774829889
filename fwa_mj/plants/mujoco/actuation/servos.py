"""The wing servos' work booking both actuation modes share (docs/design.md §12, "Power"): the
drive buffer's layout (the actuation mode's end of the plant's packed buffers, whose
work-booking slots both modes use), how MuJoCo's integrator applies a position servo's torque
over a step (:func:`servo_scheme`, :func:`held_servo_torque`), and the per-step and per-stage
booking kernels.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from fwa_mj import _aot
from fwa_mj._jit import jit

# the plant's buffer layout (this module is imported by the plant at build time, after plant.py
# is loaded; numba reads these as globals when it compiles the kernels; its on-disk cache keys
# on the source of every kernel module, fwa_mj/_jit.py)
from fwa_mj.plants.mujoco.plant import _FB_HEAD, _FB_PER_ELEMENT, _IB_HEAD, _IB_NE, _span

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["servo_scheme", "held_servo_torque", "SCHEME_PATH", "SCHEME_HELD_EXPLICIT_KV",
           "SCHEME_HELD_IMPLICIT_KV", "SCHEME_STAGES", "RK4_WEIGHTS"]

# drive buffer, floats: state; commands; coefficients; servo gains (4 wing servos); work sums
_D_PHASE, _D_F, _D_AL, _D_AR, _D_DE, _D_DR = range(6)
_D_FC, _D_ALC, _D_ARC, _D_DEC, _D_DRC = range(6, 11)
_D_AF, _D_AA, _D_DMAX, _D_DT, _D_TLIM = range(11, 16)
_D_KP = 16     # (4,) kp of flap_left, flap_right, pitch_left, pitch_right servos
_D_KV = 20     # (4,) kv
_D_WORK = 24   # (4,) work done by each wing servo since the period began, J
_D_PREV_Q = 28  # (4,) joint angle at the start of the last step (for its work)
_D_PREV_V = 32  # (4,) joint rate there
_D_PREV_U = 36  # (4,) servo target held over that step
_D_HAVE_PREV = 40  # 1 while a step's work is still to be booked
_D_SCHEME = 41  # how the integrator moves the servos: SCHEME_* (servo_scheme)
_D_TORQUE_LIMITED = 42  # (2,) physics steps since the period began at the flap torque limit
# the drive's state at the start of the step being taken (phase, f, A_L, A_R, elevator,
# rudder), for the targets of RK4's later stages (_stage_drive)
_D_STEP0 = 44  # (6,)
_D_LEN = 50
# drive buffer, ints: tail servo actuator ids, then the 4 wing joints' qpos and dof addresses
_DI_ELEV, _DI_RUD = 0, 1
_DI_QADR = 2   # (4,)
_DI_DADR = 6   # (4,)
_DI_LEN = 10
# the wrench mode keeps the work-booking slots of the drive buffer (_D_DT, _D_TLIM, _D_KP ...
# _D_SCHEME; _DI_QADR, _DI_DADR) and, after them, the wing servos' actuator ids and their count
# (0 when the wings are held: no servos, nothing booked)
_DI_SERVO = _DI_LEN  # (4,)
_DI_NSERVO = _DI_LEN + 4
_DI_WRENCH_LEN = _DI_LEN + 5
#: How MuJoCo's integrator applies a position servo's torque kp (u - q) - kv q' over a step
#: (:func:`servo_scheme`): RK4 integrates it along the path; Euler, implicit and implicitfast
#: are semi-implicit Euler (v1 = v0 + dt M^-1 f, q1 = q0 + dt v1) with the spring held at q0 and
#: the damping at v0 (Euler) or at v1 (implicit, implicitfast: linearised backward Euler in kv).
SCHEME_PATH, SCHEME_HELD_EXPLICIT_KV, SCHEME_HELD_IMPLICIT_KV = 0.0, 1.0, 2.0
#: RK4 with the servo targets evaluated at every stage (``plant.mujoco.coupling: stage``,
#: :mod:`fwa_mj.plants.mujoco.stepping.stages`): the work is RK4's own quadrature of the stage
#: powers
SCHEME_STAGES = 3.0
#: RK4's weights of its four stages (b of the Butcher tableau)
RK4_WEIGHTS = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)
#: RK4's stage times as fractions of the step (c of the tableau), stages 2-4
_STAGE_C = (0.5, 0.5, 1.0)


def _bind_servo(m: mujoco.MjModel, fd: Array, di: IntArray, i: int, name: str) -> Any:
    """Wing servo i (joint `name`) into the work-booking slots both modes share: its joint's
    qpos and dof addresses, its kp and kv (:func:`_book_work`); returns its actuator."""
    j = m.joint(name).id
    a = m.actuator(f"{name}_servo")
    di[_DI_QADR + i] = m.jnt_qposadr[j]
    di[_DI_DADR + i] = m.jnt_dofadr[j]
    fd[_D_KP + i] = float(a.gainprm[0])
    fd[_D_KV + i] = -float(a.biasprm[2])
    return a


def servo_scheme(model: mujoco.MjModel) -> float:
    """The SCHEME_* by which `model`'s integrator applies the wing servos' torque over a step.

    MuJoCo (src/engine/engine_forward.c, mj_implicitSkip and mj_EulerSkip; "Numerical
    integration" in the Computation chapter of its documentation): implicit and implicitfast
    solve (M - dt qDeriv) qacc = qfrc_smooth + qfrc_constraint, where qDeriv holds the actuators'
    velocity derivatives (mjd_actuator_vel, src/engine/engine_derivative.c: -kv for a position
    servo, left out while its force is clamped at its forcerange), then v1 = v0 + dt qacc and
    q1 = q0 + dt v1 (mj_advance). The servo's torque over the step is therefore
    kp (u - q0) - kv v1, or the bound while clamped. Euler makes only the joints' own damping
    implicit (eulerdamp), so its servo torque is kp (u - q0) - kv v0. RK4 evaluates the torque
    at its four stages. tests/test_servo_work.py checks each against one MuJoCo step.
    """
    integ = int(model.opt.integrator)
    if integ == int(mujoco.mjtIntegrator.mjINT_RK4):
        return SCHEME_PATH
    if integ == int(mujoco.mjtIntegrator.mjINT_EULER):
        return SCHEME_HELD_EXPLICIT_KV
    if integ in (int(mujoco.mjtIntegrator.mjINT_IMPLICIT),
                 int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)):
        return SCHEME_HELD_IMPLICIT_KV
    raise ValueError(f"plant.mujoco.integrator: no servo work booking for MuJoCo integrator "
                     f"{integ}")


def held_servo_torque(scheme: float, kp: float, kv: float, u: float, q0: float, v0: float,
                      v1: float, lo: float, hi: float) -> float:
    """The servo torque a semi-implicit MuJoCo step held from (q0, v0) to its end rate v1
    (:func:`servo_scheme`): the bound if the torque at (q0, v0) is at or past it (MuJoCo clamps
    it there and drops its velocity derivative), else kp (u - q0) - kv v0 (Euler) or
    kp (u - q0) - kv v1 (implicit, implicitfast)."""
    f0 = kp * (u - q0) - kv * v0
    if f0 <= lo:
        return lo
    if f0 >= hi:
        return hi
    if scheme == SCHEME_HELD_IMPLICIT_KV:
        return kp * (u - q0) - kv * v1
    return f0


_held_servo_torque_nb = jit(held_servo_torque)


def _book_work(fd: Array, di: IntArray, qpos: Array, qvel: Array) -> None:
    """Book the work the wing servos did over the step just taken (docs/design.md §12): the
    work the integrator did with them (fd[_D_SCHEME], :func:`servo_scheme`).

    RK4 (SCHEME_PATH) moves the joint along a path from q0 to q1 under the target u held over
    the step, so the spring part is exact, int kp (u - q) dq = kp (u (q1 - q0) - (q1^2 - q0^2)
    / 2), and the damping part -kv int q'^2 dt is integrated along the cubic Hermite path
    through (q0, v0) and (q1, v1): with D = (q1 - q0) / dt, int q'^2 dt = dt (18 D^2
    - 3 D (v0 + v1) + 2 v0^2 - v0 v1 + 2 v1^2) / 15 = dt (vm^2 + 2 vm e + 6 e^2 / 5
    + (v1 - v0)^2 / 12), vm = (v0 + v1) / 2, e = D - vm. It agrees with RK4's own quadrature
    of the stage powers, dt (P1 + 2 P2 + 2 P3 + P4) / 6, to about 1e-4 of a held beat's servo
    work at 0.25 ms (measured). The mean rate alone, kv vm^2 dt, drops the 2 vm e term, which
    is not small: the target is held over the step, so the spring torque falls by kp q' dt as
    the joint moves, the rate bends (third derivative about -(kp / I) q', kp / I = 1.2e5 s^-2
    on the flap hinge) and the joint travels faster than its mean end rate by e = dt^2
    (kp / I) q' / 12 (6e-4 q' at 0.25 ms, measured). Booked at the mean rate, the dissipation
    kv (kp / I) q'^2 dt^2 / 6 was left out: the held-beat balance of tests/test_flapping.py
    was 3.7 % high at 0.25 ms (0.21 J a beat) and 15 % at 0.5 ms. A step whose
    mid-step torque exceeds the flap limit books the limit times (q1 - q0). (The torque at the
    start of a step would overstate the work by ~80 %: kp q' dt is ~2 N m at 5.5 Hz.)

    A semi-implicit step (Euler, implicit, implicitfast) holds one torque tau over the step
    (:func:`held_servo_torque`) and changes the rates by M (v1 - v0) = dt sum_i tau_i, so the
    kinetic energy it adds, (v0 + v1)' M (v1 - v0) / 2, is the sum over the torques of
    tau_i (v0 + v1) / 2 dt: each servo's share is its torque times the mean rate times dt (M
    is the step's, M(q0)). The spring held at q0 books kp (q1 - q0)^2 / 2 per step more than
    RK4's path integral, about 0.9 J per wing and beat at 0.25 ms and 5.5 Hz, and that is the
    energy such a step really gives the wing: booked as for RK4, the held-beat balance of
    tests/test_flapping.py is 48 % short at 0.25 ms.
    """
    if fd[_D_HAVE_PREV] == 0.0:
        return
    dt, tlim, scheme = fd[_D_DT], fd[_D_TLIM], fd[_D_SCHEME]
    for i in range(4):
        qa, va = di[_DI_QADR + i], di[_DI_DADR + i]
        q0, q1 = fd[_D_PREV_Q + i], qpos[qa]
        v0, v1 = fd[_D_PREV_V + i], qvel[va]
        v = 0.5 * (v0 + v1)
        kp, kv, u = fd[_D_KP + i], fd[_D_KV + i], fd[_D_PREV_U + i]
        if scheme != SCHEME_PATH:
            lim = tlim if i < 2 else math.inf  # the flap hinges are torque-limited
            fd[_D_WORK + i] += _held_servo_torque_nb(scheme, kp, kv, u, q0, v0, v1, -lim,
                                                     lim) * v * dt
            continue
        tau_mid = kp * (u - 0.5 * (q0 + q1)) - kv * v
        if i < 2 and abs(tau_mid) > tlim:  # the flap hinges are torque-limited
            fd[_D_WORK + i] += math.copysign(tlim, tau_mid) * (q1 - q0)
        else:
            rate = (q1 - q0) / dt
            sq = (18.0 * rate * rate - 3.0 * rate * (v0 + v1) + 2.0 * v0 * v0 - v0 * v1
                  + 2.0 * v1 * v1) / 15.0  # mean of q'^2 along the Hermite path
            fd[_D_WORK + i] += kp * (u * (q1 - q0) - 0.5 * (q1 * q1 - q0 * q0)) - kv * sq * dt
    fd[_D_HAVE_PREV] = 0.0


_book_work_nb = jit(_book_work)


def _book_work_kernel(fd: Array, di: IntArray, qpos: Array,
                      qvel: Array) -> Callable[..., None]:
    """:func:`_book_work` for a period's end, called from Python with these arguments: ahead
    of time when they have the export's types (fwa_mj/_aot.py; an actuation's own buffers and
    MuJoCo's arrays, checked once), else numba's kernel."""
    return _aot.chosen("mujoco_book_work", _book_work_nb, (fd, di, qpos, qvel))


def _hold_target(fd: Array, di: IntArray, i: int, u: float, qpos: Array, qvel: Array) -> None:
    """Keep wing servo i's target u for the step about to be taken and its joint's state at
    the step's start, for :func:`_book_work` after it."""
    fd[_D_PREV_Q + i] = qpos[di[_DI_QADR + i]]
    fd[_D_PREV_V + i] = qvel[di[_DI_DADR + i]]
    fd[_D_PREV_U + i] = u


_hold_target_nb = jit(_hold_target)


def _stage_power(fd: Array, di: IntArray, acts: IntArray, ctrl: Array, qpos: Array,
                 qvel: Array, weight: float) -> None:
    """Book one RK4 stage's share of the wing servos' work (SCHEME_STAGES): weight x dt x the
    servo power kp (u - q) - kv q', times q', at the stage's state and targets (ctrl), the
    torque clamped at the flap limit as MuJoCo clamps it (``forcerange``). Summed with RK4's
    weights b = (1, 2, 2, 1) / 6 over the four stages, this is RK4's own quadrature of the
    power over the step, exact to the integrator's order (docs/design.md §12, "Power")."""
    dt, tlim = fd[_D_DT], fd[_D_TLIM]
    for i in range(acts.shape[0]):  # the wing servos: flap left, right, pitch left, right
        q, v = qpos[di[_DI_QADR + i]], qvel[di[_DI_DADR + i]]
        tau = fd[_D_KP + i] * (ctrl[acts[i]] - q) - fd[_D_KV + i] * v
        if i < 2:  # the flap hinges are torque-limited
            tau = min(max(tau, -tlim), tlim)
        fd[_D_WORK + i] += weight * dt * tau * v


_stage_power_nb = jit(_stage_power)


def _drive_views(fb: Array, ib: IntArray) -> tuple[Array, IntArray]:
    """The actuation mode's ends of the plant's packed buffers (fd: the drive floats, di: the
    drive ints, laid out as _D_* and _DI_*), as views (compiled: borrowed,
    :func:`fwa_mj.plants.mujoco.plant._rows`)."""
    ne = ib[_IB_NE]
    f0, i0 = _FB_HEAD + _FB_PER_ELEMENT * ne, _IB_HEAD + 6 * ne
    return _span(fb, f0, fb.shape[0] - f0), _span(ib, i0, ib.shape[0] - i0)


_drive_views_nb = jit(_drive_views)
