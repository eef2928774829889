"""One control period of the MuJoCo plant in one compiled call (docs/design.md §11).

The per-step path (:meth:`fwa_mj.plants.mujoco.plant.MujocoPlant._advance`) calls, for each of
the period's physics steps, MuJoCo's ``mj_kinematics``, ``mj_comPos``, ``mj_comVel``, the
actuation mode's compiled kernel (checks, actuation, aerodynamics into ``xfrc_applied``,
disturbance) and ``mj_step`` from Python: five calls and a dozen array lookups per step, some
10 us of interpreter time on a 25 us step. :func:`period_loop` does the same operations in the
same order inside one numba function: MuJoCo's C functions are called through their exported
symbols (``libmujoco.so`` ships inside the ``mujoco`` package; the bindings' ``MjModel`` and
``MjData`` expose the addresses of the C structs as ``_address``), so the results are bit for
bit those of the per-step path (``tests/test_period_loop.py`` checks it for both actuation
modes).

The symbols are resolved by name when the compiled code is linked (llvmlite's
``load_library_permanently``), never baked in as addresses, so numba's on-disk cache stays
valid in a new process. When the library cannot be found or loaded, :data:`AVAILABLE` is False,
:data:`UNAVAILABLE_REASON` says why, and the plant flies the per-step path (and says so once).

What stays on the per-step path: held runs (``hold_run``), per-step recording of the parts'
wrenches, a wind or disturbance given as a Python callable (evaluated per step), and the numpy
aerodynamics backend (the reference implementation).

A MuJoCo *warning* inside the loop (its counters in ``mjData.warning``) stops the loop at the
step it is seen, as on the per-step path; a non-finite state likewise. A MuJoCo *error*
(``mju_error``: a corrupt model or exhausted arena, not reachable from a valid scenario) is
reported by the bindings' handler, which cannot unwind through compiled code.
"""

from __future__ import annotations

import glob
import os
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from fwa_mj._jit import HAVE_NUMBA, jit
from fwa_mj.plants.mujoco.actuation.flapping import KERNEL_FLAPPING, _substep_flapping_nb
from fwa_mj.plants.mujoco.actuation.wrench import KERNEL_WRENCH, _substep_wrench_nb
from fwa_mj.plants.mujoco.plant import _OK

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["AVAILABLE", "UNAVAILABLE_REASON", "KERNEL_WRENCH", "KERNEL_FLAPPING", "period_loop",
           "library_path"]


def library_path() -> str | None:
    """The libmujoco shared library the ``mujoco`` bindings load (the one inside the package)."""
    folder = os.path.dirname(mujoco.__file__)
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll"):
        found = sorted(glob.glob(os.path.join(folder, pattern)))
        if found:
            return found[-1]
    return None


def _load() -> tuple[bool, str, tuple[Any, ...]]:
    if not HAVE_NUMBA:
        return False, "numba is not importable (or FWA_MJ_NO_NUMBA is set)", ()
    if os.environ.get("FWA_MJ_NO_PERIOD_LOOP"):
        return False, "disabled by FWA_MJ_NO_PERIOD_LOOP", ()
    path = library_path()
    if path is None:
        return False, (f"no libmujoco shared library in {os.path.dirname(mujoco.__file__)}"), ()
    try:
        import llvmlite.binding as llvm
        from numba import types

        llvm.load_library_permanently(path)
        sig = types.void(types.uintp, types.uintp)  # (const mjModel*, mjData*)
        fns = tuple(types.ExternalFunction(name, sig)
                    for name in ("mj_kinematics", "mj_comPos", "mj_comVel", "mj_step"))
    except Exception as exc:  # noqa: BLE001 - any failure means: fly the per-step path
        return False, f"cannot load {path}: {type(exc).__name__}: {exc}", ()
    return True, "", fns


AVAILABLE, UNAVAILABLE_REASON, _FNS = _load()
if AVAILABLE:
    _mj_kinematics, _mj_comPos, _mj_comVel, _mj_step = _FNS


def _period_loop(kernel: int, m: int, d: int, t0: float, dt: float, n: int, fb: Array,
                 ib: IntArray, dist_tab: Array, wind_tab: Array, ctrl: Array, qpos: Array,
                 qvel: Array, warn: NDArray[np.int32], site_xpos: Array, site_xmat: Array,
                 xipos: Array, cvel: Array, subtree_com: Array, xfrc: Array, parts: Array,
                 snap_aero: Array, snap_wind: Array, imu_every: int, qa: int, va: int,
                 sd: Array, ga: int, aa: int, imu_t: Array, imu_g: Array, imu_a: Array,
                 imu_v: Array, imu_q: Array, ctx_i: IntArray,
                 ctx_f: Array) -> tuple[int, int]:
    """n physics steps from t0, as the per-step path takes them; (code, steps taken).

    m, d: the mjModel / mjData addresses; kernel: KERNEL_WRENCH or KERNEL_FLAPPING (numba
    cannot cache a loop that takes a compiled function as an argument); the arrays
    are the plant's (see MujocoPlant._advance); imu_every = 0: no IMU samples; ctx_i, ctx_f:
    the RK4 stage callback's context (:mod:`fwa_mj.plants.mujoco.stepping.stages`: the step
    index and start time are set before each step), or length-1 arrays when the plant is not
    coupled per stage.
    """
    coupled = ctx_i.shape[0] > 1
    for k in range(n):
        tk = t0 + k * dt
        _mj_kinematics(m, d)
        _mj_comPos(m, d)
        _mj_comVel(m, d)
        if kernel == KERNEL_WRENCH:
            code = _substep_wrench_nb(k, tk, fb, ib, dist_tab, wind_tab, ctrl, qpos, qvel,
                                      warn, site_xpos, site_xmat, xipos, cvel, subtree_com,
                                      xfrc)
        else:
            code = _substep_flapping_nb(k, tk, fb, ib, dist_tab, wind_tab, ctrl, qpos, qvel,
                                        warn, site_xpos, site_xmat, xipos, cvel, subtree_com,
                                        xfrc)
        if code != _OK:
            return code, k
        if k == 0:
            snap_aero[:, :] = parts
            snap_wind[:] = wind_tab[0]
        sample = imu_every > 0 and k % imu_every == 0
        if sample:
            j = k // imu_every
            imu_v[j, :] = qvel[va:va + 3]
            imu_q[j, :] = qpos[qa + 3:qa + 7]
        if coupled:
            ctx_i[1], ctx_i[2] = 0, k  # stages.CI_STAGE, stages.CI_K
            ctx_f[0] = tk  # stages.CF_T
        _mj_step(m, d)
        if sample:
            j = k // imu_every
            imu_t[j] = tk
            imu_g[j, :] = sd[ga:ga + 3]
            imu_a[j, :] = sd[aa:aa + 3]
    return _OK, n


period_loop = jit(_period_loop) if AVAILABLE else None
