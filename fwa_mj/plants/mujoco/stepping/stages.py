"""The MuJoCo plant's inputs evaluated at every RK4 stage (docs/design.md §9, "Stage coupling").

MuJoCo's RK4 (``mj_RungeKutta``) evaluates the forward dynamics four times per step, at the
stage states X1 = X0, X2, X3 (half a step on) and X4 (a whole step on). Whatever the plant
writes into ``xfrc_applied`` and ``ctrl`` before ``mj_step`` is held over all four: the
aerodynamics and the wing servos' targets then enter the step as a zero-order hold, and the
plant's error is first order in the step however accurate the integrator (measured: the
hover's position error halves with the step, 0.15 mm at 0.25 ms; docs/timestep_study.md).

MuJoCo calls its control callback ``mjcb_control`` in every stage, after the position and
velocity stages and before the actuation (src/engine/engine_forward.c, ``mj_forwardSkip``; the
documented place to set ``ctrl`` and ``xfrc_applied`` from the current state). While a
stage-coupled plant steps, :class:`StageCoupling` installs a callback there that, in stages 2-4,
writes the servo targets at the stage's time (the wrench mode's schedule, or the flap drive's
and the tail's), the aerodynamics at the stage's state into ``xfrc_applied`` and the
disturbance, and books the stage's servo work (the actuation mode's stage kernel,
:func:`fwa_mj.plants.mujoco.actuation.wrench._stage_wrench`, ``flapping._stage_flapping``).
Stage 1 is the step kernel's own, at the same state. What stays held over the step: the motors'
command (the controller's zero-order hold, which is the real thing), the wind and disturbance
rows (given per physics step).

The callback is compiled (no Python per stage): the C function of the MuJoCo plant's
ahead-of-time module when it loads (fwa_mj/_aot.py,
:mod:`fwa_mj.plants.mujoco.stepping._stage_body`), else a numba ``cfunc``. MuJoCo's callbacks
are process-wide and take only (model, data), so the plant that steps puts the addresses of its
buffers in a process-wide context (:data:`CTX_I`, :data:`CTX_F`), whose addresses the cfunc
finds by symbol name (``llvmlite.binding.add_symbol``, like the MuJoCo functions of the period
loop: nothing is baked into numba's on-disk cache) and the ahead-of-time callback through two
pointers its module keeps (set once a process); the callback acts only for the data whose
address the context holds, so any other MuJoCo use in the process is untouched, and the previous
callback is restored after every call of :meth:`StageCoupling.steps`. One coupled plant steps at
a time per process (a lock; MuJoCo releases the GIL in ``mj_step``). Without numba, or with the
numpy aerodynamics (the reference path), the callback is a Python function set with
``mujoco.set_mjcb_control``: the same kernels, so the same numbers.
"""

from __future__ import annotations

import ctypes
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from fwa_mj._jit import HAVE_NUMBA
from fwa_mj.plants.mujoco.actuation.servos import _STAGE_C
from fwa_mj.plants.mujoco.stepping.loop import library_path

if TYPE_CHECKING:
    from fwa_mj.plants.mujoco.plant import MujocoPlant

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

# context, ints: the data stepping (0: none), the stage count of this step, the step index in
# the period, then (address, rows) of each buffer the stage kernel takes
CI_DATA, CI_STAGE, CI_K = 0, 1, 2
_CI_FB, _CI_IB, _CI_DIST, _CI_WIND, _CI_CTRL, _CI_QPOS, _CI_QVEL = 3, 5, 7, 9, 11, 13, 15
_CI_SITE_XPOS, _CI_SITE_XMAT, _CI_XIPOS, _CI_CVEL, _CI_SUBCOM, _CI_XFRC = 17, 19, 21, 23, 25, 27
_CI_KERNEL = 29  # the actuation mode's stage kernel: KERNEL_WRENCH or KERNEL_FLAPPING
_CI_LEN = 30
# context, floats: the step's start time, the step
CF_T, CF_DT = 0, 1
_CF_LEN = 2
#: the process-wide context the compiled callback reads (numpy arrays whose addresses are
#: registered as symbols; the compiled period loop takes them as arguments and sets the step)
CTX_I = np.zeros(_CI_LEN, dtype=np.int64)
CTX_F = np.zeros(_CF_LEN)

_LOCK = threading.Lock()


def _build_callback() -> tuple[int | None, str]:
    """The compiled callback's address, or (None, why not): the ahead-of-time one when the
    MuJoCo plant's ahead-of-time module loads (fwa_mj/_aot.py; bound to the context here),
    else the numba cfunc (from the kernel cache after the first build)."""
    if not HAVE_NUMBA:
        return None, "numba is not importable (or FWA_MJ_NO_NUMBA is set)"
    from fwa_mj import _aot

    mod = _aot.module(_aot.MUJOCO_MODULE)
    if mod is not None:
        mod.mujoco_stage_bind(int(CTX_I.ctypes.data), int(CTX_F.ctypes.data))
        return int(mod.mujoco_stage_callback_address()), ""
    try:
        from fwa_mj.plants.mujoco.stepping import _stage_callback
    except Exception as exc:  # noqa: BLE001 - any failure means: the Python callback
        return None, f"{type(exc).__name__}: {exc}"
    address = _stage_callback.callback.address
    assert address is not None  # a compiled cfunc has one
    return int(address), ""


