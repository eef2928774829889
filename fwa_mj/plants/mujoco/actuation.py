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
  goes through the control allocator (:mod:`fwa_mj.allocation`) to the five commands
  (f, A_L, A_R, elevator, rudder).

Sign conventions (docs/design.md §12): elevator > 0 is leading edge up (tail force up, nose-down
moment M_y > 0 in forward flight); rudder > 0 is leading edge right (tail force to the right,
nose-left moment M_z > 0); A_L > A_R gives more lift on the left wing (roll moment M_x > 0 in
forward flight).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from fwa_mj import _aot
from fwa_mj._jit import jit
from fwa_mj.plants.mujoco.config import physics_step
from fwa_mj.plants.mujoco.model.check import MOTORS, SERVO_JOINTS, SETTINGS, TAIL_SURFACES

# the shared pieces of the plant's kernel (this module is imported by the plant at build time,
# after plant.py is loaded; numba reads these as globals when it compiles the flapping kernel;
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
    from fwa_mj.allocation import Allocator
    from fwa_mj.config import Scenario
    from fwa_mj.plants.mujoco.plant import MujocoPlant

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["Actuation", "WrenchActuation", "FlappingActuation", "make_actuation", "MODES",
           "SETTINGS", "TAIL_SURFACES", "actuator_history",
           "servo_scheme", "held_servo_torque"]

_MOTORS = MOTORS  # the six body-wrench motors (names shared with model_check)

# Tail servos (flapping mode). The surfaces are thin plates hinged at their quarter chord
# (where the blade-element force acts, so the aerodynamic hinge moment is small): elevator
# 4 g, rudder 2 g. kp 2 N m/rad on J ~ 3.4e-5 kg m^2 (elevator about its hinge) is about
# 38 Hz; kv for zeta ~ 0.8 (stiff enough that the held-body vibration at 9 Hz moves it
# less than a degree). Well inside RK4's stability at 0.5 ms.
_ELEVATOR_MASS_KG, _RUDDER_MASS_KG = 0.004, 0.002
_TAIL_SERVO_KP, _TAIL_SERVO_KV = 2.0, 0.013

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
#: kernel numbers of the compiled period loop (fwa_mj/plants/mujoco/stepping/loop.py)
KERNEL_WRENCH, KERNEL_FLAPPING = 0, 1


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


def actuator_history(names: tuple[str, ...], units: tuple[str, ...], lower: Array,
                     upper: Array, rows: dict[str, list[Array]], n: int) -> dict[str, Any]:
    """The ``actuators`` history every actuation mode reports (docs/design.md §12), n rows:

    names, units (k,): each actuator's name and the unit of its values; lower, upper (k,):
    its range; command (n, k): what was commanded over period k; achieved (n, k): the
    actuator's state at the end of period k (a motor: its period mean); rate_limited (n, k):
    the fraction of period k the actuator moved at its rate limit (NaN: it has none);
    torque_limited (n, 2): the fraction of period k's physics steps in which the left and the
    right flap hinge's servo torque was at the drive's torque limit (NaN: the mode has none);
    residual (n, 6): demanded body wrench minus what the actuators can give at their command
    (F N, M N m); wing_power_W (n, 2): mechanical power of each wing's servos (flap and
    feathering, joint torque x joint rate), left then right. NaN in rows not flown."""
    out: dict[str, Any] = {"names": names, "units": units, "lower": np.asarray(lower, float),
                           "upper": np.asarray(upper, float)}
    k = len(names)
    shapes = {"command": (k,), "achieved": (k,), "rate_limited": (k,), "torque_limited": (2,),
              "residual": (6,), "wing_power_W": (2,)}
    for key, shape in shapes.items():
        got = rows.get(key)
        out[key] = (_rows_padded(got, n) if got else np.full((n, *shape), np.nan))
    return out


# ------------------------------------------------------------------------------ wrench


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


# ------------------------------------------------------------------------------ flapping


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

    allocator: the :class:`fwa_mj.allocation.Allocator` that maps each period's body wrench
    demand to settings; None (the virtual wind tunnel): the demand is ignored and the settings
    are set with :meth:`set_settings`.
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
        d, tl = self._drive_cfg, self._tail_cfg
        a_lo, a_hi = (math.radians(v) for v in d.amplitude_range_deg)
        r = math.radians(tl.range_deg)
        lo = np.array([d.frequency_range_hz[0], a_lo, a_lo, -r, -r])
        hi = np.array([d.frequency_range_hz[1], a_hi, a_hi, r, r])
        return lo, hi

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
        out["actuators"] = actuator_history(SETTINGS, ("Hz", "rad", "rad", "rad", "rad"),
                                            self.lower, self.upper, act_rows, n)
        return out


def _rows_padded(rows: list[Array], n: int) -> Array:
    """(n, ...) the first n rows; NaN where a period was not flown (the runner stops before
    stepping the period a divergence is found in)."""
    first = np.asarray(rows[0])
    out = np.full((n, *first.shape), np.nan)
    k = min(n, len(rows))
    if k:
        out[:k] = np.array(rows[:k])
    return out


def _flapping(sc: Scenario, wind_tunnel: bool) -> FlappingActuation:
    if wind_tunnel:
        return FlappingActuation(sc, None)
    from fwa_mj.allocation import allocator_for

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
