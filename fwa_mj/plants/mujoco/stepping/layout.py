"""Where the MuJoCo plant's per-physics-step kernels find their numbers (docs/design.md §11).

The kernels (:mod:`.kernels`, :mod:`.evaluate` and the actuation modes' own) run inside
``mj_step`` at every evaluation of the forward dynamics (:mod:`.plugin`), so they cannot be
handed Python objects: everything they read or write lives in a few numpy arrays the plant
owns, laid out here.

- ``fb`` (float64, :data:`FB_LEN`) and ``ib`` (int64, :func:`ib_length`): the plant's scalars
  and short vectors (the wing schedule, the motors' command and lag, the disturbance's
  constants, the held run's pin, the warning counts already reported);
- the aerodynamic elements' tables and outputs, 2-D arrays of their own (element ints and
  floats, :class:`fwa_mj.plants.mujoco.aero.AeroElements`; the wind at each element; each
  element's force and point; the per-part wrench);
- the wing servos' feedforward ``ff`` (ns, 2), and the actuation mode's drive buffers ``fd``
  and ``di`` (:mod:`fwa_mj.plants.mujoco.actuation.servos`);
- the run's table ``tab`` (rows, :data:`TAB_WIDTH`): per physics step the disturbance o1, o2
  (article Eq. 29) and the uniform wind;
- ``imu``: the period's IMU samples (:func:`imu_views_offsets`); ``rec_parts``, ``rec_elem``:
  a held run's per-step records; ``broke``: qpos and qvel when the run broke (what the plant
  puts back: MuJoCo finishes the call's steps without the plant's inputs);
- the context ``ci`` (int64, :data:`CI_LEN`): the run's state (armed, the step and the
  evaluation within it, why it broke), its switches, the sizes of the arrays above and their
  addresses (slots from :data:`CI_P0`, in :data:`BUFFERS` order), which the plugin's C shim
  hands to the compiled kernel as typed pointers (fwa_mj/plants/mujoco/stepping/shim.c).
"""

from __future__ import annotations

import mujoco

__all__ = ["FB_LEN", "CI_LEN", "BUFFERS", "TAB_WIDTH", "ib_length", "imu_views_offsets"]

#: MuJoCo's warning kinds (the counters the kernels watch)
N_WARNINGS = int(mujoco.mjtWarning.mjNWARNING)

# ---------------------------------------------------------------------------- fb, floats
FB_SP = 0            # (8,) wing schedule parameters (kernels.flap_schedule)
FB_CMD = 8           # (6,) clipped command F_B, M_B
FB_LAG = 14          # (2,) lag coefficients a, b (kernels.actuate)
FB_LAGSTATE = 16     # (6,) lag state
FB_APPLIED = 22      # (6,) sum over the period of the delivered wrench
FB_SCHED = 28        # (6,) the schedule now
FB_DIST = 34         # (6,) disturbance force and torque applied (world, at the com site)
FB_RHO = 40          # air density, kg/m^3
FB_MASS = 41         # aircraft mass (disturbance force m o1), kg
FB_INERTIA = 42      # (3,) aircraft inertia (disturbance torque I o2), kg m^2
FB_T0 = 45           # the run's start time, s
FB_DT = 46           # the physics step, s
FB_PIN = 47          # (7,) a held run's free-joint pose (qpos)
FB_PIN_OMEGA = 54    # (3,) a held run's body rate (the free joint's angular qvel), rad/s
FB_SNAP_PARTS = 57   # (3, 6) the per-part wrench of the run's first step
FB_LEN = 75

# ------------------------------------------------------------------------------ ib, ints
IB_NSERVO = 0        # wing servos (0: the wings are held)
IB_FUS = 1           # the fuselage's body id
IB_COM = 2           # the com site's id
IB_O1BODY = 3        # 1: o1 is given in the body frame
IB_WIND_EACH = 4     # 1: the element wind is filled per element (not from the table's row)
IB_SERVO_ACT = 5     # (4,) wing servo actuator ids
IB_SERVO_SEL = 9     # (4,) what each follows: 0 flap, 1 pitch
IB_MOTOR = 13        # (6,) body-wrench motor ids
IB_SEEN = 19         # (N_WARNINGS,) warning counts already reported
IB_BROKE = IB_SEEN + N_WARNINGS  # (N_WARNINGS,) the warning counts when the run broke


