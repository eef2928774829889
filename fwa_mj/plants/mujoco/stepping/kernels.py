"""The per-physics-step pieces both actuation modes share (docs/design.md §9): the wing
schedule and its servo targets, the motors' command and lag, the aerodynamics and the
disturbance into ``xfrc_applied``, the state check. Compiled with numba when it is installed
(:mod:`fwa_mj._jit`); the arrays are the plant's (:mod:`.layout`) and MuJoCo's.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj._jit import jit
from fwa_mj.plants.mujoco.aero import wrench_compiled
from fwa_mj.plants.mujoco.stepping.layout import (
    FB_APPLIED,
    FB_CMD,
    FB_DIST,
    FB_INERTIA,
    FB_LAG,
    FB_LAGSTATE,
    FB_MASS,
    FB_RHO,
    FB_SCHED,
    FB_SP,
    IB_COM,
    IB_FUS,
    IB_MOTOR,
    IB_NSERVO,
    IB_O1BODY,
    IB_SERVO_ACT,
    IB_SERVO_SEL,
    IB_WIND_EACH,
    MJ_WARNING,
    NONFINITE,
    OK,
    TAB_WIND,
)

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["flap_schedule", "check_state", "servo_targets", "actuate", "add_disturbance",
           "air_and_disturbance", "SP_LEN"]

# the packed schedule parameters (see flap_schedule)
S_AMP, S_BIAS, S_OMEGA, S_PMID, S_PHALF, S_KAPPA, S_INVTANH = range(7)
SP_LEN = 8


def _flap_schedule(t: float, sp: Array, out: Array) -> None:
    """Wing schedule at time t (s) into out (6,): phi, phi', phi'', theta, theta', theta''.

    phi_w(t) = A sin(2 pi f t) + bias (docs/design.md §9), rad; positive = wing tip up. Feathering
    theta(t) = mid + half tanh(kappa cos(2 pi f t)) / tanh(kappa), rad, positive = leading edge
    up: cos > 0 is the upstroke (phi' > 0), pitched to FlappingConfig.pitch_up_deg (feathered);
    cos < 0 the downstroke, pitched to pitch_down_deg (flat). sp: packed (A, bias, 2 pi f, mid,
    half, kappa, 1 / tanh(kappa)).
    """
    A, w = sp[S_AMP], sp[S_OMEGA]
    s = math.sin(w * t)
    c = math.cos(w * t)
    out[0] = A * s + sp[S_BIAS]
    out[1] = A * w * c
    out[2] = -A * w * w * s
    k = sp[S_KAPPA]
    th = math.tanh(k * c)
    sech2 = 1.0 - th * th
    ud = -k * w * s  # d/dt (kappa cos)
    udd = -k * w * w * c
    half, inv = sp[S_PHALF], sp[S_INVTANH]
    out[3] = sp[S_PMID] + half * th * inv
    out[4] = half * inv * sech2 * ud
    out[5] = half * inv * (sech2 * udd - 2.0 * sech2 * th * ud * ud)


flap_schedule = jit(_flap_schedule)


def _check_state(qpos: Array, qvel: Array, warn: Any, seen: IntArray) -> int:
    """MJ_WARNING if one of MuJoCo's warning counters (warn (N, 2) int32: mjWarningStat's
    lastinfo, number) moved past seen, else NONFINITE if qpos or qvel is not finite, else OK."""
    for i in range(seen.shape[0]):
        if warn[i, 1] > seen[i]:
            return MJ_WARNING
    for i in range(qpos.shape[0]):
        if not math.isfinite(qpos[i]):
            return NONFINITE
    for i in range(qvel.shape[0]):
        if not math.isfinite(qvel[i]):
            return NONFINITE
    return OK


check_state = jit(_check_state)


def _servo_targets(t: float, fb: Array, ib: IntArray, ff: Array, ctrl: Array) -> None:
    """The wing servos' targets at time t into ctrl: the schedule (kept in fb's FB_SCHED)
    with its velocity and acceleration feedforward (see :func:`actuate`)."""
    sched = fb[FB_SCHED:FB_SCHED + 6]
    flap_schedule(t, fb[FB_SP:FB_SP + SP_LEN], sched)
    for i in range(ib[IB_NSERVO]):
        j = 3 * ib[IB_SERVO_SEL + i]  # 0: flap (sched[0:3]), 1: pitch (sched[3:6])
        ctrl[ib[IB_SERVO_ACT + i]] = (sched[j] + ff[i, 0] * sched[j + 1]
                                      + ff[i, 1] * sched[j + 2])


servo_targets = jit(_servo_targets)


def _actuate(t: float, fb: Array, ib: IntArray, ff: Array, ctrl: Array) -> None:
    """Write the wing-servo targets and the lagged body-wrench commands into ctrl.

    Servo target = q_d + (kv/kp) q_d' + (J/kp) q_d'' (ff rows: kv/kp, J/kp), so a position
    servo with force kp (ctrl - q) - kv q' follows the schedule without phase lag.
    Lag (lag = (a, b) with a = exp(-dt/tau), b = tau/dt (1 - a)): the wrench delivered over the
    step is the exact mean of the continuous first-order response, cmd + (w - cmd) b, and the
    state advances exactly, w <- cmd + (w - cmd) a. No lag: a = b = 0.
    """
    servo_targets(t, fb, ib, ff, ctrl)
    a, b = fb[FB_LAG], fb[FB_LAG + 1]
    for i in range(6):
        cmd = fb[FB_CMD + i]
        dw = fb[FB_LAGSTATE + i] - cmd
        u = cmd + dw * b
        fb[FB_LAGSTATE + i] = cmd + dw * a
        ctrl[ib[IB_MOTOR + i]] = u
        fb[FB_APPLIED + i] += u


actuate = jit(_actuate)


def _add_disturbance(o: Array, o1_body: bool, mass: float, inertia: Array, body: int,
                     site: int, xipos: Array, site_xpos: Array, site_xmat: Array, xfrc: Array,
                     out: Array) -> None:
    """Add the disturbance o = (o1, o2) as a wrench acting at the com site (article Eq. 9).

    Force m o1 (o1 in the world frame, or in the body frame when o1_body), torque R_WB (I o2)
    with o2 in the body frame; both added to xfrc[body] (world, at xipos, so plus the moment of
    the com site's offset). The com site's axes are the body frame. out (6,): the world wrench.
    """
    R = site_xmat[site]
    if o1_body:
        fx = mass * (R[0] * o[0] + R[1] * o[1] + R[2] * o[2])
        fy = mass * (R[3] * o[0] + R[4] * o[1] + R[5] * o[2])
        fz = mass * (R[6] * o[0] + R[7] * o[1] + R[8] * o[2])
    else:
        fx, fy, fz = mass * o[0], mass * o[1], mass * o[2]
    tb0, tb1, tb2 = inertia[0] * o[3], inertia[1] * o[4], inertia[2] * o[5]
    tx = R[0] * tb0 + R[1] * tb1 + R[2] * tb2
    ty = R[3] * tb0 + R[4] * tb1 + R[5] * tb2
    tz = R[6] * tb0 + R[7] * tb1 + R[8] * tb2
    rx = site_xpos[site, 0] - xipos[body, 0]
    ry = site_xpos[site, 1] - xipos[body, 1]
    rz = site_xpos[site, 2] - xipos[body, 2]
    xfrc[body, 0] += fx
    xfrc[body, 1] += fy
    xfrc[body, 2] += fz
    xfrc[body, 3] += tx + ry * fz - rz * fy
    xfrc[body, 4] += ty + rz * fx - rx * fz
    xfrc[body, 5] += tz + rx * fy - ry * fx
    out[0], out[1], out[2], out[3], out[4], out[5] = fx, fy, fz, tx, ty, tz


add_disturbance = jit(_add_disturbance)


def _air_and_disturbance(row: Array, fill_wind: bool, aero: bool, fb: Array, ib: IntArray,
                         elem_i: IntArray, elem_f: Array, wind: Array, elem_out: Array,
                         parts: Array, site_xpos: Array, site_xmat: Array, xipos: Array,
                         cvel: Array, subtree_com: Array, xfrc: Array) -> None:
    """The aerodynamics (article Eqs. 4-7, docs/design.md §9) into xfrc_applied, then the
    disturbance (article Eq. 9), from the step's table row (o1, o2, uniform wind).

    fill_wind: the row's uniform wind goes into the element wind first (unless it is filled per
    element, IB_WIND_EACH); RK4's later stages pass False, the step's first evaluation having
    filled it from the same row (the row is held over the step). aero False: the caller has
    computed the aerodynamics (the numpy reference, :mod:`fwa_mj.plants.mujoco.stepping.stepper`).
    """
    if aero:
        if fill_wind and ib[IB_WIND_EACH] == 0:
            w0, w1, w2 = row[TAB_WIND], row[TAB_WIND + 1], row[TAB_WIND + 2]
            for e in range(wind.shape[0]):
                wind[e, 0], wind[e, 1], wind[e, 2] = w0, w1, w2
        wrench_compiled(site_xpos, site_xmat, xipos, cvel, subtree_com, wind, elem_i, elem_f,
                        fb[FB_RHO], site_xpos[ib[IB_COM]], xfrc, parts, elem_out)
    add_disturbance(row, ib[IB_O1BODY] != 0, fb[FB_MASS], fb[FB_INERTIA:FB_INERTIA + 3],
                    ib[IB_FUS], ib[IB_COM], xipos, site_xpos, site_xmat, xfrc,
                    fb[FB_DIST:FB_DIST + 6])


air_and_disturbance = jit(_air_and_disturbance)
