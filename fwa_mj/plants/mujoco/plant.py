"""The MuJoCo ornithopter plant (docs/design.md §9): wings that really flap, aerodynamics every
step.

The plant owns MuJoCo. It loads ``models/ornithopter.xml`` through :class:`mujoco.MjSpec`, sets
it up from the scenario (timestep, integrator, gravity, actuator limits, wing strips, held
wings) and fits the fuselage's inertial so that the composite mass and inertia about the "com"
site equal the scenario's aircraft (article Table 1) at the mid-stroke pose (see
:func:`fwa_mj.plants.mujoco.model.build._fit_fuselage`). Ids are looked up by name once;
nothing outside this module slices qpos.

Two rates (STYLE.md): :meth:`MujocoPlant.step` advances one control period ts, which must be a
whole number of physics steps dt (default 0.5 ms). Within the period, before every physics step:

1. MuJoCo's kinematics are brought up to the current state (``mj_kinematics``, ``mj_comPos``,
   ``mj_comVel``: after ``mj_step`` those arrays describe an earlier or an intermediate state);
2. the wing servos get the flapping and feathering schedule with velocity and acceleration
   feedforward; the six body-wrench motors get the command, clipped to the limits and passed
   through the optional first-order lag (exact interval mean of the continuous lag);
3. the aerodynamics (article Eqs. 4-7, :mod:`fwa_mj.plants.mujoco.aero`) are computed from those
   arrays and written to ``xfrc_applied`` (world frame, every row overwritten: MuJoCo never
   clears it), and the disturbance o1, o2 is added on the fuselage at the com site;
4. ``mj_step``.

Steps 2-3 are one compiled numba call on the fast path, and with numba and MuJoCo's shared
library at hand the whole period, steps 1-4 for every physics step, is one compiled call
(:mod:`fwa_mj.plants.mujoco.stepping.loop`, bit for bit the same; docs/performance.md).
MuJoCo's warning counters and the state's finiteness are read every step: a NaN ends the run
with a reason (``warnings()``), never a silent reset (auto-reset is disabled in the model and
enforced here).

The compiled kernels are cached on disk keyed by the source of every kernel module
(:mod:`fwa_mj._jit`), so editing the aerodynamics recompiles this file's kernels too.
"""

from __future__ import annotations

import inspect
import math
import os
import sys
from collections.abc import Callable
from contextlib import nullcontext
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import mujoco
import numpy as np
from numpy.typing import NDArray

from fwa_mj import _aot
from fwa_mj._jit import HAVE_NUMBA, jit
from fwa_mj.config import AircraftConfig, Scenario, resolved_aircraft
from fwa_mj.imu import ImuSamples
from fwa_mj.plants.base import PlantBase, PlantState
from fwa_mj.plants.mujoco import aero
from fwa_mj.plants.mujoco.aero import wrench_compiled as _wrench_c
from fwa_mj.plants.mujoco.config import physics_step, stage_coupled
from fwa_mj.plants.mujoco.model.build import MassProperties, _composite, _fit_fuselage
from fwa_mj.plants.mujoco.model.check import (
    BODIES,
    IMU_SENSORS,
    IMU_SITE,
    SENSORS,
    SERVO_JOINTS,
)
from fwa_mj.plants.mujoco.model.files import model_file
from fwa_mj.rotations import quat_to_rotmat

if TYPE_CHECKING:
    from fwa_mj.plants.mujoco.stepping.stages import StageCoupling

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: disturbance(t, state) -> (o1 (3,) m/s^2 world frame, o2 (3,) rad/s^2 body frame), per step
StateDisturbance = Callable[[float, PlantState], tuple[Array, Array]]
#: disturbance(t (n,)) -> (o1 (n, 3), o2 (n, 3)): fwa_mj.disturbances.Disturbance's form
TimeDisturbance = Callable[[Array], tuple[Array, Array]]
#: wind(t, p_W) -> (3,) m/s world-frame air velocity at p_W
WindField = Callable[[float, Array], Array]

__all__ = ["MujocoPlant", "flap_schedule", "FUSELAGE_DRAG_AREA_M2", "PITCH_TRANSITION_SHARPNESS"]

#: Fuselage drag areas (C_D S) along body x, y, z, m^2 (article Eq. 5 gives no values).
#: x: C_D 0.4 (blunt nose, exposed battery and motor) on the frontal area pi 0.025^2;
#: y, z: C_D 1.2 (circular cylinder in cross flow, Re ~ 1e4) on the 0.40 x 0.05 m side area.
FUSELAGE_DRAG_AREA_M2 = (0.4 * math.pi * 0.025**2, 1.2 * 0.40 * 0.05, 1.2 * 0.40 * 0.05)

#: kappa of the feathering schedule's tanh(kappa cos(2 pi f t)) transition: 3 keeps about 3/4
#: of each half stroke within 10 % of its pitch, and the peak pitch acceleration at 45 deg of
#: feathering and 5.5 Hz near 3e3 rad/s^2 (a 0.4 N m peak servo torque per wing).
PITCH_TRANSITION_SHARPNESS = 3.0