def ib_length() -> int:
    """Length of ``ib``."""
    return IB_BROKE + N_WARNINGS


# ------------------------------------------------------------------------- the run's table
TAB_DIST = 0         # (6,) o1 (m/s^2), o2 (rad/s^2)
TAB_WIND = 6         # (3,) uniform wind, world, m/s
TAB_WIDTH = 9

# ---------------------------------------------------------------------- ci, the context
CI_ARMED = 0         # 1 while the plant's own steps run: the kernel acts only then
CI_STAGE = 1         # evaluations of the forward dynamics since this step began
CI_K = 2             # the step's index in the run
CI_N = 3             # steps in the run
CI_CODE = 4          # OK, or why the run broke (MJ_WARNING, NONFINITE)
CI_BAD_K = 5         # the step at whose start it broke (CI_N: after the last)
CI_MODE = 6          # the actuation mode's kernels (actuation KERNEL_WRENCH, KERNEL_FLAPPING)
CI_STAGES = 7        # 1: the inputs are evaluated at every RK4 stage (stage coupling)
CI_TAB_STRIDE = 8    # table rows per step: 1, or 0 (one row for every step)
CI_IMU_EVERY = 9     # physics steps per IMU sample (0: no IMU)
CI_IMU_PENDING = 10  # 1 + the IMU sample whose sensor readings are still to be taken
CI_PIN = 11          # 1: the free joint is put back at FB_PIN after every step (held runs)
CI_REC_PARTS = 12    # rows of rec_parts (0: no record)
CI_REC_ELEM = 13     # rows of rec_elem (0: no record)
CI_AERO = 14         # 0: the compiled aerodynamics; 1: computed by the caller (numpy)
CI_QADR = 15         # the free joint's qpos address
CI_VADR = 16         # its dof address
CI_GYRO = 17         # the IMU gyro's sensordata address
CI_ACCEL = 18        # the IMU accelerometer's
CI_KERNEL = 19       # the compiled kernel's address (what the C shim calls)
CI_NFB, CI_NIB, CI_NTAB, CI_NE, CI_NS, CI_NFD, CI_NDI, CI_NIMU = range(20, 28)
#: the buffers' addresses from here, in BUFFERS order
CI_P0 = 28
#: the arrays whose addresses the context holds (float64 unless named in INT_BUFFERS)
BUFFERS = ("fb", "tab", "imu", "rec_parts", "rec_elem", "elem_f", "wind", "elem_out", "parts",
           "ff", "fd", "broke", "ib", "elem_i", "di")
INT_BUFFERS = ("ib", "elem_i", "di")
(P_FB, P_TAB, P_IMU, P_REC_PARTS, P_REC_ELEM, P_ELEM_F, P_WIND, P_ELEM_OUT, P_PARTS, P_FF,
 P_FD, P_BROKE, P_IB, P_ELEM_I, P_DI) = range(len(BUFFERS))
CI_LEN = CI_P0 + len(BUFFERS)

#: what the C shim passes as the kernel's first argument
EVALUATE, ADVANCE = 0, 1
#: return codes of the state check
OK, MJ_WARNING, NONFINITE = 0, 1, 2


def imu_views_offsets(n: int) -> tuple[int, int, int, int, int, int]:
    """Offsets in the ``imu`` buffer of n samples: times (n,), gyro (n, 3), accelerometer
    (n, 3), the free joint's velocity (n + 1, 3) and attitude (n + 1, 4) at the samples'
    bounds; and the buffer's length."""
    g = n
    a = g + 3 * n
    v = a + 3 * n
    q = v + 3 * (n + 1)
    return 0, g, a, v, q, q + 4 * (n + 1)
