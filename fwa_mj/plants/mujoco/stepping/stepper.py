"""Runs of physics steps of the MuJoCo plant (docs/design.md §11): the plant's buffers, its
context, and the three ways a run is taken.

- **One call**: with the engine plugin (:mod:`.plugin`) and nothing to evaluate in Python per
  step, a run is ``mujoco.mj_step(model, data, nstep=n)``; everything per step and stage happens
  inside it (:mod:`.evaluate`).
- **A call per step**: a wind or a disturbance given as a Python callable is evaluated before
  each step (its table row), then ``mj_step`` takes that one step with the plugin.
- **From Python** (no plugin: no C compiler, no numba, ``FWA_MJ_NO_PLUGIN=1``, or the numpy
  aerodynamics of the reference path): a call per step, with MuJoCo's ``mjcb_passive`` set to a
  Python function that calls the same :func:`.evaluate.evaluate` at every evaluation (so the
  same numbers, much slower), and the step's end evaluated after each ``mj_step``. MuJoCo's
  callbacks are process-wide: the previous one is restored after every run, and one such run
  steps at a time in a process.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from fwa_mj.plants.mujoco import aero
from fwa_mj.plants.mujoco.stepping import layout as L
from fwa_mj.plants.mujoco.stepping.evaluate import evaluate
from fwa_mj.plants.mujoco.stepping.kernels import check_state

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["Stepper", "StepHook", "writable_record"]

#: hook(k, t_k): fill step k's table row (or the element wind) before the step is taken
StepHook = Callable[[int, float], None]

_LOCK = threading.Lock()


def warning_pairs(data: mujoco.MjData) -> NDArray[np.int32]:
    """MuJoCo's warning statistics as a (mjNWARNING, 2) int32 view (lastinfo, number), the
    form the kernels read (the plugin's shim passes mjData's array itself)."""
    last = data.warning.lastinfo
    return np.lib.stride_tricks.as_strided(last, shape=(last.shape[0], 2),
                                           strides=(last.strides[0], last.itemsize))


class Stepper:
    """The runs of one plant's data. buffers: the plant's arrays by :data:`.layout.BUFFERS`
    name (those a run supplies, ``tab`` and the records, are its own); kernel_address: the
    compiled kernel (None: the runs are taken from Python, :meth:`run`)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, buffers: dict[str, Any],
                 ci: IntArray, *, kernel_address: int | None, instance: int,
                 numpy_aero: bool):
        self.model, self.data = model, data
        self.ci = ci
        self._buf = dict(buffers)
        self._buf["broke"] = np.zeros(model.nq + model.nv)
        self._buf["tab"] = np.zeros((1, L.TAB_WIDTH))
        self._buf["rec_parts"] = np.zeros((0, 3, 6))
        self._buf["rec_elem"] = np.zeros((0, ci[L.CI_NE], 6))
        self._dummy = {"rec_parts": self._buf["rec_parts"], "rec_elem": self._buf["rec_elem"]}
        self.compiled = kernel_address is not None
        self._instance = instance
        self._numpy_aero = numpy_aero
        ci[L.CI_AERO] = int(numpy_aero)
        ci[L.CI_KERNEL] = 0 if kernel_address is None else kernel_address
        self._warn = warning_pairs(data)
        for name in L.BUFFERS:
            self._point(name, self._buf[name])
        self.bind()

    # ------------------------------------------------------------------ buffers and context

    def _point(self, name: str, a: Any) -> None:
        """Make buffer `name` the array a (C-ordered, of the kernels' dtype)."""
        dtype = np.int64 if name in L.INT_BUFFERS else np.float64
        if not (isinstance(a, np.ndarray) and a.dtype == dtype and a.flags.c_contiguous):
            raise ValueError(f"stepping: buffer {name!r} is not a C-ordered {dtype.__name__} "
                             f"array")
        self._buf[name] = a
        self.ci[L.CI_P0 + L.BUFFERS.index(name)] = a.ctypes.data

    def bind(self) -> None:
        """Point the plugin instance of this data at the context (again after a reset)."""
        if self.compiled:
            self.data.plugin_data[self._instance] = self.ci.ctypes.data

    @property
    def tab(self) -> Array:
        return self._buf["tab"]

    def table(self, n: int) -> Array:
        """The run's table with room for n rows (the first n are the run's)."""
        if self._buf["tab"].shape[0] < n:
            self._point("tab", np.zeros((n, L.TAB_WIDTH)))
            self.ci[L.CI_NTAB] = n
        return self._buf["tab"]

    # -------------------------------------------------------------------------------- runs

    def run(self, t0: float, n: int, *, stride: int = 1, hook: StepHook | None = None,
            pin: tuple[Array, Array] | None = None, imu_every: int = 0,
            rec_parts: Array | None = None, rec_elem: Array | None = None) -> tuple[int, int]:
        """n physics steps from t0 (the table's first n rows, or its row 0 for every step with
        stride 0); returns (code, steps taken): layout.OK, or why the run broke at the start
        of step `steps` (layout.MJ_WARNING, NONFINITE).

        hook: evaluated before each step (:data:`StepHook`); pin: (qpos (7,), omega_B (3,)):
        the free joint is held there, at rest or turning at omega_B, before every step (a held
        run); imu_every: physics steps per IMU sample (0: none); rec_parts (n, 3, 6),
        rec_elem (n, ne, 6): a held run's records of every step."""
        ci, fb = self.ci, self._buf["fb"]
        d = self.data
        self._arm(t0, n, stride, pin, imu_every, rec_parts, rec_elem)
        code = check_state(d.qpos, d.qvel, self._warn, self._buf["ib"][L.IB_SEEN:L.IB_BROKE])
        if code != L.OK:  # the run's start (MuJoCo's own check would count it a warning)
            return self._finish(code, 0)
        fb[L.FB_T0] = t0
        d.time = t0
        ci[L.CI_ARMED] = 1
        try:
            if self.compiled and hook is None:
                mujoco.mj_step(self.model, d, nstep=n)
            else:
                self._per_step(t0, n, hook)
        finally:
            ci[L.CI_ARMED] = 0
        if ci[L.CI_CODE]:
            self._put_back(t0)
        elif ci[L.CI_IMU_PENDING]:  # the last sample's sensors are still in sensordata
            self._flush_imu()
        return self._finish(int(ci[L.CI_CODE]), int(ci[L.CI_BAD_K]) if ci[L.CI_CODE] else n)

    def _put_back(self, t0: float) -> None:
        """The state and MuJoCo's warning counts as they were when the run broke (MuJoCo
        finished the call's steps without the plant's inputs): what a run stopped there
        leaves."""
        d, broke, nq = self.data, self._buf["broke"], self.model.nq
        d.qpos[:] = broke[:nq]
        d.qvel[:] = broke[nq:]
        t, dt = t0, float(self.model.opt.timestep)
        for _ in range(int(self.ci[L.CI_BAD_K])):
            t += dt  # MuJoCo's own clock (mj_advance)
        d.time = t
        d.warning.number[:] = self._buf["ib"][L.IB_BROKE:]

    def _arm(self, t0: float, n: int, stride: int, pin: tuple[Array, Array] | None,
             imu_every: int, rec_parts: Array | None, rec_elem: Array | None) -> None:
        ci, fb, d = self.ci, self._buf["fb"], self.data
        ci[L.CI_K] = ci[L.CI_STAGE] = ci[L.CI_CODE] = ci[L.CI_BAD_K] = 0
        ci[L.CI_IMU_PENDING] = 0
        ci[L.CI_N] = n
        ci[L.CI_TAB_STRIDE] = stride
        ci[L.CI_IMU_EVERY] = imu_every
        ci[L.CI_PIN] = int(pin is not None)
        if pin is not None:
            fb[L.FB_PIN:L.FB_PIN + 7], fb[L.FB_PIN_OMEGA:L.FB_PIN_OMEGA + 3] = pin
            qa, va = ci[L.CI_QADR], ci[L.CI_VADR]
            d.qpos[qa:qa + 7] = pin[0]
            d.qvel[va:va + 3] = 0.0
            d.qvel[va + 3:va + 6] = pin[1]  # MuJoCo: a free joint's rate is local
        for name, rec, slot in (("rec_parts", rec_parts, L.CI_REC_PARTS),
                                ("rec_elem", rec_elem, L.CI_REC_ELEM)):
            if rec is None:
                ci[slot] = 0
                if self._buf[name] is not self._dummy[name]:
                    self._point(name, self._dummy[name])
            else:
                self._point(name, rec)
                ci[slot] = min(n, rec.shape[0])

    def _finish(self, code: int, steps: int) -> tuple[int, int]:
        self.ci[L.CI_REC_PARTS] = self.ci[L.CI_REC_ELEM] = 0
        return code, steps

    def _per_step(self, t0: float, n: int, hook: StepHook | None) -> None:
        """A call of ``mj_step`` per step: hook first; from Python when there is no plugin."""
        m, d, ci = self.model, self.data, self.ci
        dt = float(m.opt.timestep)
        with self._python_callback():
            for k in range(n):
                if hook is not None:
                    hook(k, t0 + k * dt)
                ci[L.CI_K], ci[L.CI_STAGE] = k, 0
                mujoco.mj_step(m, d)
                if not self.compiled:
                    self._evaluate(L.ADVANCE)
                if ci[L.CI_ARMED] == 0:
                    break

    @contextmanager
    def _python_callback(self) -> Iterator[None]:
        """MuJoCo's passive callback set to :meth:`_passive` while a run steps from Python."""
        if self.compiled:
            yield
            return
        with _LOCK:
            previous = mujoco.get_mjcb_passive()
            mujoco.set_mjcb_passive(self._passive)
            try:
                yield
            finally:
                mujoco.set_mjcb_passive(previous)

    def _passive(self, m: Any, d: Any) -> None:
        if d is not self.data:
            return
        ci = self.ci
        stage = int(ci[L.CI_STAGE])
        if self._numpy_aero and ci[L.CI_ARMED] and (stage == 0 or (ci[L.CI_STAGES]
                                                                   and stage < 4)):
            self._numpy_wrench(stage == 0)
        self._evaluate(L.EVALUATE)

    def _numpy_wrench(self, fill_wind: bool) -> None:
        """The aerodynamics by the numpy specification (:func:`fwa_mj.plants.mujoco.aero
        .wrench_numpy`), for the evaluation about to run (which then adds the rest)."""
        b, d = self._buf, self.data
        ib, wind = b["ib"], b["wind"]
        if fill_wind and ib[L.IB_WIND_EACH] == 0:
            k = int(self.ci[L.CI_K]) * int(self.ci[L.CI_TAB_STRIDE])
            wind[:] = b["tab"][k, L.TAB_WIND:L.TAB_WIND + 3]
        aero.wrench_numpy(d.site_xpos, d.site_xmat, d.xipos, d.cvel, d.subtree_com, wind,
                          b["elem_i"], b["elem_f"], float(b["fb"][L.FB_RHO]),
                          d.site_xpos[int(ib[L.IB_COM])], d.xfrc_applied, b["parts"],
                          b["elem_out"])

    def _evaluate(self, code: int) -> None:
        b, d = self._buf, self.data
        evaluate(code, self.ci, b["fb"], b["ib"], b["tab"], b["imu"], b["rec_parts"],
                 b["rec_elem"], b["elem_i"], b["elem_f"], b["wind"], b["elem_out"], b["parts"],
                 b["ff"], b["fd"], b["di"], b["broke"], d.qpos, d.qvel, d.ctrl, d.site_xpos,
                 d.site_xmat,
                 d.xipos, d.cvel, d.subtree_com, d.xfrc_applied, self._warn, d.sensordata)

    def _flush_imu(self) -> None:
        """The last IMU sample's gyro and accelerometer, from the sensors of its step's first
        evaluation, which no later evaluation recomputed (:mod:`.evaluate`)."""
        ci = self.ci
        _, g0, a0, _, _, _ = L.imu_views_offsets(int(ci[L.CI_NIMU]))
        j = int(ci[L.CI_IMU_PENDING]) - 1
        sd, imu = self.data.sensordata, self._buf["imu"]
        ga, aa = int(ci[L.CI_GYRO]), int(ci[L.CI_ACCEL])
        imu[g0 + 3 * j:g0 + 3 * j + 3] = sd[ga:ga + 3]
        imu[a0 + 3 * j:a0 + 3 * j + 3] = sd[aa:aa + 3]
        ci[L.CI_IMU_PENDING] = 0


def writable_record(a: Any, n: int, ne: int) -> bool:
    """a is an array the kernel can write an element record of n steps into directly."""
    return (isinstance(a, np.ndarray) and a.ndim == 3 and a.shape[0] >= n
            and a.shape[1:] == (ne, 6) and a.dtype == np.float64 and a.flags.c_contiguous
            and a.flags.writeable)