# the names the plant looks up, shared with the load-time check (model/check.py)
_BODIES, _SERVO_JOINTS, _SENSORS = BODIES, SERVO_JOINTS, SENSORS
_WINGS = ("wing_left", "wing_right")
#: MJCF sensors of the IMU at the "imu" site (docs/design.md §13)
_IMU_SENSORS = tuple(IMU_SENSORS)
_INTEGRATORS = {"Euler": mujoco.mjtIntegrator.mjINT_EULER,
                "RK4": mujoco.mjtIntegrator.mjINT_RK4,
                "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}
_WARNING_NAMES = tuple(mujoco.mjtWarning(i).name for i in range(int(mujoco.mjtWarning.mjNWARNING)))
_REL_TOL = 1e-6  # model geometry vs AircraftConfig

#: control periods of disturbance evaluated in one call (MujocoPlant._disturbance_table)
_DIST_AHEAD = 100
# packed schedule parameters (see flap_schedule)
_S_AMP, _S_BIAS, _S_OMEGA, _S_PMID, _S_PHALF, _S_KAPPA, _S_INVTANH, _S_LEN = range(8)
# return codes of the per-step check
_OK, _MJ_WARNING, _NONFINITE = 0, 1, 2


# ------------------------------------------------------------------------------ schedule


def flap_schedule(t: float, sp: Array, out: Array) -> None:
    """Wing schedule at time t (s) into out (6,): phi, phi', phi'', theta, theta', theta''.

    phi_w(t) = A sin(2 pi f t) + bias (docs/design.md §9), rad; positive = wing tip up. Feathering
    theta(t) = mid + half tanh(kappa cos(2 pi f t)) / tanh(kappa), rad, positive = leading edge
    up: cos > 0 is the upstroke (phi' > 0), pitched to FlappingConfig.pitch_up_deg (feathered);
    cos < 0 the downstroke, pitched to pitch_down_deg (flat). sp: packed (A, bias, 2 pi f, mid,
    half, kappa, 1 / tanh(kappa)).
    """
    A, w = sp[_S_AMP], sp[_S_OMEGA]
    s = math.sin(w * t)
    c = math.cos(w * t)
    out[0] = A * s + sp[_S_BIAS]
    out[1] = A * w * c
    out[2] = -A * w * w * s
    k = sp[_S_KAPPA]
    th = math.tanh(k * c)
    sech2 = 1.0 - th * th
    ud = -k * w * s  # d/dt (kappa cos)
    udd = -k * w * w * c
    half, inv = sp[_S_PHALF], sp[_S_INVTANH]
    out[3] = sp[_S_PMID] + half * th * inv
    out[4] = half * inv * sech2 * ud
    out[5] = half * inv * (sech2 * udd - 2.0 * sech2 * th * ud * ud)


def _check_state(qpos: Array, qvel: Array, warn: NDArray[np.int32], seen: IntArray) -> int:
    """_MJ_WARNING if a MuJoCo warning counter moved, _NONFINITE if qpos/qvel is not finite."""
    for i in range(warn.shape[0]):
        if warn[i] > seen[i]:
            return _MJ_WARNING
    for i in range(qpos.shape[0]):
        if not math.isfinite(qpos[i]):
            return _NONFINITE
    for i in range(qvel.shape[0]):
        if not math.isfinite(qvel[i]):
            return _NONFINITE
    return _OK


def _servo_targets(t: float, sp: Array, servo_act: IntArray, servo_sel: IntArray,
                   servo_ff: Array, sched: Array, ctrl: Array) -> None:
    """The wing servos' targets at time t into ctrl (the schedule with its feedforward, see
    :func:`_actuate`); sched (6,) receives the schedule."""
    _flap_schedule_nb(t, sp, sched)
    for i in range(servo_act.shape[0]):
        j = 3 * servo_sel[i]  # 0: flap (sched[0:3]), 1: pitch (sched[3:6])
        ctrl[servo_act[i]] = (sched[j] + servo_ff[i, 0] * sched[j + 1]
                              + servo_ff[i, 1] * sched[j + 2])


def _actuate(t: float, sp: Array, servo_act: IntArray, servo_sel: IntArray, servo_ff: Array,
             motor_act: IntArray, cmd: Array, lag: Array, lag_state: Array, applied_sum: Array,
             sched: Array, ctrl: Array) -> None:
    """Write the wing-servo targets and the lagged body-wrench commands into ctrl.

    Servo target = q_d + (kv/kp) q_d' + (J/kp) q_d'' (servo_ff rows: kv/kp, J/kp), so a
    position servo with force kp (ctrl - q) - kv q' follows the schedule without phase lag.
    Lag (lag = (a, b) with a = exp(-dt/tau), b = tau/dt (1 - a)): the wrench delivered over the
    step is the exact mean of the continuous first-order response, cmd + (w - cmd) b, and the
    state advances exactly, w <- cmd + (w - cmd) a. No lag: a = b = 0.
    """
    _servo_targets_nb(t, sp, servo_act, servo_sel, servo_ff, sched, ctrl)
    a, b = lag[0], lag[1]
    for i in range(6):
        dw = lag_state[i] - cmd[i]
        u = cmd[i] + dw * b
        lag_state[i] = cmd[i] + dw * a
        ctrl[motor_act[i]] = u
        applied_sum[i] += u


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


_flap_schedule_nb = jit(flap_schedule)
_servo_targets_nb = jit(_servo_targets)
_check_state_nb = jit(_check_state)
_actuate_nb = jit(_actuate)
_add_disturbance_nb = jit(_add_disturbance)

# The per-step kernel's work arrays live in one float and one int buffer: every argument costs
# numba ~60 ns of dispatch per call, i.e. per physics step (docs/design.md §11).
# Float buffer layout:
_FB_SP = 0            # (8,) schedule parameters, see flap_schedule
_FB_CMD = 8           # (6,) clipped command F_B, M_B
_FB_LAG = 14          # (2,) lag coefficients a, b (see _actuate)
_FB_LAGSTATE = 16     # (6,) lag state
_FB_APPLIED = 22      # (6,) sum over the period of the delivered wrench
_FB_SCHED = 28        # (6,) schedule now
_FB_DIST = 34         # (6,) disturbance force and torque applied (world, at the com site)
_FB_FF = 40           # (4, 2) servo feedforward kv/kp, J/kp
_FB_RHO = 48          # air density, kg/m^3
_FB_MASS = 49         # aircraft mass (disturbance force m o1), kg
_FB_INERTIA = 50      # (3,) aircraft inertia (disturbance torque I o2), kg m^2
_FB_PARTS = 53        # (3, 6) aerodynamic wrench per part
_FB_HEAD = 71         # then wind (ne, 3), element forces and points (ne, 6), floats (ne, 5)
#: floats per aerodynamic element after _FB_HEAD (wind, aero.ELEMENT_OUT, aero.ELEMENT_FLOATS)
_FB_PER_ELEMENT = 3 + aero.ELEMENT_OUT + aero.ELEMENT_FLOATS
# Int buffer layout:
_IB_NSERVO, _IB_FUS, _IB_COM, _IB_NE, _IB_O1BODY, _IB_WIND_EACH = range(6)
_IB_SERVO_ACT = 6     # (4,) servo actuator ids
_IB_SERVO_SEL = 10    # (4,) 0 flap, 1 pitch
_IB_MOTOR = 14        # (6,) body-wrench motor ids
_IB_SEEN = 20         # (mjNWARNING,) warning counts already reported
_IB_HEAD = 20 + len(_WARNING_NAMES)  # then element ints (ne, 6)


def _span(a: Any, start: int, n: int) -> Any:
    """a[start:start + n], a view (a: a contiguous 1-D array); compiled, a borrowed one
    (see :func:`_rows`)."""
    return a[start:start + n]


def _rows(a: Any, start: int, n: int, m: int) -> Any:
    """a[start:start + n m] as an (n, m) C-ordered view, no copy (a: a contiguous 1-D array).

    Compiled, the view is made directly (the data pointer moved by `start`, shape (n, m),
    strides (m, 1) items) without numba's general reshape, which calls a C helper to check the
    size and work out strides (some 25 ns a view, six per :func:`_unpack`, four times per
    physics step), and it is *borrowed*: it holds no reference to `a`'s memory (no atomic
    reference count per view, some 10 ns with a numpy array's buffers), so it is valid while
    `a` is and must not leave the kernel that made it (none is returned, nor kept). The
    bounds are the packed layout's (the buffers are allocated to hold it); in Python the slice
    and the reshape check them and the views are numpy's.
    """
    return a[start:start + n * m].reshape((n, m))


if HAVE_NUMBA:  # pragma: no branch - the compiled twins of _span and _rows
    from numba import types as _nb_types
    from numba.extending import intrinsic, overload
    from numba.np.arrayobj import make_array, populate_array

    def _borrowed_view(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        """Codegen of a view of args[0] from item args[1] with shape args[2:], C order, no
        meminfo (borrowed)."""
        ary = make_array(sig.args[0])(context, builder, args[0])
        out = make_array(sig.return_type)(context, builder)
        start, *shape = (context.cast(builder, v, ty, _nb_types.intp)
                         for v, ty in zip(args[1:], sig.args[1:], strict=True))
        strides = [ary.itemsize]
        for extent in reversed(shape[1:]):
            strides.insert(0, builder.mul(extent, strides[0]))
        populate_array(out, data=builder.gep(ary.data, [start]), shape=shape, strides=strides,
                       itemsize=ary.itemsize, meminfo=None, parent=None)
        return out._getvalue()

    @intrinsic
    def _span_view(typingctx: Any, a: Any, start: Any, n: Any) -> Any:
        return a.copy(ndim=1, layout="C")(a, start, n), _borrowed_view

    @intrinsic
    def _rows_view(typingctx: Any, a: Any, start: Any, n: Any, m: Any) -> Any:
        return a.copy(ndim=2, layout="C")(a, start, n, m), _borrowed_view

    @overload(_span)
    def _span_compiled(a: Any, start: Any, n: Any) -> Any:
        def impl(a: Any, start: Any, n: Any) -> Any:  # pragma: no cover - compiled
            return _span_view(a, start, n)  # type: ignore[call-arg]  # typingctx: numba
        return impl

    @overload(_rows)
    def _rows_compiled(a: Any, start: Any, n: Any, m: Any) -> Any:
        def impl(a: Any, start: Any, n: Any, m: Any) -> Any:  # pragma: no cover - compiled
            return _rows_view(a, start, n, m)  # type: ignore[call-arg]  # typingctx: numba
        return impl


def _unpack(fb: Array, ib: IntArray) -> tuple[Any, ...]:
    """All the views into the packed buffers (the plant keeps some; 2-D views by
    :func:`_rows`). The compiled kernels make only the views they use (:func:`_servo_views`,
    :func:`_air_and_disturbance`): each view costs a kernel call some 10 ns."""
    ns, ne = ib[_IB_NSERVO], ib[_IB_NE]
    h = _FB_HEAD
    return (fb[_FB_SP:_FB_SP + 8], fb[_FB_CMD:_FB_CMD + 6], fb[_FB_LAG:_FB_LAG + 2],
            fb[_FB_LAGSTATE:_FB_LAGSTATE + 6], fb[_FB_APPLIED:_FB_APPLIED + 6],
            fb[_FB_SCHED:_FB_SCHED + 6], fb[_FB_DIST:_FB_DIST + 6],
            _rows(fb, _FB_FF, ns, 2), fb[_FB_INERTIA:_FB_INERTIA + 3],
            _rows(fb, _FB_PARTS, 3, 6),
            _rows(fb, h, ne, 3), _rows(fb, h + 3 * ne, ne, 6), _rows(fb, h + 9 * ne, ne, 5),
            ib[_IB_SERVO_ACT:_IB_SERVO_ACT + ns], ib[_IB_SERVO_SEL:_IB_SERVO_SEL + ns],
            ib[_IB_MOTOR:_IB_MOTOR + 6], ib[_IB_SEEN:_IB_HEAD],
            _rows(ib, _IB_HEAD, ne, 6))


def _servo_views(fb: Array, ib: IntArray) -> tuple[Array, IntArray, IntArray, Array]:
    """The wing servos' views into the packed buffers: the schedule parameters sp (8,), the
    servos' actuator ids (ns,), what each follows (ns,; 0 flap, 1 pitch) and their
    feedforward (ns, 2) (see :func:`_actuate`)."""
    ns = ib[_IB_NSERVO]
    return (_span(fb, _FB_SP, 8), _span(ib, _IB_SERVO_ACT, ns), _span(ib, _IB_SERVO_SEL, ns),
            _rows(fb, _FB_FF, ns, 2))


_servo_views_nb = jit(_servo_views)


def _air_and_disturbance(k: int, fb: Array, ib: IntArray, dist_tab: Array, wind_tab: Array,
                         site_xpos: Array, site_xmat: Array, xipos: Array, cvel: Array,
                         subtree_com: Array, xfrc: Array, fill_wind: bool) -> None:
    """The tail every actuation mode's step and stage kernels share (compiled): the
    aerodynamics (article Eqs. 4-7, docs/design.md §9) into xfrc_applied, then the disturbance
    (article Eq. 9). fill_wind: step k's uniform wind row goes into the element buffer first
    (unless the buffer is filled per element, ``_IB_WIND_EACH``); RK4's later stages pass
    False, the step kernel having filled it from the same row (the row is held over the
    step)."""
    ne = ib[_IB_NE]
    h = _FB_HEAD
    wind = _rows(fb, h, ne, 3)
    if fill_wind and ib[_IB_WIND_EACH] == 0:
        w0, w1, w2 = wind_tab[k, 0], wind_tab[k, 1], wind_tab[k, 2]
        for e in range(ne):
            wind[e, 0], wind[e, 1], wind[e, 2] = w0, w1, w2
    com = ib[_IB_COM]
    _wrench_c(site_xpos, site_xmat, xipos, cvel, subtree_com, wind, _rows(ib, _IB_HEAD, ne, 6),
              _rows(fb, h + 9 * ne, ne, 5), fb[_FB_RHO], site_xpos[com], xfrc,
              _rows(fb, _FB_PARTS, 3, 6), _rows(fb, h + 3 * ne, ne, 6))
    _add_disturbance_nb(dist_tab[k], ib[_IB_O1BODY] != 0, fb[_FB_MASS],
                        _span(fb, _FB_INERTIA, 3), ib[_IB_FUS], com, xipos, site_xpos,
                        site_xmat, xfrc, _span(fb, _FB_DIST, 6))


_air_and_disturbance_nb = jit(_air_and_disturbance)


def _substep_numba(k: int, t: float, fb: Array, ib: IntArray, dist_tab: Array,
                   wind_tab: Array, ctrl: Array, qpos: Array, qvel: Array,
                   warn: NDArray[np.int32], site_xpos: Array, site_xmat: Array, xipos: Array,
                   cvel: Array, subtree_com: Array, xfrc: Array) -> int:
    """Checks, actuation, aerodynamics and disturbance of physics step k at time t (compiled).

    fb, ib: the packed work buffers; dist_tab (n, 6): o1, o2 per step of the period;
    wind_tab (n, 3): uniform wind per step (unless the wind buffer is filled per element);
    the rest are MuJoCo's arrays (ctrl and xfrc_applied are written).
    """
    code = _check_state_nb(qpos, qvel, warn, _span(ib, _IB_SEEN, _IB_HEAD - _IB_SEEN))
    if code != _OK:
        return code
    sp, servo_act, servo_sel, servo_ff = _servo_views_nb(fb, ib)
    _actuate_nb(t, sp, servo_act, servo_sel, servo_ff, _span(ib, _IB_MOTOR, 6),
                _span(fb, _FB_CMD, 6), _span(fb, _FB_LAG, 2), _span(fb, _FB_LAGSTATE, 6),
                _span(fb, _FB_APPLIED, 6), _span(fb, _FB_SCHED, 6), ctrl)
    _air_and_disturbance_nb(k, fb, ib, dist_tab, wind_tab, site_xpos, site_xmat, xipos, cvel,
                            subtree_com, xfrc, True)
    return _OK


def _substep_numpy(k: int, t: float, fb: Array, ib: IntArray, dist_tab: Array,
                   wind_tab: Array, ctrl: Array, qpos: Array, qvel: Array,
                   warn: NDArray[np.int32], site_xpos: Array, site_xmat: Array, xipos: Array,
                   cvel: Array, subtree_com: Array, xfrc: Array) -> int:
    """:func:`_substep_numba` with the vectorised numpy aerodynamics (called from Python)."""
    code = _check_state_nb(qpos, qvel, warn, _span(ib, _IB_SEEN, _IB_HEAD - _IB_SEEN))
    if code != _OK:
        return code
    sp, servo_act, servo_sel, servo_ff = _servo_views(fb, ib)
    _actuate_nb(t, sp, servo_act, servo_sel, servo_ff, _span(ib, _IB_MOTOR, 6),
                _span(fb, _FB_CMD, 6), _span(fb, _FB_LAG, 2), _span(fb, _FB_LAGSTATE, 6),
                _span(fb, _FB_APPLIED, 6), _span(fb, _FB_SCHED, 6), ctrl)
    _air_and_disturbance_numpy(k, fb, ib, dist_tab, wind_tab, site_xpos, site_xmat, xipos,
                               cvel, subtree_com, xfrc, True)
    return _OK


def _air_and_disturbance_numpy(k: int, fb: Array, ib: IntArray, dist_tab: Array,
                               wind_tab: Array, site_xpos: Array, site_xmat: Array,
                               xipos: Array, cvel: Array, subtree_com: Array, xfrc: Array,
                               fill_wind: bool) -> None:
    """:func:`_air_and_disturbance` with the vectorised numpy aerodynamics (called from
    Python; the reference path)."""
    ne = int(ib[_IB_NE])
    h = _FB_HEAD
    wind = _rows(fb, h, ne, 3)
    if fill_wind and ib[_IB_WIND_EACH] == 0:
        wind[:] = wind_tab[k]
    com = int(ib[_IB_COM])
    aero.wrench_numpy(site_xpos, site_xmat, xipos, cvel, subtree_com, wind,
                      _rows(ib, _IB_HEAD, ne, 6), _rows(fb, h + 9 * ne, ne, 5),
                      float(fb[_FB_RHO]), site_xpos[com], xfrc, _rows(fb, _FB_PARTS, 3, 6),
                      _rows(fb, h + 3 * ne, ne, 6))
    _add_disturbance_nb(dist_tab[k], bool(ib[_IB_O1BODY]), float(fb[_FB_MASS]),
                        fb[_FB_INERTIA:_FB_INERTIA + 3], int(ib[_IB_FUS]), com, xipos,
                        site_xpos, site_xmat, xfrc, fb[_FB_DIST:_FB_DIST + 6])


_substep_nb = jit(_substep_numba)


# ------------------------------------------------------------------------------ model set-up


def _rot_x(angle: float) -> Array:
    """(4,) wxyz quaternion of a rotation by angle (rad) about +x."""
    return np.array([math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0])


# ------------------------------------------------------------------------------ the plant


class MujocoPlant(PlantBase):
    """The MJCF ornithopter as a :class:`~fwa_mj.plants.base.Plant` (docs/design.md §9).

    scenario: the resolved scenario (plant.limits, plant.mujoco, control period).
    aircraft: the aircraft the model is fitted to; default: the scenario's nominal aircraft
    scaled by plant.mass_scale and plant.inertia_scale (the plant flies the true aircraft, the
    controller keeps the nominal one).
    disturbance: article Eq. 29's o1 (m/s^2) and o2 (rad/s^2, body frame), applied on the
    fuselage at the com site as the force m o1 (world) and the torque R_WB (I o2). Two forms:
    a :class:`fwa_mj.disturbances.Disturbance`-like object (callable on an (n,) time array
    returning (o1 (n, 3), o2 (n, 3)), with attribute ``o1_body`` saying o1's frame), evaluated
    once per control period at every physics step's time; or a per-step callable
    ``disturbance(t, state) -> (o1 (3,) world, o2 (3,) body)``.
    wind: ``wind(t, p_W) -> (3,)`` m/s world, evaluated at the com once per physics step (the
    wind is taken uniform over the 1.1 m span; ``wind_at_elements=True`` evaluates it at each
    aerodynamic element instead, slower). None: the scenario's plant.mujoco.wind terms
    (uniform in space).
    model_path: MJCF file (default plant.mujoco.model, found by
    :func:`fwa_mj.plants.mujoco.model.files.model_file`).
    """

    #: True while MuJoCo's derived kinematics match qpos (after mj_forward, before a step)
    _kinematics_current = False

    def __init__(self, scenario: Scenario,
                 disturbance: TimeDisturbance | StateDisturbance | None = None,
                 wind: WindField | None = None,
                 model_path: str | Path | None = None,
                 *, wind_at_elements: bool = False, aircraft: AircraftConfig | None = None,
                 wind_tunnel: bool = False):
        from fwa_mj.plants.mujoco.actuation import make_actuation

        cfg = scenario.plant.mujoco
        ac = aircraft if aircraft is not None else resolved_aircraft(scenario)
        self.aircraft = ac
        lim = scenario.plant.limits
        self.scenario = scenario
        self.control_period_s = float(scenario.control_period_s)
        dt = physics_step(cfg)
        ratio = self.control_period_s / dt
        n_sub = int(round(ratio))
        if n_sub < 1 or abs(ratio - n_sub) > 1e-9 * ratio:
            raise ValueError(f"control_period_s = {self.control_period_s:g} s is not a whole "
                             f"multiple of the MuJoCo timestep plant.mujoco.timestep_s = {dt:g} s "
                             f"(ratio {ratio:.6g}); choose a timestep that divides the period")
        self.timestep_s = dt
        self.substeps = n_sub
        self._mass = float(ac.mass_kg)
        self._inertia = np.asarray(ac.inertia_kgm2, dtype=float)
        self._rho = float(ac.air_density_kgpm3)
        fl = cfg.flapping
        self.hold = bool(fl.hold)
        self._bias = math.radians(fl.bias_deg)
        self.aero_backend = aero.resolve_backend(cfg.aero.backend)
        #: how the controller's demand reaches the aircraft (docs/design.md §12)
        self.actuation = make_actuation(scenario, wind_tunnel=wind_tunnel)
        stage_kernel = self.actuation.stage_kernel(self.aero_backend)
        #: the aerodynamics, disturbance and wing schedule evaluated at every RK4 stage
        #: (plant.mujoco.coupling, :mod:`fwa_mj.plants.mujoco.stepping.stages`, docs/design.md §9)
        self.stage_coupled = stage_coupled(cfg) and stage_kernel is not None
        if cfg.coupling == "stage" and not self.stage_coupled:
            raise ValueError("plant.mujoco.coupling: stage coupling is built for RK4 only")

        path = model_file(model_path if model_path is not None else cfg.model)
        self.model_path = path
        spec = mujoco.MjSpec.from_file(str(path))
        geom = self._configure(spec, scenario)
        model = spec.compile()
        qmid = self._mid_stroke_qpos(model)
        deficit = _fit_fuselage(spec, model, qmid, self._mass, self._inertia)
        model = spec.compile()
        self.spec = spec
        self.model = model
        self.data = mujoco.MjData(model)
        props = _composite(model, qmid)
        self.mass_properties = MassProperties(props.mass_kg, props.com_B, props.inertia_B,
                                              deficit)
        self._lookup_ids(model, qmid)
        self._build_elements(model, cfg.aero, geom)

        # schedule (packed, see flap_schedule)
        sp = np.zeros(_S_LEN)
        sp[_S_AMP] = 0.0 if self.hold else math.radians(fl.amplitude_deg)
        sp[_S_BIAS] = self._bias
        sp[_S_OMEGA] = 2.0 * math.pi * ac.flap_frequency_hz
        up, down = math.radians(fl.pitch_up_deg), math.radians(fl.pitch_down_deg)
        sp[_S_PMID] = 0.5 * (up + down)
        sp[_S_PHALF] = 0.5 * (up - down)
        sp[_S_KAPPA] = PITCH_TRANSITION_SHARPNESS
        sp[_S_INVTANH] = 1.0 / math.tanh(PITCH_TRANSITION_SHARPNESS)
        self.flap_frequency_hz = float(ac.flap_frequency_hz)

        # lag (exact discretisation per physics step)
        tau = float(lim.lag_s)
        a = math.exp(-dt / tau) if tau > 0 else 0.0
        self._lag = np.array([a, tau / dt * (1.0 - a) if tau > 0 else 0.0])

        # disturbance and wind
        self._dist_vec: TimeDisturbance | None = None
        self._dist_ahead: tuple[Array, Array, int] | None = None  # see _disturbance_table
        self._dist_state: StateDisturbance | None = None
        self._o1_body = False
        if disturbance is not None:
            if hasattr(disturbance, "o1_body") or _takes_one_argument(disturbance):
                self._dist_vec = cast(TimeDisturbance, disturbance)
                self._o1_body = bool(getattr(disturbance, "o1_body", False))
            else:
                self._dist_state = cast(StateDisturbance, disturbance)
        self._wind_fn = wind
        self._wind_signal = None
        if wind is None and cfg.wind.terms:
            from fwa_mj.disturbances import Signal

            self._wind_signal = Signal(cfg.wind.terms)
        self._wind_at_elements = bool(wind_at_elements)

        # work arrays (no allocation per physics step), packed for the kernel
        ne = self.elements.count
        ns = self._servo_act.shape[0]
        fb = np.zeros(_FB_HEAD + _FB_PER_ELEMENT * ne + self.actuation.n_float)
        ib = np.zeros(_IB_HEAD + 6 * ne + self.actuation.n_int, dtype=np.int64)
        ib[_IB_NSERVO], ib[_IB_FUS], ib[_IB_COM], ib[_IB_NE] = ns, self._ids[0], self._ids[1], ne
        ib[_IB_SERVO_ACT:_IB_SERVO_ACT + ns] = self._servo_act
        ib[_IB_SERVO_SEL:_IB_SERVO_SEL + ns] = self._servo_sel
        ib[_IB_MOTOR:_IB_MOTOR + 6] = self._motor_act
        fb[_FB_SP:_FB_SP + _S_LEN] = sp
        fb[_FB_LAG:_FB_LAG + 2] = self._lag
        fb[_FB_FF:_FB_FF + 2 * ns] = self._servo_ff.ravel()
        fb[_FB_RHO] = self._rho
        fb[_FB_MASS] = self._mass
        fb[_FB_INERTIA:_FB_INERTIA + 3] = self._inertia
        ib[_IB_O1BODY] = int(self._o1_body)
        ib[_IB_WIND_EACH] = int(self._wind_at_elements and self._wind_fn is not None)
        self._fb, self._ib = fb, ib
        (self._sp, self._cmd, _, self._lag_state, self._applied_sum, self._sched, self._dist,
         _, _, self._parts, self._wind, self._elem, efl, _, _, _, self._seen,
         eint) = _unpack(fb, ib)
        efl[:] = self.elements.floats
        eint[:] = self.elements.ints
        self.actuation.bind(self, fb[_FB_HEAD + _FB_PER_ELEMENT * ne:], ib[_IB_HEAD + 6 * ne:])
        self._zeros6, self._zeros3 = np.zeros((n_sub, 6)), np.zeros((n_sub, 3))
        self._reason: str | None = None
        # telemetry (log_step / history)
        self._snap_pose = np.zeros((len(_BODIES), 7))
        self._snap_angles = np.zeros(4)
        self._snap_aero = np.zeros((len(aero.PART_NAMES), 6))
        self._snap_wind = np.zeros(3)
        self._log_wind = np.zeros((1024, 3))
        self._log_pose = np.zeros((1024, len(_BODIES), 7))
        self._log_angles = np.zeros((1024, 4))
        self._log_aero = np.zeros((1024, len(aero.PART_NAMES), 6))
        self._substep = self.actuation.substep(self.aero_backend)
        self._m_addr, self._d_addr = int(model._address), int(self.data._address)
        self._stages: StageCoupling | None = None
        if self.stage_coupled:
            from fwa_mj.plants.mujoco.stepping.stages import StageCoupling

            kernel_id = self.actuation.loop_kernel
            assert stage_kernel is not None and kernel_id is not None
            self._stages = StageCoupling(self, stage_kernel, kernel_id,
                                         self.aero_backend == "numba")
        self._loop, self._loop_kernel = self._period_loop(cfg.aero.backend)
        #: the period loop and the state check, ahead of time once the first compiled period
        #: has shown their arguments' types (fwa_mj/_aot.py)
        self._loop_chosen = False
        self._check: Callable[..., int] = _check_state_nb
        # the same for the per-step path's step kernel, at its first call
        self._substep_chosen = False
        self._loop_kernel_id = -1 if self.actuation.loop_kernel is None \
            else self.actuation.loop_kernel
        # the stage callback's context, which the compiled loop sets per step (empty: none)
        self._loop_ctx: tuple[IntArray, Array] = (np.zeros(1, dtype=np.int64), np.zeros(1))
        if self._stages is not None and self._stages.compiled:
            from fwa_mj.plants.mujoco.stepping.stages import CTX_F, CTX_I

            self._loop_ctx = (CTX_I, CTX_F)
        self._no_imu = (np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                        np.zeros((0, 4)))
        # IMU: sampled every _imu_every physics steps from the MJCF sensors (docs/design.md §13)
        self._imu_every = 0
        self._imu: ImuSamples | None = None
        if self._imu_adr is not None:
            every = 1.0 / (scenario.sensors.imu.rate_hz * dt)
            if abs(every - round(every)) > 1e-9 * every or round(every) < 1:
                raise ValueError(f"an IMU at {scenario.sensors.imu.rate_hz:g} Hz needs a whole "
                                 f"number of physics steps ({dt:g} s) per sample")
            self._imu_every = int(round(every))
            n_imu = n_sub // self._imu_every
            self._imu_buf = (np.zeros(n_imu), np.zeros((n_imu, 3)), np.zeros((n_imu, 3)))
            # free-joint velocity and attitude at the n_imu + 1 sample boundaries
            self._imu_v = np.zeros((n_imu + 1, 3))
            self._imu_q = np.zeros((n_imu + 1, 4))
            self.imu_accel_instant_B = np.zeros((n_imu, 3))  # the MJCF accelerometer
        self.reset(PlantState(np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3)))

    # -------------------------------------------------------------------------- set-up helpers

    def _configure(self, spec: mujoco.MjSpec, sc: Scenario) -> dict[str, float]:
        """Options, limits, held wings and strip sites on the spec; returns the wing geometry."""
        cfg = sc.plant.mujoco
        opt = spec.option
        opt.timestep = physics_step(cfg)
        opt.integrator = _INTEGRATORS[cfg.integrator]
        opt.gravity = np.array([0.0, 0.0, -self.aircraft.gravity_mps2])
        opt.density = 0.0  # MuJoCo's fluid model stays off: the rig computes the aerodynamics
        opt.viscosity = 0.0
        opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        if all(g.contype == 0 and g.conaffinity == 0 for g in spec.geoms):
            # visual geoms only: skip collision detection (~0.5 us per RK4 stage); a model
            # with a collidable ground keeps its contacts
            opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        if not sc.sensors.imu.enabled:  # an accelerometer costs mj_rnePostConstraint per step
            for name in _IMU_SENSORS:
                sensor = spec.sensor(name)
                if sensor is not None:  # a model without an IMU flies without one
                    spec.delete(sensor)
        self.actuation.configure(spec, sc)

        # wing planform from the membrane geoms, checked against AircraftConfig (docs/design.md §2)
        g = spec.geom("wing_left_membrane")
        chord = 2.0 * float(g.size[0])
        root = abs(float(g.pos[1])) - float(g.size[1])
        tip = abs(float(g.pos[1])) + float(g.size[1])
        x_le = float(g.pos[0]) + float(g.size[0])
        area = 2.0 * (tip - root) * chord
        ac = self.aircraft
        if abs(tip - ac.half_span_m) > _REL_TOL * ac.half_span_m or \
                abs(area - ac.wing_area_m2) > _REL_TOL * ac.wing_area_m2:
            raise ValueError(f"{spec.modelname or 'model'}: wing half-span {tip:.6g} m and area "
                             f"{area:.6g} m^2 do not match aircraft.half_span_m = "
                             f"{ac.half_span_m:g} and aircraft.wing_area_m2 = "
                             f"{ac.wing_area_m2:g}; edit the model's wing geoms")

        # blade-element strips (article Eq. 4): sites at the quarter chord, mid-strip
        n = sc.plant.mujoco.aero.strips
        for wing, side in zip(_WINGS, (1.0, -1.0), strict=True):
            body = spec.body(wing)
            for j in range(n):
                y = side * (root + (j + 0.5) * (tip - root) / n)
                body.add_site(name=f"{wing}_strip{j:02d}", pos=[x_le - 0.25 * chord, y, 0.0],
                              group=4, size=[0.004, 0.004, 0.004])
        if self.hold:  # wings welded at mid-stroke: one rigid body (docs/design.md §9 cross-check)
            for name in _SERVO_JOINTS:
                spec.delete(spec.actuator(f"{name}_servo"))
                spec.delete(spec.joint(name))
            spec.body("wing_left").quat = _rot_x(self._bias)
            spec.body("wing_right").quat = _rot_x(-self._bias)
        return {"chord": chord, "root": root, "tip": tip, "x_le": x_le}

    def _mid_stroke_qpos(self, model: mujoco.MjModel) -> Array:
        """qpos of the mid-stroke pose: fuselage at the origin, flap = bias, pitch = 0."""
        q = model.qpos0.copy()
        if not self.hold:
            for name in ("flap_left", "flap_right"):
                q[model.jnt_qposadr[model.joint(name).id]] = self._bias
        return q

    def _period_loop(self, backend: str) -> tuple[Callable[..., tuple[int, int]] | None, int]:
        """The compiled period loop (:mod:`fwa_mj.plants.mujoco.stepping.loop`) and the actuation's
        kernel number in it, or (None, 0): the per-step path (the numpy aerodynamics, no
        numba, no loadable libmujoco; the last is said once per process)."""
        kernel = self.actuation.loop_kernel
        if self.aero_backend != "numba" or kernel is None:
            return None, 0
        if self._stages is not None and not self._stages.compiled:
            _say_once(f"fwa-mj: the MuJoCo plant steps from Python, one call per physics step "
                      f"and RK4 stage (slower; same results): {self._stages.reason}")
            return None, 0
        from fwa_mj.plants.mujoco.stepping import loop

        if loop.period_loop is None:
            _say_once(f"fwa-mj: the MuJoCo plant steps from Python, one call per physics step "
                      f"(slower; same results): {loop.UNAVAILABLE_REASON}")
            return None, 0
        return loop.period_loop, kernel

    def _lookup_ids(self, m: mujoco.MjModel, qmid: Array) -> None:
        root = m.joint("root")
        if root.type[0] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError("the model's 'root' joint must be a free joint")
        self._qadr = int(m.jnt_qposadr[root.id])
        self._vadr = int(m.jnt_dofadr[root.id])
        self._body = {name: m.body(name).id for name in _BODIES}
        self._body_ids = np.array(list(self._body.values()), dtype=np.int64)
        site = m.site("com")
        if m.site_bodyid[site.id] != self._body["fuselage"] or np.any(m.site_pos[site.id]) \
                or np.any(m.site_quat[site.id] != [1, 0, 0, 0]):
            raise ValueError("the 'com' site must sit at the fuselage frame's origin, unrotated")
        self._ids = np.array([self._body["fuselage"], site.id], dtype=np.int64)
        # the measurement path: MJCF sensors at the com site (docs/design.md §9), looked up once
        self._sensor_adr = {}
        for name, dim in _SENSORS.items():
            sid = m.sensor(name).id
            if int(m.sensor_dim[sid]) != dim:
                raise ValueError(f"sensor {name!r} must have dimension {dim}")
            self._sensor_adr[name] = int(m.sensor_adr[sid])
        self._imu_adr: tuple[int, int] | None = None
        if self.scenario.sensors.imu.enabled:
            imu = m.site(IMU_SITE)
            if m.site_bodyid[imu.id] != self._body["fuselage"] or np.any(m.site_pos[imu.id]) \
                    or np.any(m.site_quat[imu.id] != [1, 0, 0, 0]):
                raise ValueError("the 'imu' site must sit at the fuselage frame's origin, "
                                 "unrotated (its velocity is the free joint's)")
            gy, ac = (m.sensor(name) for name in _IMU_SENSORS)
            if int(m.sensor_dim[gy.id]) != 3 or int(m.sensor_dim[ac.id]) != 3:
                raise ValueError("the IMU sensors imu_gyro and imu_accel must be 3-D")
            self._imu_adr = (int(m.sensor_adr[gy.id]), int(m.sensor_adr[ac.id]))
        self._motor_act = self.actuation.motor_ids(m)
        self._joint_qadr: dict[str, int] = {}
        self._joint_dadr: dict[str, int] = {}
        servo_act, servo_sel, servo_ff = [], [], []
        if not self.hold:
            d = mujoco.MjData(m)
            d.qpos[:] = qmid
            mujoco.mj_forward(m, d)
            M = np.zeros((m.nv, m.nv))
            mujoco.mj_fullM(m, d, M)
            for name in _SERVO_JOINTS:
                j = m.joint(name).id
                a = m.actuator(f"{name}_servo")
                kp, kv = float(a.gainprm[0]), -float(a.biasprm[2])
                if a.biasprm[1] != -kp or kp <= 0:
                    raise ValueError(f"actuator {name}_servo must be a position servo")
                J = float(M[m.jnt_dofadr[j], m.jnt_dofadr[j]])
                servo_act.append(a.id)
                servo_sel.append(0 if name.startswith("flap") else 1)
                servo_ff.append((kv / kp, J / kp))
                self._joint_qadr[name] = int(m.jnt_qposadr[j])
                self._joint_dadr[name] = int(m.jnt_dofadr[j])
        self._servo_act = np.array(servo_act, dtype=np.int64)
        self._servo_sel = np.array(servo_sel, dtype=np.int64)
        self._servo_ff = np.array(servo_ff, dtype=float).reshape(-1, 2)

    def _build_elements(self, m: mujoco.MjModel, acfg: Any, geom: dict[str, float]) -> None:
        rows = []
        coef = aero.COEFFICIENT_SETS.index(acfg.coefficients)
        nul = (0.0, 0.0, 0.0)

        def add(name: str, site: str, part: int, kind: int, cid: int, area: float,
                cda: tuple[float, float, float]) -> None:
            sid = m.site(site).id
            body = int(m.site_bodyid[sid])
            rows.append((name, sid, body, int(m.body_rootid[body]), part, kind, cid, area, cda))

        if acfg.wings:
            dA = (geom["tip"] - geom["root"]) * geom["chord"] / acfg.strips
            for wing in _WINGS:
                for j in range(acfg.strips):
                    add(f"{wing}_strip{j:02d}", f"{wing}_strip{j:02d}", aero.WINGS,
                        aero.SURFACE, coef, dA, nul)
        if acfg.fuselage:
            add("fuselage", "fuselage_cp", aero.FUSELAGE, aero.BODY_DRAG, 0, 0.0,
                FUSELAGE_DRAG_AREA_M2)
        if acfg.tail:
            gh, gv = m.geom("tail_horizontal"), m.geom("tail_vertical")
            add("tail_horizontal", "tail_h_cp", aero.TAIL, aero.SURFACE, aero.FLAT_PLATE,
                4.0 * float(gh.size[0] * gh.size[1]), nul)
            add("tail_vertical", "tail_v_cp", aero.TAIL, aero.SURFACE, aero.FLAT_PLATE,
                4.0 * float(gv.size[0] * gv.size[2]), nul)
        # a moving centre of pressure on the wing strips only: the tail surfaces are hinged at
        # their quarter chord and fly at small angles of attack (docs/design.md §9)
        cop_chord = geom["chord"] if acfg.center_of_pressure == "moving" else 0.0
        chords = [cop_chord if r[4] == aero.WINGS else 0.0 for r in rows]
        self.elements = aero.AeroElements.build(rows, chords)

    # -------------------------------------------------------------------------- Plant protocol

    def reset(self, state: PlantState) -> None:
        """Put the aircraft in `state` at t = 0; wings on their schedule, actuators at rest."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        q = np.asarray(state.q_WB, dtype=float)
        qa, va = self._qadr, self._vadr
        d.qpos[qa:qa + 3] = state.p_W
        d.qpos[qa + 3:qa + 7] = q / np.linalg.norm(q)
        d.qvel[va:va + 3] = state.v_W
        d.qvel[va + 3:va + 6] = state.omega_B  # free-joint angular qvel is in the body frame
        flap_schedule(0.0, self._sp, self._sched)
        for name, adr in self._joint_qadr.items():
            j = 0 if name.startswith("flap") else 3
            d.qpos[adr] = self._sched[j]
            d.qvel[self._joint_dadr[name]] = self._sched[j + 1]
        if self._joint_qadr:
            self._balance_momentum()
        d.time = 0.0
        d.xfrc_applied[:] = 0.0
        self._lag_state[:] = 0.0
        self.actuation.reset()
        self._parts[:] = 0.0
        self._elem[:] = 0.0
        self._seen[:] = 0
        self._reason = None
        mujoco.mj_forward(m, d)
        self._kinematics_current = True

    def _balance_momentum(self) -> None:
        """Set the free joint's velocity so that the whole aircraft has the momentum the
        scenario's state gives it (docs/design.md §9).

        The scenario's (v_W, omega_B) is the fuselage's velocity with the wings at rest
        relative to it; the wings start moving on their schedule, and their momentum would
        otherwise be taken from (or given to) the fuselage for the whole run: a 0.33 m/s climb
        and a pitch rate at t = 0 with the shipped schedule. The centroidal momentum (linear
        momentum, angular momentum about the composite centre of mass, mj_subtreeVel) is linear
        in qvel at fixed qpos, so the free joint's six velocities that give the momentum of
        (v_W, omega_B, wings at rest) with the wings moving are the solution of a 6 x 6 system.
        """
        m, d = self.model, self.data
        va = self._vadr
        root = self._body["fuselage"]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)

        def momentum(qvel: Array) -> Array:
            d.qvel[:] = qvel
            mujoco.mj_comVel(m, d)
            mujoco.mj_subtreeVel(m, d)
            return np.concatenate([d.subtree_linvel[root] * m.body_subtreemass[root],
                                   d.subtree_angmom[root]])

        qvel = d.qvel.copy()
        target_q = np.zeros_like(qvel)
        target_q[va:va + 6] = qvel[va:va + 6]
        target = momentum(target_q)
        wings_q = qvel.copy()
        wings_q[va:va + 6] = 0.0
        wings = momentum(wings_q)
        A = np.zeros((6, 6))
        for i in range(6):
            e = np.zeros_like(qvel)
            e[va + i] = 1.0
            A[:, i] = momentum(e)
        qvel[va:va + 6] = np.linalg.solve(A, target - wings)
        d.qvel[:] = qvel

    def step(self, t: float, F_B: Array, M_B: Array) -> None:
        """Advance one control period from t with the commanded (3,) F_B (N), (3,) M_B (N m)."""
        if self._reason is not None:
            return  # the run has ended; never step a broken state
        F = np.asarray(F_B, dtype=float)
        M = np.asarray(M_B, dtype=float)
        if not (np.isfinite(F).all() and np.isfinite(M).all()):
            self._reason = (f"non-finite command at t = {t:.6g} s: F_B = {F.tolist()}, "
                            f"M_B = {M.tolist()}")
            return
        self._snapshot()
        self.actuation.command(t, F, M)
        done = self._advance(t, self.substeps)
        self.actuation.finish(done)
        if self._imu_every and done == self.substeps:
            tb, gb, ab = self._imu_buf
            d = self.data
            self._imu_v[-1] = d.qvel[self._vadr:self._vadr + 3]
            self._imu_q[-1] = d.qpos[self._qadr + 3:self._qadr + 7]
            self.imu_accel_instant_B[:] = ab
            dt_imu = self._imu_every * self.timestep_s
            acc = np.empty_like(ab)
            for j in range(acc.shape[0]):
                q = self._imu_q[j] + self._imu_q[j + 1]  # the interval's middle (2nd order)
                R = quat_to_rotmat(q / np.linalg.norm(q))
                a_W = (self._imu_v[j + 1] - self._imu_v[j]) / dt_imu
                a_W[2] += self.aircraft.gravity_mps2
                acc[j] = R.T @ a_W
            self._imu = ImuSamples(tb.copy(), gb.copy(), acc)

    def imu_samples(self) -> ImuSamples | None:
        """The IMU's true samples of the last period, one every `_imu_every` physics steps:
        the MJCF gyro at the imu site (its rate at the sample's start) and the specific force
        as a delta-velocity accelerometer, R^T ((v_{j+1} - v_j) / dt + g e_z) with v the imu
        site's velocity (the free joint's origin) at the sample's bounds and R at its middle:
        the interval's mean, whatever the integrator does within it. The MJCF accelerometer
        (kept as imu_accel_instant_B) gives the acceleration at each step's first RK4 stage,
        which on the flapping model differs from the step's mean by some 5 m/s^2
        (docs/design.md §13)."""
        return self._imu

    def state(self) -> PlantState:
        """State of the com site read from the MJCF sensors (framepos, framelinvel, framequat,
        gyro): p_W, v_W (world), q_WB (wxyz), omega_B (body). mj_step leaves sensordata from
        before its last integration, so the sensors are recomputed for the current state
        first (mj_forward: one call per control period). The rig adds its seeded noise to
        these; MuJoCo's own sensor noise attribute does nothing."""
        d = self.data
        mujoco.mj_forward(self.model, d)
        self._kinematics_current = True  # _snapshot needs no mj_kinematics of its own
        sd, a = d.sensordata, self._sensor_adr
        return PlantState(sd[a["com_pos"]:a["com_pos"] + 3].copy(),
                          sd[a["com_linvel"]:a["com_linvel"] + 3].copy(),
                          sd[a["com_quat"]:a["com_quat"] + 4].copy(),
                          sd[a["com_gyro"]:a["com_gyro"] + 3].copy())

    def true_state(self) -> PlantState:
        """The free joint's own state (what the sensors measure), without recomputation."""
        qa, va = self._qadr, self._vadr
        d = self.data
        return PlantState(d.qpos[qa:qa + 3].copy(), d.qvel[va:va + 3].copy(),
                          d.qpos[qa + 3:qa + 7].copy(), d.qvel[va + 3:va + 6].copy())

    def applied(self) -> tuple[Array, Array]:
        """(F_B, M_B) delivered over the last period: in wrench mode the motors' period mean
        after limits and lag; in flapping mode the map's wrench of the actuators' state
        (:meth:`fwa_mj.plants.mujoco.actuation.flapping.FlappingActuation.applied`)."""
        return self.actuation.applied()

    def warnings(self) -> str | None:
        """Why the run must stop (non-finite command or state, MuJoCo warning), or None."""
        return self._reason

    # -------------------------------------------------------------------------- telemetry

    def _snapshot(self) -> None:
        """Body poses and wing angles at the start of the period (t_k), for log_step."""
        d = self.data
        if not self._kinematics_current:
            mujoco.mj_kinematics(self.model, d)
        ids = self._body_ids
        self._snap_pose[:, 0:3] = d.xpos[ids]  # one gather each, not a loop over the bodies
        self._snap_pose[:, 3:7] = d.xquat[ids]
        if self.hold:
            self._snap_angles[:] = (self._bias, self._bias, 0.0, 0.0)
        for i, adr in enumerate(self._joint_qadr.values()):
            self._snap_angles[i] = d.qpos[adr]

    def log_step(self, k: int) -> None:
        """Keep row k of the telemetry (called by the runner after each step).

        Row k holds the values at the start of the period that was just flown (t_k, as the
        runner's other histories): body poses and wing angles, and the aerodynamic wrench and
        the wind (at the com) of that period's first physics step.
        """
        if k >= self._log_pose.shape[0]:
            n = max(2 * self._log_pose.shape[0], k + 1)
            self._log_pose = np.resize(self._log_pose, (n,) + self._log_pose.shape[1:])
            self._log_angles = np.resize(self._log_angles, (n, 4))
            self._log_aero = np.resize(self._log_aero, (n,) + self._log_aero.shape[1:])
            self._log_wind = np.resize(self._log_wind, (n, 3))
        self._log_pose[k] = self._snap_pose
        self._log_angles[k] = self._snap_angles
        self._log_aero[k] = self._snap_aero
        self._log_wind[k] = self._snap_wind
        self.actuation.log_step(k)

    def history(self, n: int) -> dict[str, Any]:
        """The first n rows of the telemetry kept by :meth:`log_step`.

        body_poses: {body: (n, 7) [x y z qw qx qy qz] world}; wing_angles: {joint: (n,) rad};
        aero_wrench_W: {part: (n, 6) force N, moment N m about the com site, world};
        wind_W: (n, 3) m/s, the wind at the com, world (only when the plant has wind).
        """
        n = min(n, self._log_pose.shape[0])
        wind = ({"wind_W": self._log_wind[:n].copy()}
                if self._wind_signal is not None or self._wind_fn is not None else {})
        return {**wind, **self.actuation.history(n),
            "body_poses": {name: self._log_pose[:n, i].copy()
                           for i, name in enumerate(self._body)},
            "wing_angles": {name: self._log_angles[:n, i].copy()
                            for i, name in enumerate(_SERVO_JOINTS)},
            "aero_wrench_W": {name: self._log_aero[:n, i].copy()
                              for i, name in enumerate(aero.PART_NAMES)},
        }

    def flap_angles(self) -> dict[str, float]:
        """Wing joint angles now, rad: flap_left/right (tip up +), pitch_left/right (LE up +)."""
        if self.hold:
            return {"flap_left": self._bias, "flap_right": self._bias, "pitch_left": 0.0,
                    "pitch_right": 0.0}
        return {name: float(self.data.qpos[adr]) for name, adr in self._joint_qadr.items()}

    def schedule(self, t: float) -> Array:
        """(6,) the wing schedule at t: phi, phi', phi'' (flap), theta, theta', theta'' (pitch).

        rad, rad/s, rad/s^2 (:func:`flap_schedule`); with flapping.hold, phi = bias, theta = 0.
        """
        out = np.zeros(6)
        if self.hold:
            out[0] = self._bias
        else:
            flap_schedule(t, self._sp, out)
        return out

    def body_poses(self) -> dict[str, tuple[Array, Array]]:
        """World poses now of fuselage, wing_left, wing_right, tail: (pos (3,) m, quat wxyz)."""
        mujoco.mj_kinematics(self.model, self.data)
        return {name: (self.data.xpos[b].copy(), self.data.xquat[b].copy())
                for name, b in self._body.items()}

    def wing_forces(self) -> dict[str, tuple[Array, Array]]:
        """Last physics step's aerodynamic wrench per part (wings, fuselage, tail).

        (force (3,) N, moment (3,) N m about the com site), both in the world frame.
        """
        return {name: (self._parts[i, 0:3].copy(), self._parts[i, 3:6].copy())
                for i, name in enumerate(aero.PART_NAMES)}

    def element_forces(self) -> tuple[tuple[str, ...], Array, Array]:
        """Last physics step's per-element forces: names, the points they acted at (n, 3) m
        (a wing strip's centre of pressure or the element's site, at that step's state) and the
        forces (n, 3) N, world."""
        return self.elements.names, self._elem[:, 3:6].copy(), self._elem[:, 0:3].copy()

    # -------------------------------------------------------------------------- inner loop

    def air_velocity_B(self, t: float, state: PlantState) -> Array:
        """(3,) air velocity relative to the com in the body frame, m/s: the plant's wind at
        the com at t minus the com's velocity (a headwind V gives (-V, 0, 0))."""
        if self._wind_signal is not None:
            w = self._wind_signal.at_scalar(t)
        elif self._wind_fn is not None:
            w = np.asarray(self._wind_fn(t, state.p_W), dtype=float)
        else:
            w = np.zeros(3)
        q = state.q_WB
        # sqrt(q . q) is np.linalg.norm's own arithmetic for a vector, without its wrapper
        return quat_to_rotmat(q / math.sqrt(q.dot(q))).T @ (w - state.v_W)

    def hold_run(self, n_steps: int, wind_W: Array | None = None,
                 elements: Array | None = None, omega_B: Array | None = None) -> Array:
        """Advance n physics steps with the fuselage pinned at its current pose and at rest.

        The wings flap on their schedule; the free joint's qpos/qvel are restored before every
        step, so the aerodynamics always see the held aircraft (trim analysis, tests). No
        disturbance, no motor command. wind_W (3,) m/s: uniform wind for the run (e.g. a
        headwind standing in for airspeed); None: still air.
        Returns (n, 3, 6): per step and part (wings, fuselage, tail) the aerodynamic force and
        moment about the com site, world frame (as :meth:`wing_forces`). elements: (n, ne, 6)
        receives each element's force (world, N) and point (world, m) per step. omega_B: (3,)
        rad/s, the held body turns at this constant body rate about the com site instead of
        resting: its pose stays pinned, so the air sees the rotation at that instant (a
        rotary balance: the body-rate derivatives of the wrench map, docs/design.md §12).
        """
        qa, va = self._qadr, self._vadr
        pin = self.data.qpos[qa:qa + 7].copy()
        out = np.zeros((n_steps, len(aero.PART_NAMES), 6))
        self._cmd[:] = 0.0
        wind = np.zeros(3) if wind_W is None else np.asarray(wind_W, dtype=float)
        self._advance(float(self.data.time), n_steps, pin=pin, record=out, wind_W=wind,
                      elements=elements, pin_omega_B=omega_B)
        self.data.qpos[qa:qa + 7] = pin
        self.data.qvel[va:va + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)
        return out

    def _tables(self, times: Array, held: bool, wind_W: Array | None) -> tuple[Array, Array]:
        """Per-step disturbance (n, 6) = (o1, o2) and uniform wind (n, 3) for this period."""
        n = times.shape[0]
        if self._zeros6.shape[0] != n:
            self._zeros6, self._zeros3 = np.zeros((n, 6)), np.zeros((n, 3))
        dist_tab, wind_tab = self._zeros6, self._zeros3
        if not held and self._dist_vec is not None:
            dist_tab = self._disturbance_table(times)
        elif not held and self._dist_state is not None:
            dist_tab = np.zeros((n, 6))  # filled step by step
        if wind_W is not None:
            wind_tab = np.broadcast_to(wind_W, (n, 3)).copy()
        elif self._wind_signal is not None:
            wind_tab = np.ascontiguousarray(self._wind_signal.at(times), dtype=float)
        elif self._wind_fn is not None:
            wind_tab = np.zeros((n, 3))  # filled step by step
        return dist_tab, wind_tab

    def _disturbance_table(self, times: Array) -> Array:
        """(n, 6) o1, o2 at the period's `times`.

        A disturbance that is elementwise in time (``elementwise_in_time``, as
        :class:`fwa_mj.disturbances.Disturbance`) is evaluated for the next
        :data:`_DIST_AHEAD` periods in one call, each period's times built exactly as
        :meth:`_advance` builds them, and sliced: the same operations on the same numbers, at
        a fraction of the per-call cost (some 45 us a period). A period whose times are not
        the table's rows bit for bit is evaluated on its own.
        """
        assert self._dist_vec is not None
        n = times.shape[0]
        ahead = self._dist_ahead
        if ahead is not None:
            tab_times, tab, ahead_n = ahead
            i = int(round((times[0] - tab_times[0]) / self.control_period_s)) * n
            # rows built from the same start, count and step as `times` are `times`
            if 0 <= i <= tab_times.shape[0] - n and tab_times[i] == times[0] \
                    and ahead_n == n:
                return tab[i:i + n]
        ts, t0 = self.control_period_s, float(times[0])
        k0 = int(round(t0 / ts))
        if not getattr(self._dist_vec, "elementwise_in_time", False) or k0 * ts != t0:
            o1, o2 = self._dist_vec(times)
            return np.hstack([np.asarray(o1, dtype=float), np.asarray(o2, dtype=float)])
        blocks = []
        for j in range(_DIST_AHEAD):  # the times _advance makes for periods k0 .. k0 + 99
            b = np.arange(n, dtype=np.float64)
            b *= self.timestep_s
            b += (k0 + j) * ts
            blocks.append(b)
        tab_times = np.concatenate(blocks)
        o1, o2 = self._dist_vec(tab_times)
        tab = np.hstack([np.asarray(o1, dtype=float), np.asarray(o2, dtype=float)])
        self._dist_ahead = (tab_times, tab, n)
        return tab[0:n]

    def _advance(self, t0: float, n: int, pin: Array | None = None,
                 record: Array | None = None, wind_W: Array | None = None,
                 elements: Array | None = None, pin_omega_B: Array | None = None) -> int:
        """n physics steps from t0; returns how many were taken (fewer when the run broke).

        pin: hold the free joint at this qpos (7,) and at rest (no disturbance then), or
        turning at the body rate pin_omega_B (3,) rad/s about the com site (the free joint's
        origin; the pose stays pinned); record:
        (n, 3, 6) receives the per-part aerodynamic wrench of every step; wind_W: uniform wind
        overriding the plant's wind for these steps.
        """
        self._kinematics_current = False  # the state moves on from here
        times = np.arange(n, dtype=np.float64)
        times *= self.timestep_s
        times += t0
        dist_tab, wind_tab = self._tables(times, pin is not None, wind_W)
        dist_state = self._dist_state if pin is None else None
        wind_fn = self._wind_fn if wind_W is None and self._wind_signal is None else None
        imu_every = self._imu_every if pin is None else 0
        self.data.time = t0
        stages = self._stages
        with stages.steps(dist_tab, wind_tab) if stages is not None else nullcontext():
            if (self._loop is not None and pin is None and record is None and elements is None
                    and wind_W is None and wind_fn is None and dist_state is None):
                return self._advance_compiled(t0, n, dist_tab, wind_tab, imu_every)
            return self._advance_steps(t0, n, dist_tab, wind_tab, pin, pin_omega_B, record,
                                       elements, wind_W, wind_fn, dist_state, imu_every)

    def _advance_steps(self, t0: float, n: int, dist_tab: Array, wind_tab: Array,
                       pin: Array | None, pin_omega_B: Array | None, record: Array | None,
                       elements: Array | None, wind_W: Array | None,
                       wind_fn: WindField | None, dist_state: StateDisturbance | None,
                       imu_every: int) -> int:
        """:meth:`_advance`'s per-step path: a call from Python per physics step."""
        m, d = self.model, self.data
        dt = self.timestep_s
        qa, va = self._qadr, self._vadr
        qpos, qvel, ctrl, xfrc = d.qpos, d.qvel, d.ctrl, d.xfrc_applied
        site_xpos, site_xmat, xipos = d.site_xpos, d.site_xmat, d.xipos
        cvel, subtree_com = d.cvel, d.subtree_com
        warn = d.warning.number
        fb, ib, parts = self._fb, self._ib, self._parts
        if not self._substep_chosen:
            # ahead of time when the arguments have the export's types (fwa_mj/_aot.py): the
            # plant's own buffers and MuJoCo's arrays, the same every call
            self._substep_chosen = True
            from fwa_mj.plants.mujoco.actuation.flapping import KERNEL_FLAPPING
            from fwa_mj.plants.mujoco.actuation.wrench import KERNEL_WRENCH

            name = {KERNEL_WRENCH: "mujoco_substep_wrench",
                    KERNEL_FLAPPING: "mujoco_substep_flapping"}.get(self._loop_kernel_id)
            args = (0, 0.0, fb, ib, dist_tab, wind_tab, d.ctrl, d.qpos, d.qvel,
                    d.warning.number, d.site_xpos, d.site_xmat, d.xipos, d.cvel, d.subtree_com,
                    d.xfrc_applied)
            if self.aero_backend == "numba" and name is not None:
                self._substep = _aot.chosen(name, self._substep, args)
            self._choose_check()
        sub = self._substep
        stages = self._stages
        kin, com_pos, com_vel, mj_step = (mujoco.mj_kinematics, mujoco.mj_comPos,
                                          mujoco.mj_comVel, mujoco.mj_step)
        wind_each = bool(ib[_IB_WIND_EACH])
        if wind_W is not None:
            ib[_IB_WIND_EACH] = 0
        if imu_every:
            imu_t, imu_g, imu_a = self._imu_buf
            sd = d.sensordata
            ga, aa = self._imu_adr  # type: ignore[misc]  # set with _imu_every
        try:
            for k in range(n):
                tk = t0 + k * dt
                if pin is not None:
                    qpos[qa:qa + 7] = pin
                    qvel[va:va + 6] = 0.0
                    if pin_omega_B is not None:  # MuJoCo: a free joint's rate is local
                        qvel[va + 3:va + 6] = pin_omega_B
                kin(m, d)  # bring MuJoCo's derived arrays up to the current state
                com_pos(m, d)
                com_vel(m, d)
                if wind_fn is not None:
                    self._fill_wind(tk, wind_tab[k], wind_each)
                if dist_state is not None:
                    # the joint state is current (kin above); state() would re-run
                    # mj_forward inside the physics loop for the sensors' sake
                    o1, o2 = dist_state(tk, self.true_state())
                    dist_tab[k, 0:3], dist_tab[k, 3:6] = o1, o2
                code = sub(k, tk, fb, ib, dist_tab, wind_tab, ctrl, qpos, qvel, warn,
                           site_xpos, site_xmat, xipos, cvel, subtree_com, xfrc)
                if code != _OK:
                    self._set_reason(code, tk)
                    return k
                if record is not None:
                    record[k] = parts
                if elements is not None:
                    elements[k] = self._elem  # force and the point it acts at
                if k == 0:
                    self._snap_aero[:] = parts
                    self._snap_wind[:] = wind_tab[0]
                if imu_every and k % imu_every == 0:
                    self._imu_v[k // imu_every] = qvel[va:va + 3]
                    self._imu_q[k // imu_every] = qpos[qa + 3:qa + 7]
                if stages is not None:
                    stages.step(k, tk)
                mj_step(m, d)
                if imu_every and k % imu_every == 0:
                    # mj_step's own mj_forward computed the sensors at this step's state and
                    # inputs (before integrating): the sample at tk, at no extra cost
                    j = k // imu_every
                    imu_t[j] = tk
                    imu_g[j] = sd[ga:ga + 3]
                    imu_a[j] = sd[aa:aa + 3]
        finally:
            ib[_IB_WIND_EACH] = int(wind_each)
            self.actuation.after_steps()
        code = self._check(qpos, qvel, warn, self._seen)
        if code != _OK:
            self._set_reason(code, t0 + n * dt)
        return n

    def _advance_compiled(self, t0: float, n: int, dist_tab: Array, wind_tab: Array,
                          imu_every: int) -> int:
        """:meth:`_advance`'s per-step loop as one compiled call (:mod:`.loop`), the same
        operations in the same order; returns the steps taken."""
        d = self.data
        assert self._loop is not None
        if imu_every:
            imu_t, imu_g, imu_a = self._imu_buf
            ga, aa = self._imu_adr  # type: ignore[misc]  # set with _imu_every
            imu_v, imu_q = self._imu_v, self._imu_q
        else:
            imu_t, imu_g, imu_a, imu_v, imu_q = self._no_imu
            ga = aa = 0
        dt = self.timestep_s
        ctx_i, ctx_f = self._loop_ctx
        args = (self._loop_kernel, self._m_addr, self._d_addr, t0, dt, n, self._fb, self._ib,
                dist_tab, wind_tab, d.ctrl, d.qpos, d.qvel, d.warning.number, d.site_xpos,
                d.site_xmat, d.xipos, d.cvel, d.subtree_com, d.xfrc_applied, self._parts,
                self._snap_aero, self._snap_wind, imu_every, self._qadr, self._vadr,
                d.sensordata, ga, aa, imu_t, imu_g, imu_a, imu_v, imu_q, ctx_i, ctx_f)
        if not self._loop_chosen:
            # ahead of time when the arguments have the export's types (fwa_mj/_aot.py):
            # they are the plant's own buffers and MuJoCo's arrays, the same every period
            self._loop_chosen = True
            self._loop = _aot.chosen("mujoco_period_loop", self._loop, args)
            self._choose_check()
        try:
            code, k = self._loop(*args)
        finally:
            self.actuation.after_steps()
        if code != _OK:
            self._set_reason(code, t0 + k * dt)
            return int(k)
        code = self._check(d.qpos, d.qvel, d.warning.number, self._seen)
        if code != _OK:
            self._set_reason(code, t0 + n * dt)
        return n

    def _choose_check(self) -> None:
        """The state check a period's end calls from Python: ahead of time when its arguments
        (MuJoCo's arrays and the plant's warning counts) have the export's types."""
        d = self.data
        self._check = _aot.chosen("mujoco_check_state", _check_state_nb,
                                  (d.qpos, d.qvel, d.warning.number, self._seen))

    def _fill_wind(self, t: float, row: Array, each: bool) -> None:
        """Evaluate the wind callable: at the com into row (3,), or at every element."""
        assert self._wind_fn is not None
        if each:
            pts = self.data.site_xpos[self.elements.ints[:, 0]]
            for e in range(self.elements.count):
                self._wind[e] = self._wind_fn(t, pts[e])
        else:
            row[:] = self._wind_fn(t, self.data.site_xpos[self._ids[1]])

    def _set_reason(self, code: int, t: float) -> None:
        if code == _MJ_WARNING:
            warn = self.data.warning
            names = [f"{_WARNING_NAMES[i]} (info {int(warn.lastinfo[i])})"
                     for i in range(len(_WARNING_NAMES)) if warn.number[i] > self._seen[i]]
            self._reason = f"MuJoCo warning at t = {t:.6g} s: {', '.join(names)}"
        else:
            self._reason = f"non-finite state at t = {t:.6g} s"
        self._seen[:] = self.data.warning.number


_said: set[str] = set()


def _say_once(message: str) -> None:
    """Print message to stderr the first time it comes up in this process."""
    if message not in _said and not os.environ.get("FWA_MJ_NO_PERIOD_LOOP"):
        _said.add(message)
        print(message, file=sys.stderr)


def _takes_one_argument(fn: Any) -> bool:
    """True for a callable of one (time-array) argument: the vectorised disturbance form."""
    try:
        params = [p for p in inspect.signature(fn).parameters.values()
                  if p.default is inspect.Parameter.empty
                  and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    except (TypeError, ValueError):
        return False
    return len(params) == 1