#: the compiled callback's address (None: not built yet, or the Python callback steps)
_COMPILED: int | None = None
_COMPILED_REASON = ""
_BUILT = False
_MJCB: ctypes.c_void_p | None = None


def _compiled() -> int | None:
    """The compiled callback's address, built (or loaded) at the first use."""
    global _COMPILED, _COMPILED_REASON, _BUILT, _MJCB
    if not _BUILT:
        _BUILT = True
        path = library_path()
        if path is None:
            _COMPILED_REASON = "no libmujoco shared library beside the mujoco package"
        else:
            _COMPILED, _COMPILED_REASON = _build_callback()
            if _COMPILED is not None:
                _MJCB = ctypes.c_void_p.in_dll(ctypes.CDLL(path), "mjcb_control")
    return _COMPILED


def _address(a: np.ndarray) -> int:
    """The data address of `a`, which the compiled callback reads as a C-ordered array of its
    dtype (float64, or int64 for the int buffer): anything else is refused."""
    if not (a.flags.c_contiguous and a.dtype in (np.float64, np.int64)):
        raise ValueError("stage coupling: a buffer is not a contiguous float64 / int64 array")
    return int(a.ctypes.data)


class StageCoupling:
    """A plant's RK4 stages 2-4 (see the module docstring): :meth:`steps` around its physics
    steps, :meth:`step` before each ``mj_step`` of the per-step path (the compiled period loop
    sets the step in :data:`CTX_I` / :data:`CTX_F` itself)."""

    def __init__(self, plant: MujocoPlant, kernel: Callable[..., None], kernel_id: int,
                 compiled: bool):
        self._plant = plant
        self._kernel = kernel
        self._kernel_id = kernel_id
        self.compiled = compiled and _compiled() is not None
        #: why the Python callback steps the stages ("" when compiled or not asked)
        self.reason = "" if self.compiled or not compiled else _COMPILED_REASON
        self._tables: tuple[Array, Array] | None = None
        self._k, self._t, self._stage = 0, 0.0, 0
        self._fixed: list[tuple[int, int, int]] | None = None  # (slot, address, rows)

    def _fixed_slots(self) -> list[tuple[int, int, int]]:
        """The context's slots of the buffers that live as long as the plant (its packed
        buffers and MuJoCo's arrays in its mjData), looked up once: numpy's ``ctypes.data``
        costs about a microsecond a call."""
        if self._fixed is None:
            p = self._plant
            d = p.data
            fixed = []
            for slot, a in ((_CI_FB, p._fb), (_CI_IB, p._ib), (_CI_CTRL, d.ctrl),
                            (_CI_QPOS, d.qpos), (_CI_QVEL, d.qvel),
                            (_CI_SITE_XPOS, d.site_xpos), (_CI_SITE_XMAT, d.site_xmat),
                            (_CI_XIPOS, d.xipos), (_CI_CVEL, d.cvel),
                            (_CI_SUBCOM, d.subtree_com), (_CI_XFRC, d.xfrc_applied)):
                fixed.append((slot, _address(a), int(a.shape[0])))
            self._fixed = fixed
        return self._fixed

    @contextmanager
    def steps(self, dist_tab: Array, wind_tab: Array) -> Iterator[None]:
        """Install the callback for this plant's steps over these tables, then restore."""
        p = self._plant
        with _LOCK:
            if self.compiled:
                assert _MJCB is not None
                ci = CTX_I
                ci[CI_DATA], ci[CI_STAGE], ci[CI_K] = p._d_addr, 4, 0
                ci[_CI_KERNEL] = self._kernel_id
                for slot, addr, rows in self._fixed_slots():
                    ci[slot], ci[slot + 1] = addr, rows
                for slot, a in ((_CI_DIST, dist_tab), (_CI_WIND, wind_tab)):
                    ci[slot], ci[slot + 1] = _address(a), a.shape[0]
                CTX_F[CF_DT] = p.timestep_s
                previous = _MJCB.value
                _MJCB.value = _COMPILED
                try:
                    yield
                finally:
                    _MJCB.value = previous
                    ci[CI_DATA] = 0
            else:
                self._tables = (dist_tab, wind_tab)
                self._stage = 4
                previous_fn = mujoco.get_mjcb_control()
                mujoco.set_mjcb_control(self._python_callback)
                try:
                    yield
                finally:
                    mujoco.set_mjcb_control(previous_fn)
                    self._tables = None

    def step(self, k: int, t: float) -> None:
        """Physics step k of the period, from time t, is about to be taken."""
        if self.compiled:
            CTX_I[CI_STAGE], CTX_I[CI_K] = 0, k
            CTX_F[CF_T] = t
        else:
            self._stage, self._k, self._t = 0, k, t

    def _python_callback(self, m: Any, d: Any) -> None:
        p = self._plant
        if self._tables is None or int(d._address) != p._d_addr:
            return
        self._stage += 1
        s = self._stage
        if s < 2 or s > 4:
            return
        i = s - 1
        t = self._t + _STAGE_C[i - 1] * p.timestep_s
        dd = p.data
        dist_tab, wind_tab = self._tables
        self._kernel(i, t, self._k, p._fb, p._ib, dist_tab, wind_tab, dd.ctrl, dd.qpos, dd.qvel,
                     dd.site_xpos, dd.site_xmat, dd.xipos, dd.cvel, dd.subtree_com,
                     dd.xfrc_applied)
