"""The flapping actuation mode (``plant.mujoco.actuation: flapping``, docs/design.md §12): the
six motors are removed; the flap drive and the tail servos on MuJoCo, commanded each control
period through the control allocator (the package doc of :mod:`fwa_mj.plants.mujoco.actuation`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from fwa_mj._jit import jit
from fwa_mj.plants.flapping import settings as flapping_settings
from fwa_mj.plants.flapping.settings import SETTING_UNITS, SETTINGS
from fwa_mj.plants.mujoco.actuation.history import _rows_padded, actuator_history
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
    _D_DRC,
    _D_DT,
    _D_F,
    _D_FC,
    _D_HAVE_PREV,
    _D_KP,
    _D_KV,
    _D_LEN,
    _D_PHASE,
    _D_SCHEME,
    _D_STEP0,
    _D_TLIM,
    _D_TORQUE_LIMITED,
    _D_WORK,
    _DI_DADR,
    _DI_ELEV,
    _DI_LEN,
    _DI_QADR,
    _DI_RUD,
    _STAGE_C,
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
from fwa_mj.plants.mujoco.config import physics_step
from fwa_mj.plants.mujoco.model.check import MOTORS, SERVO_JOINTS, TAIL_SURFACES

# the shared pieces of the plant's kernel (this module is imported by the plant at build time,
# after plant.py is loaded; numba reads these as globals when it compiles the mode's kernels;
# its on-disk cache keys on the source of every kernel module, fwa_mj/_jit.py)
from fwa_mj.plants.mujoco.plant import (
    _FB_HEAD,
    _FB_PER_ELEMENT,
    _IB_HEAD,
    _IB_NE,
    _IB_SEEN,
    _OK,
    _air_and_disturbance_nb,
    _air_and_disturbance_numpy,
    _check_state_nb,
    _servo_views,
    _servo_views_nb,
    _span,
)

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.plants.flapping.allocator import Allocator
    from fwa_mj.plants.mujoco.plant import MujocoPlant

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["FlappingActuation", "KERNEL_FLAPPING"]

_MOTORS = MOTORS  # the six body-wrench motors, which this mode removes (model/check.py)
#: this mode's kernel number in the compiled period loop (fwa_mj/plants/mujoco/stepping/loop.py)
KERNEL_FLAPPING = 1

# Tail servos (flapping mode). The surfaces are thin plates hinged at their quarter chord
# (where the blade-element force acts, so the aerodynamic hinge moment is small): elevator
# 4 g, rudder 2 g. kp 2 N m/rad on J ~ 3.4e-5 kg m^2 (elevator about its hinge) is about
# 38 Hz; kv for zeta ~ 0.8 (stiff enough that the held-body vibration at 9 Hz moves it
# less than a degree). Well inside RK4's stability at 0.5 ms.
_ELEVATOR_MASS_KG, _RUDDER_MASS_KG = 0.004, 0.002
_TAIL_SERVO_KP, _TAIL_SERVO_KV = 2.0, 0.013


def _drive_targets(phase: float, f: float, amp_l: float, amp_r: float, sp: Array,
                   servo_act: IntArray, servo_sel: IntArray, servo_ff: Array,
                   ctrl: Array) -> None:
    """The wing servos' targets at drive phase `phase`, frequency f and the sides' amplitudes
    into ctrl: flap A sin(phase) + bias, feathering as the wrench mode's schedule, each with
    its velocity and acceleration feedforward (see :func:`_drive`)."""
    w = 2.0 * math.pi * f
    s = math.sin(phase)
    c = math.cos(phase)
    k = sp[5]
    th = math.tanh(k * c)
    sech2 = 1.0 - th * th
    ud = -k * w * s
    udd = -k * w * w * c
    half, inv, mid, bias = sp[4], sp[6], sp[3], sp[1]
    pitch = mid + half * th * inv
    pitch_d = half * inv * sech2 * ud
    pitch_dd = half * inv * (sech2 * udd - 2.0 * sech2 * th * ud * ud)
    for i in range(servo_act.shape[0]):
        if servo_sel[i] == 0:
            A = amp_l if i % 2 == 0 else amp_r
            q0, q1, q2 = A * s + bias, A * w * c, -A * w * w * s
        else:
            q0, q1, q2 = pitch, pitch_d, pitch_dd
        ctrl[servo_act[i]] = q0 + servo_ff[i, 0] * q1 + servo_ff[i, 1] * q2


_drive_targets_nb = jit(_drive_targets)


def _drive(fd: Array, di: IntArray, sp: Array, servo_act: IntArray, servo_sel: IntArray,
           servo_ff: Array, ctrl: Array, qpos: Array, qvel: Array) -> None:
    """Flap drive and tail servos for one physics step (docs/design.md §12).

    Books the last step's servo work (:func:`_book_work`), writes the wing servo targets at the
    current phase with each side's amplitude (velocity and acceleration feedforward as in the
    wrench mode's schedule, :func:`_drive_targets`) and the tail servo targets, counts each
    flap hinge whose servo torque kp (u - q) - kv q' at this step's start is at the drive's
    torque limit (what MuJoCo clamps to ``forcerange``; the whole step's torque with Euler and
    implicitfast, RK4's first stage), then advances the drive: frequency and amplitudes first
    order (exact step), tail targets rate-limited, phase by the trapezoid of f. With the
    inputs coupled per RK4 stage (SCHEME_STAGES) the step's starting drive state is kept for
    :func:`_stage_drive` and the first stage's servo work booked instead.
    sp: the schedule parameters of :func:`fwa_mj.plants.mujoco.plant.flap_schedule` (bias,
    feathering, kappa); its amplitude and frequency are not used here.
    """
    phase, f = fd[_D_PHASE], fd[_D_F]
    _book_work_nb(fd, di, qpos, qvel)
    dt = fd[_D_DT]
    _drive_targets_nb(phase, f, fd[_D_AL], fd[_D_AR], sp, servo_act, servo_sel, servo_ff, ctrl)
    stages = fd[_D_SCHEME] == SCHEME_STAGES
    for i in range(servo_act.shape[0]):
        u = ctrl[servo_act[i]]
        if i < 2:  # the flap hinges: MuJoCo clamps this step's servo torque to the limit
            tau = fd[_D_KP + i] * (u - qpos[di[_DI_QADR + i]]) - fd[_D_KV + i] * qvel[
                di[_DI_DADR + i]]
            if abs(tau) >= fd[_D_TLIM]:
                fd[_D_TORQUE_LIMITED + i] += 1.0
        if not stages:  # the held target, for _book_work after the step
            _hold_target_nb(fd, di, i, u, qpos, qvel)
    if stages:
        for j in range(6):  # phase, f, A_L, A_R, elevator, rudder
            fd[_D_STEP0 + j] = fd[_D_PHASE + j]
        _stage_power_nb(fd, di, servo_act, ctrl, qpos, qvel, RK4_WEIGHTS[0])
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


def _stage_drive(fd: Array, di: IntArray, sp: Array, servo_act: IntArray,
                 servo_sel: IntArray, servo_ff: Array, ctrl: Array, c: float) -> None:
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
    _drive_targets_nb(phase, f, amp_l, amp_r, sp, servo_act, servo_sel, servo_ff, ctrl)
    dmax = fd[_D_DMAX]
    for j in range(2):
        d0 = fd[_D_STEP0 + 4 + j]
        ctrl[di[_DI_ELEV + j]] = d0 + c * min(max(fd[_D_DEC + j] - d0, -dmax), dmax)


_stage_drive_nb = jit(_stage_drive)


_drive_nb = jit(_drive)


def _substep_flapping(k: int, t: float, fb: Array, ib: IntArray, dist_tab: Array,
                      wind_tab: Array, ctrl: Array, qpos: Array, qvel: Array,
                      warn: NDArray[np.int32], site_xpos: Array, site_xmat: Array,
                      xipos: Array, cvel: Array, subtree_com: Array, xfrc: Array) -> int:
    """The plant's per-step kernel (:func:`fwa_mj.plants.mujoco.plant._substep_numba`) with
    the flap drive and tail servos in place of the schedule and the motors (compiled); the
    wind, aerodynamics and disturbance are that kernel's own (`_air_and_disturbance`)."""
    code = _check_state_nb(qpos, qvel, warn, _span(ib, _IB_SEEN, _IB_HEAD - _IB_SEEN))
    if code != _OK:
        return code
    sp, servo_act, servo_sel, servo_ff = _servo_views_nb(fb, ib)
    fd, di = _drive_views_nb(fb, ib)
    _drive_nb(fd, di, sp, servo_act, servo_sel, servo_ff, ctrl, qpos, qvel)
    _air_and_disturbance_nb(k, fb, ib, dist_tab, wind_tab, site_xpos, site_xmat, xipos, cvel,
                            subtree_com, xfrc, True)
    return _OK


def _substep_flapping_numpy(k: int, t: float, fb: Array, ib: IntArray, dist_tab: Array,
                            wind_tab: Array, ctrl: Array, qpos: Array, qvel: Array,
                            warn: NDArray[np.int32], site_xpos: Array, site_xmat: Array,
                            xipos: Array, cvel: Array, subtree_com: Array, xfrc: Array) -> int:
    """:func:`_substep_flapping` with the vectorised numpy aerodynamics (called from Python)."""
    code = _check_state_nb(qpos, qvel, warn, ib[_IB_SEEN:_IB_HEAD])
    if code != _OK:
        return code
    sp, servo_act, servo_sel, servo_ff = _servo_views(fb, ib)
    ne = int(ib[_IB_NE])
    _drive_nb(fb[_FB_HEAD + _FB_PER_ELEMENT * ne:], ib[_IB_HEAD + 6 * ne:], sp, servo_act,
              servo_sel, servo_ff, ctrl, qpos, qvel)
    _air_and_disturbance_numpy(k, fb, ib, dist_tab, wind_tab, site_xpos, site_xmat, xipos,
                               cvel, subtree_com, xfrc, True)
    return _OK


_substep_flapping_nb = jit(_substep_flapping)


def _stage_flapping(i: int, t: float, k: int, fb: Array, ib: IntArray, dist_tab: Array,
                    wind_tab: Array, ctrl: Array, qpos: Array, qvel: Array, site_xpos: Array,
                    site_xmat: Array, xipos: Array, cvel: Array, subtree_com: Array,
                    xfrc: Array) -> None:
    """RK4 stage i (1, 2, 3) of physics step k in the flapping mode (:func:`_stage_wrench`'s
    twin): the drive's servo and tail targets at the stage's fraction of the step
    (:func:`_stage_drive`), the aerodynamics and the disturbance, the stage's servo work. As
    in :func:`_stage_wrench`, the wind buffer is the step kernel's, and stage 2 keeps the
    targets stage 1 wrote at the same fraction of the step (c = 1/2)."""
    sp, servo_act, servo_sel, servo_ff = _servo_views_nb(fb, ib)
    fd, di = _drive_views_nb(fb, ib)
    if i != 2:
        _stage_drive_nb(fd, di, sp, servo_act, servo_sel, servo_ff, ctrl, _STAGE_C[i - 1])
    _air_and_disturbance_nb(k, fb, ib, dist_tab, wind_tab, site_xpos, site_xmat, xipos, cvel,
                            subtree_com, xfrc, False)
    _stage_power_nb(fd, di, servo_act, ctrl, qpos, qvel, RK4_WEIGHTS[i])


def _stage_flapping_numpy(i: int, t: float, k: int, fb: Array, ib: IntArray,
                          dist_tab: Array, wind_tab: Array, ctrl: Array, qpos: Array,
                          qvel: Array, site_xpos: Array, site_xmat: Array, xipos: Array,
                          cvel: Array, subtree_com: Array, xfrc: Array) -> None:
    """:func:`_stage_flapping` with the vectorised numpy aerodynamics (called from Python)."""
    sp, servo_act, servo_sel, servo_ff = _servo_views(fb, ib)
    ne = int(ib[_IB_NE])
    fd = fb[_FB_HEAD + _FB_PER_ELEMENT * ne:]
    di = ib[_IB_HEAD + 6 * ne:]
    if i != 2:  # stage 2 is at stage 1's fraction of the step (see _stage_flapping)
        _stage_drive_nb(fd, di, sp, servo_act, servo_sel, servo_ff, ctrl, _STAGE_C[i - 1])
    _air_and_disturbance_numpy(k, fb, ib, dist_tab, wind_tab, site_xpos, site_xmat, xipos,
                               cvel, subtree_com, xfrc, False)
    _stage_power_nb(fd, di, servo_act, ctrl, qpos, qvel, RK4_WEIGHTS[i])


_stage_flapping_nb = jit(_stage_flapping)


class FlappingActuation:
    """Flap drive and tail servos, commanded through the control allocator (docs/design.md §12).

    allocator: the :class:`fwa_mj.plants.flapping.allocator.Allocator` that maps each period's
    body wrench demand to settings; None (the virtual wind tunnel): the demand is ignored and
    the settings are set with :meth:`set_settings`.
    """

    n_float = _D_LEN
    n_int = _DI_LEN
    loop_kernel: int | None = KERNEL_FLAPPING

    def __init__(self, sc: Scenario, allocator: Allocator | None = None):
        cfg = sc.plant.mujoco
        self._drive_cfg, self._tail_cfg = cfg.flapping_drive, cfg.tail
        self._f0 = float(sc.aircraft.flap_frequency_hz)
        self._A0 = math.radians(cfg.flapping.amplitude_deg)
        self._dt = physics_step(cfg)
        self._body_rates = bool(cfg.allocation.body_rates)
        self.allocator = allocator
        self.lower, self.upper = self.bounds()
        self._applied = np.zeros(6)
        self._rows: dict[str, list[Array]] = {}
        self._last: dict[str, Array] = {}
        self._act: dict[str, Array] = {}

    def bounds(self) -> tuple[Array, Array]:
        """(5,) lower and upper bounds of the settings (Hz, rad), in :data:`SETTINGS` order."""
        d = self._drive_cfg
        return flapping_settings.bounds(d.frequency_range_hz, d.amplitude_range_deg,
                                        self._tail_cfg.range_deg)

    def nominal(self) -> Array:
        """(5,) settings at t = 0: the aircraft's frequency and the schedule's amplitude."""
        return np.clip(np.array([self._f0, self._A0, self._A0, 0.0, 0.0]), self.lower,
                       self.upper)

    # ---- model edits

    def configure(self, spec: mujoco.MjSpec, sc: Scenario) -> None:
        """No motors; torque-limited flap servos; the tail surfaces on hinges and servos."""
        for name in _MOTORS:
            spec.delete(spec.actuator(name))
        lim = float(self._drive_cfg.torque_limit_Nm)
        for side in ("left", "right"):
            act = spec.actuator(f"flap_{side}_servo")
            act.forcerange = np.array([-lim, lim])
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        tail = spec.body("tail")
        # the surfaces' mass comes out of the tail's (its inertia scaled with it)
        tail_mass = float(tail.mass)
        tail.mass = tail_mass - _ELEVATOR_MASS_KG - _RUDDER_MASS_KG
        tail.inertia = np.asarray(tail.inertia) * (float(tail.mass) / tail_mass)
        r = math.radians(self._tail_cfg.range_deg)
        # all-moving surfaces hinged at their quarter chord, where the force acts (aero.py)
        for body_name, geom_name, site_name, axis, mass in (
                ("elevator", "tail_horizontal", "tail_h_cp", (0.0, -1.0, 0.0),
                 _ELEVATOR_MASS_KG),
                ("rudder", "tail_vertical", "tail_v_cp", (0.0, 0.0, -1.0), _RUDDER_MASS_KG)):
            g, s = spec.geom(geom_name), spec.site(site_name)
            size = np.asarray(g.size, dtype=float).copy()
            g_pos = np.asarray(g.pos, dtype=float).copy()
            rgba = np.asarray(g.rgba, dtype=float).copy()
            s_pos = np.asarray(s.pos, dtype=float).copy()
            s_quat = np.asarray(s.quat, dtype=float).copy()
            alt = (s.alt.type, np.array(s.alt.axisangle), np.array(s.alt.euler),
                   np.array(s.alt.xyaxes), np.array(s.alt.zaxis))
            spec.delete(g)
            spec.delete(s)
            hinge = np.array([float(s_pos[0]), 0.0, 0.0])
            body = tail.add_body(name=body_name, pos=hinge)
            body.add_joint(name=f"{body_name}_hinge", type=mujoco.mjtJoint.mjJNT_HINGE,
                           axis=list(axis))
            gpos = g_pos - hinge
            dims = 2.0 * size
            inertia = mass / 12.0 * np.array([dims[1]**2 + dims[2]**2, dims[0]**2 + dims[2]**2,
                                              dims[0]**2 + dims[1]**2])
            body.add_geom(name=geom_name, type=mujoco.mjtGeom.mjGEOM_BOX, size=size, pos=gpos,
                          rgba=rgba, contype=0, conaffinity=0, group=1,
                          density=0.0)
            body.mass, body.ipos, body.inertia = mass, gpos, inertia
            body.explicitinertial = True
            site = body.add_site(name=site_name, pos=s_pos - hinge, quat=s_quat, group=3,
                                 size=[0.005] * 3)
            # the MJCF may give the site's frame as an axis-angle etc. (resolved at compile)
            (site.alt.type, site.alt.axisangle, site.alt.euler, site.alt.xyaxes,
             site.alt.zaxis) = alt
            spec.add_actuator(name=f"{body_name}_servo", target=f"{body_name}_hinge",
                              trntype=mujoco.mjtTrn.mjTRN_JOINT,
                              gainprm=[_TAIL_SERVO_KP] + [0.0] * 9,
                              biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                              biasprm=[0.0, -_TAIL_SERVO_KP, -_TAIL_SERVO_KV] + [0.0] * 7,
                              ctrlrange=[-r, r], ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE)

    def motor_ids(self, model: mujoco.MjModel) -> IntArray:
        return np.zeros(6, dtype=np.int64)  # no motors: the flapping kernel never writes them

    def bind(self, plant: MujocoPlant, fd: Array, di: IntArray) -> None:
        if plant.hold:
            raise ValueError("plant.mujoco.actuation: flapping needs flapping wings "
                             "(plant.mujoco.flapping.hold: false)")
        m = plant.model
        self._plant, self._fd, self._di = plant, fd, di
        self._book: Callable[..., None] | None = None  # _book_work_kernel's choice
        di[_DI_ELEV] = m.actuator("elevator_servo").id
        di[_DI_RUD] = m.actuator("rudder_servo").id
        if list(plant._joint_qadr) != ["flap_left", "flap_right", "pitch_left", "pitch_right"]:
            raise ValueError("the wing servos must be flap_left, flap_right, pitch_left, "
                             "pitch_right, in this order (the drive kernel indexes them)")
        for i, name in enumerate(SERVO_JOINTS):
            _bind_servo(m, fd, di, i, name)
        self._tail_qadr = [int(m.jnt_qposadr[m.joint(f"{s}_hinge").id]) for s in TAIL_SURFACES]
        self._tail_dadr = [int(m.jnt_dofadr[m.joint(f"{s}_hinge").id]) for s in TAIL_SURFACES]
        self._tail_body = np.array([m.body(s).id for s in TAIL_SURFACES], dtype=np.int64)
        self._tail_qadr_ix = np.array(self._tail_qadr, dtype=np.int64)
        d = self._drive_cfg
        fd[_D_AF] = math.exp(-self._dt / d.frequency_tau_s)
        fd[_D_AA] = math.exp(-self._dt / d.amplitude_tau_s)
        fd[_D_DMAX] = math.radians(self._tail_cfg.rate_degps) * self._dt
        fd[_D_DT] = self._dt
        fd[_D_TLIM] = float(d.torque_limit_Nm)
        fd[_D_SCHEME] = SCHEME_STAGES if plant.stage_coupled else servo_scheme(m)

    def substep(self, backend: str) -> Callable[..., int]:
        return _substep_flapping_nb if backend == "numba" else _substep_flapping_numpy

    def stage_kernel(self, backend: str) -> Callable[..., None] | None:
        """The kernel of RK4's later stages (:func:`_stage_flapping`), for
        ``plant.mujoco.coupling: stage``."""
        return _stage_flapping_nb if backend == "numba" else _stage_flapping_numpy

    # ---- state

    def settings(self) -> Array:
        """(5,) the actuators' state now (f Hz, A_L, A_R, elevator, rudder rad)."""
        return self._fd[_D_F:_D_DR + 1].copy()

    def commanded(self) -> Array:
        """(5,) the settings last commanded."""
        return self._fd[_D_FC:_D_DRC + 1].copy()

    def phase(self) -> float:
        """The wing phase now, rad in [0, 2 pi)."""
        return float(self._fd[_D_PHASE])

    def work(self) -> Array:
        """(4,) work of the flap_left, flap_right, pitch_left, pitch_right servos since the
        last period began (or the last :meth:`clear_work`), J."""
        return self._fd[_D_WORK:_D_WORK + 4].copy()

    def clear_work(self) -> None:
        self._fd[_D_WORK:_D_WORK + 4] = 0.0

    def set_settings(self, u: Array, *, immediate: bool = False) -> None:
        """Command the (5,) settings u (clipped to their ranges). immediate: the actuators are
        there at once (the wind tunnel; the tail hinges are moved too)."""
        u = np.clip(np.asarray(u, dtype=float), self.lower, self.upper)
        fd = self._fd
        fd[_D_FC:_D_DRC + 1] = u
        if immediate:
            fd[_D_F:_D_DR + 1] = u
            d = self._plant.data
            for j in range(2):
                d.qpos[self._tail_qadr[j]] = u[3 + j]
                d.qvel[self._tail_dadr[j]] = 0.0

    def after_steps(self) -> None:
        """Book the work of the last step taken."""
        p = self._plant
        if self._book is None:
            self._book = _book_work_kernel(self._fd, self._di, p.data.qpos, p.data.qvel)
        self._book(self._fd, self._di, p.data.qpos, p.data.qvel)

    def reset(self) -> None:
        self._fd[_D_HAVE_PREV] = 0.0
        self._fd[_D_PHASE] = 0.0
        self._fd[_D_TORQUE_LIMITED:_D_TORQUE_LIMITED + 2] = 0.0
        self.set_settings(self.nominal(), immediate=True)
        self.clear_work()
        self._applied[:] = 0.0
        self._rows = {}
        self._last = {}
        self._act = {}

    # ---- per period

    def torque_limited_steps(self) -> Array:
        """(2,) physics steps since the last period began (or :meth:`reset`) in which the
        left and the right flap hinge's servo torque was at the drive's torque limit."""
        return self._fd[_D_TORQUE_LIMITED:_D_TORQUE_LIMITED + 2].copy()

    def command(self, t: float, F_B: Array, M_B: Array) -> None:
        self.clear_work()
        self._fd[_D_TORQUE_LIMITED:_D_TORQUE_LIMITED + 2] = 0.0
        if self.allocator is None:
            return
        p = self._plant
        s = p.true_state()
        v_air_B = p.air_velocity_B(t, s)
        demand = np.concatenate([F_B, M_B])
        if self._body_rates:
            out = self.allocator.allocate(demand, v_air_B, self.commanded(), s.omega_B)
        else:  # the three-argument call an allocator without rate terms answers too
            out = self.allocator.allocate(demand, v_air_B, self.commanded())
        target = self.settings()  # the tail servos' rate-limited targets before the period
        self.set_settings(out.settings)
        self._act = {"rate_limited": self._rate_limited(target, self.commanded()),
                     "surface_poses": self._surface_poses()}
        self._last = {"demand": demand, "achievable": out.achievable, "residual": out.residual,
                      "settings_cmd": self.commanded(), "airspeed": np.array([out.airspeed_mps]),
                      "solve_s": np.array([out.solve_s])}

    def _rate_limited(self, target: Array, cmd: Array) -> Array:
        """(5,) the fraction of the coming period each setting moves at its rate limit: the
        tail targets step dmax per physics step until within dmax of the command
        (:func:`_drive`), so floor(|command - target| / dmax) of the period's steps are at
        the limit; NaN for the drive's frequency and amplitudes (first order, no rate
        limit)."""
        n = self._plant.substeps
        dmax = float(self._fd[_D_DMAX])
        out = np.full(5, np.nan)
        for j in (3, 4):  # Python floats: the same IEEE arithmetic as numpy's, cheaper
            gap = abs(float(cmd[j]) - float(target[j]))
            out[j] = (min(n, math.floor(gap / dmax * (1 + 1e-12))) / n if dmax > 0
                      else (1.0 if gap > 0 else 0.0))
        return out

    def _surface_poses(self) -> Array:
        """(2, 7) world poses [x y z qw qx qy qz] of the elevator and rudder bodies now (the
        kinematics are current at the start of a period: the plant's snapshot)."""
        d = self._plant.data
        out = np.empty((2, 7))
        out[:, 0:3] = d.xpos[self._tail_body]
        out[:, 3:7] = d.xquat[self._tail_body]
        return out

    def finish(self, steps: int) -> None:
        u = self.settings()
        self._last["settings"] = u
        self._last["power_W"] = self.work() / max(steps, 1) / self._dt
        if self._act:
            d = self._plant.data
            achieved = u.copy()
            achieved[3:5] = d.qpos[self._tail_qadr_ix]  # the hinges, not targets
            self._act["achieved"] = achieved
            self._act["torque_limited"] = self.torque_limited_steps() / max(steps, 1)
        if self.allocator is not None:
            p = self._plant
            s = p.true_state()
            wmap = self.allocator.map
            V = wmap.airspeed(p.air_velocity_B(float(p.data.time), s))
            self._applied[:] = wmap.wrench(V, u)
            if self._body_rates:
                self._applied += wmap.rate_wrench(V, s.omega_B)

    def applied(self) -> tuple[Array, Array]:
        """The map's beat-averaged wrench at the actuators' state at the end of the period,
        with the body-rate wrench there (``allocation.body_rates``): what the controller's
        actuators give on average (the wingbeat ripple and the map's error are left to the
        disturbance, as the wings' whole wrench is in wrench mode)."""
        return self._applied[0:3].copy(), self._applied[3:6].copy()

    def log_step(self, k: int) -> None:
        rows = self._rows
        for key, v in self._last.items():
            rows.setdefault(key, []).append(np.array(v, dtype=float))  # a copy
        d = self._plant.data
        rows.setdefault("tail_angles", []).append(d.qpos[self._tail_qadr_ix])  # a copy
        if self._act:
            act = self._act
            for key in ("rate_limited", "torque_limited", "achieved", "surface_poses"):
                self._rows.setdefault(f"act_{key}", []).append(act[key])
            pw = self._last["power_W"]
            self._rows.setdefault("act_wing_power_W", []).append(
                np.array([pw[0] + pw[2], pw[1] + pw[3]]))

    def history(self, n: int) -> dict[str, Any]:
        """allocation: {demand, achievable, residual (n, 6) body F N, M N m; settings_cmd,
        settings (n, 5) f Hz, A_L, A_R, elevator, rudder rad; power_W (n, 4) mean power of the
        flap_left, flap_right, pitch_left, pitch_right servos over the period; airspeed (n, 1)
        m/s; solve_s (n, 1)}; tail_angles (n, 2) elevator, rudder hinge angles at the end of
        period k, rad; surface_poses {elevator, rudder: (n, 7) world [x y z qw qx qy qz] at
        t_k} (drawn by the recording); actuators (:func:`actuator_history`): the five
        settings, achieved = the drive's state and the tail hinge angles at the end of the
        period, torque_limited the share of the period's steps each flap hinge spent at the
        drive's torque limit, wing_power_W the booked work of the period over its length."""
        out: dict[str, Any] = {}
        act_rows = {key[4:]: rows for key, rows in self._rows.items() if key.startswith("act_")}
        padded = {key: _rows_padded(rows, n) for key, rows in self._rows.items()
                  if not key.startswith("act_")}
        tail = padded.pop("tail_angles", None)
        if padded:
            out["allocation"] = padded
        for key, alloc_key in (("command", "settings_cmd"), ("residual", "residual")):
            if alloc_key in self._rows:  # none without an allocator (the wind tunnel)
                act_rows[key] = self._rows[alloc_key]
        if tail is not None:
            out["tail_angles"] = tail
        poses = act_rows.pop("surface_poses", None)
        if poses:
            padded_poses = _rows_padded(poses, n)
            out["surface_poses"] = {name: padded_poses[:, i]
                                    for i, name in enumerate(TAIL_SURFACES)}
        out["actuators"] = actuator_history(SETTINGS, SETTING_UNITS,
                                            self.lower, self.upper, act_rows, n)
        return out
