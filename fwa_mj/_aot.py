"""Ahead-of-time compiled kernels: the reduced plant's and the LADRC-MPC's per-period calls
without numba's first dispatch (docs/performance.md, "Ahead of time").

A kernel numba loads from its cache costs, the first time in a process, numba's target
context (about 0.13 s: importing numba's lowering modules and registering them, Python that
holds the GIL) and then about 7 ms per kernel to link its object code: some 0.2 s of a 0.5 s
reduced-plant flight. The same kernels compiled ahead of time by ``numba.pycc`` into one
extension module import in well under a millisecond and never start numba's compiler; their
code is the same numba source, compiled by the same LLVM for this CPU, and flies bit for bit
the trajectories of the cached kernels (tests/test_aot.py).

The module is built once per kernel source (:func:`fwa_mj._jit.kernel_sources_digest`) in the
kernel cache folder, ``<cache>/<digest>/aot/``, at the first call of such a kernel in a process
(inside ``simulate()``, where a cold numba cache compiles too); it needs a C compiler. Without
one, or with ``FWA_MJ_NO_AOT=1``, numba's cached kernels run as before (without numba, the
Python code); a failed build is recorded there (``build-failed.txt``) and not retried for
that source.

An exported function converts its arguments by the declared types without checking them (a
float32 or strided array is misread, not refused), so a caller uses one only for arguments it
has checked with :func:`accepts` (its own buffers, once) or made itself (``vec3``).
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
import sysconfig
import tempfile
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fwa_mj import _jit

__all__ = ["EXPORTS", "MODULE", "NO_AOT_ENV", "accepts", "aot_dir", "build", "kernel",
           "module"]

MODULE = "fwa_mj_kernels_aot"
#: the MuJoCo plant's module: its period loop calls MuJoCo's C functions, which the module
#: leaves undefined and the dynamic linker resolves in the ``libmujoco`` the ``mujoco`` package
#: loaded (made global first, :func:`_preload_mujoco`); a module of its own, so that the
#: reduced plant's never needs MuJoCo
MUJOCO_MODULE = "fwa_mj_mujoco_aot"
NO_AOT_ENV = "FWA_MJ_NO_AOT"

# argument types: C-contiguous float64 vectors and matrices, an F-ordered matrix, scalars
_C1, _C2, _F2 = "f8[::1]", "f8[:,::1]", "f8[::1,:]"
#: export name: (module, kernel, numba signature): exactly the types numba's dispatcher
#: specialises these kernels for in a flight
EXPORTS: dict[str, tuple[str, str, str]] = {
    "step_period": ("fwa_mj.plants.reduced.plant", "step_period",
                    f"b1({_C1},{_C1},{_C1},{_C1},{_C1},{_C1},{_C1},{_C2},{_C2},i8,{_C1},b1,"
                    f"i8)"),
    "ladrc_period": ("fwa_mj.control.ladrc_mpc._kernels", "ladrc_period",
                     f"void({_C2},{_C2},{_C2},{_C2},{_F2},{_C1},{_C1},{_C1},{_C2},{_C1},{_C1},"
                     f"{_C1},{_C1},{_C1},{_C1},i8,{_C2},{_C1})"),
    "mpc_prepare": ("fwa_mj.control.ladrc_mpc._kernels", "mpc_prepare",
                    f"i8({_C1},{_C2},{_C1},b1,{_C1},f8,b1,{_C1},{_C2},{_C1},i8,i8,b1,{_C1})"),
    "mpc_accept": ("fwa_mj.control.ladrc_mpc._kernels", "mpc_accept",
                   f"b1({_C1},{_C1},{_C1},{_C1},{_C1},{_C1},{_C1},{_C1},{_C1})"),
    "active_set": ("fwa_mj.control.ladrc_mpc._kernels", "active_set",
                   "void(i4[::1],i4[::1],f8[::1])"),
    # the onboard estimators' blocks (fwa_mj/estimators/_kernels.py), on either plant
    "mahony_block": ("fwa_mj.estimators._kernels", "mahony_block",
                     f"void({_C1},{_C1},{_C1},{_C2},{_C2},f8,f8,f8,f8,f8,b1,f8,f8,f8,{_C1},b1,"
                     f"f8[:,:,::1],{_C1},{_C2})"),
    "kf_predict_block": ("fwa_mj.estimators._kernels", "kf_predict_block",
                         f"void({_C1},{_C2},{_C2},{_C2},f8[:,:,::1],f8,f8,f8,{_C2},f8[:,:,::1],"
                         f"{_C2},f8[:,:,::1],i8,{_C2},{_C2})"),
    "kf_fuse": ("fwa_mj.estimators._kernels", "kf_fuse",
                f"f8({_C1},{_C2},i8[::1],{_C1},{_C1},{_C1},{_C2},{_C2},{_C2})"),
    "kf_repropagate": ("fwa_mj.estimators._kernels", "kf_repropagate",
                       f"void({_C1},{_C2},{_C2},f8,f8,f8,{_C2},f8[:,:,::1],{_C2},f8[:,:,::1],"
                       f"i8,i8,{_C2},{_C2})"),
}
#: the MuJoCo plant's exports (:data:`MUJOCO_MODULE`): the period loop, the kernels it calls
#: from Python at a period's end, the flapping mode's allocation, and the RK4 stage callback
#: (fwa_mj/plants/mujoco/stepping/_stage_body.py); MuJoCo's warning counters are a strided view
_I8 = "i8[::1]"
#: the actuation modes' step kernels (the per-step path's, which held runs and trims fly)
_SUBSTEP = (f"i8(i8,f8,{_C1},{_I8},{_C2},{_C2},{_C1},{_C1},{_C1},i4[:],{_C2},{_C2},{_C2},{_C2},"
            f"{_C2},{_C2})")
MUJOCO_EXPORTS: dict[str, tuple[str, str, str]] = {
    "mujoco_period_loop": (
        "fwa_mj.plants.mujoco.stepping.loop", "period_loop",
        f"UniTuple(i8,2)(i8,i8,i8,f8,f8,i8,{_C1},{_I8},{_C2},{_C2},{_C1},{_C1},{_C1},i4[:],"
        f"{_C2},{_C2},{_C2},{_C2},{_C2},{_C2},{_C2},{_C2},{_C1},i8,i8,i8,{_C1},i8,i8,{_C1},"
        f"{_C2},{_C2},{_C2},{_C2},{_I8},{_C1})"),
    "mujoco_substep_wrench": ("fwa_mj.plants.mujoco.actuation.wrench", "_substep_wrench_nb",
                              _SUBSTEP),
    "mujoco_substep_flapping": ("fwa_mj.plants.mujoco.actuation.flapping",
                                "_substep_flapping_nb", _SUBSTEP),
    "mujoco_check_state": ("fwa_mj.plants.mujoco.plant", "_check_state_nb",
                           f"i8({_C1},{_C1},i4[:],{_I8})"),
    "mujoco_book_work": ("fwa_mj.plants.mujoco.actuation.servos", "_book_work_nb",
                         f"void({_C1},{_I8},{_C1},{_C1})"),
    "mujoco_allocate_map": ("fwa_mj.plants.flapping.allocator", "_allocate_map",
                            f"i8({_C1},{_C1},{_C1},{_C1},f8[:,:,:,::1],f8[:,:,::1],f8[:,:,::1],"
                            f"{_C2},{_C1},{_C1},{_C1},{_C1},f8,{_C1},{_C1},f8,{_C1},{_C1},{_C1})"),
    "mujoco_wrench_sum": ("fwa_mj.plants.flapping.wrench_map", "_wrench_sum",
                          f"void({_C1},{_C1},{_C1},{_C1},f8[:,:,:,::1],f8[:,:,::1],f8[:,:,::1],"
                          f"{_C2},f8,{_C1},{_C1},{_C1})"),
    "mujoco_stage_bind": ("fwa_mj.plants.mujoco.stepping._stage_body", "stage_bind", "void(i8,i8)"),
    "mujoco_stage_callback_address": ("fwa_mj.plants.mujoco.stepping._stage_body",
                                      "stage_callback_address", "i8()"),
}
_MODULES: dict[str, dict[str, tuple[str, str, str]]] = {MODULE: EXPORTS,
                                                        MUJOCO_MODULE: MUJOCO_EXPORTS}

_modules: dict[str, Any] = {}


def aot_dir() -> Path:
    """Where this kernel source's modules are built (beside its numba cache)."""
    return _jit.cache_root() / _jit.kernel_sources_digest()[:20] / "aot"


def _so_path(name: str = MODULE) -> Path:
    return aot_dir() / (name + str(sysconfig.get_config_var("EXT_SUFFIX") or ".so"))


def _failed_path(name: str) -> Path:
    return aot_dir() / ("build-failed.txt" if name == MODULE else f"{name}-build-failed.txt")


def build(name: str = MODULE) -> Path:
    """Compile the exports of module `name` (:data:`EXPORTS` or :data:`MUJOCO_EXPORTS`) into
    its file (a C compiler is needed); returns its path.

    Built in a private folder and renamed into place, so processes building at once never
    see half a file."""
    import importlib

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba.pycc announces its pending deprecation
        from numba.pycc import CC
    dest = aot_dir()
    dest.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=dest))
    try:
        cc = CC(name)
        cc.output_dir = str(tmp)
        cc.target_cpu = "host"  # the CPU numba's JIT compiles its cached kernels for
        cc.verbose = False
        for export, (mod, func, sig) in _MODULES[name].items():
            fn = getattr(importlib.import_module(mod), func)
            cc.export(export, sig)(getattr(fn, "py_func", fn))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cc.compile()
        built = tmp / _so_path(name).name
        os.replace(built, _so_path(name))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return _so_path(name)


def _preload_mujoco() -> bool:
    """Make the ``libmujoco`` the ``mujoco`` package loaded global, so that the MuJoCo module's
    undefined ``mj_*`` symbols resolve to it; False if there is none to load."""
    import ctypes

    from fwa_mj.plants.mujoco.stepping.loop import library_path

    path = library_path()
    if path is None:
        return False
    ctypes.CDLL(path, mode=getattr(os, "RTLD_GLOBAL", 0) | getattr(os, "RTLD_NOW", 0))
    return True


def module(name: str = MODULE) -> Any | None:
    """The compiled module `name` (built at the first call for this source), or None: no
    numba, ``FWA_MJ_NO_AOT`` set, ``NUMBA_CACHE_DIR`` set (the cache is numba's then), the
    build failed (recorded, not retried), or (the MuJoCo module) its MuJoCo symbols do not
    resolve."""
    if name in _modules:
        return _modules[name]
    _modules[name] = None
    if not _jit.HAVE_NUMBA or os.environ.get(NO_AOT_ENV) or not _jit.CONTENT_CACHE:
        return None
    path = _so_path(name)
    failed = _failed_path(name)
    if not path.exists():
        if failed.exists():
            return None
        try:
            build(name)
        except Exception as exc:  # no compiler, no setuptools, a read-only cache: numba's JIT
            try:
                failed.parent.mkdir(parents=True, exist_ok=True)
                failed.write_text(f"{type(exc).__name__}: {exc}\n")
            except OSError:
                pass
            return None
    try:
        if name == MUJOCO_MODULE and not _preload_mujoco():
            return None
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            return None
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    except (ImportError, OSError):
        return None
    sys.modules.setdefault(name, mod)
    _modules[name] = mod
    return mod


def kernel(name: str, fallback: Callable[..., Any]) -> Callable[..., Any]:
    """The compiled export `name`, or `fallback` (its numba kernel) without its module."""
    mod = module(MUJOCO_MODULE if name in MUJOCO_EXPORTS else MODULE)
    return fallback if mod is None else getattr(mod, name)


_chosen: dict[str, Callable[..., Any]] = {}


def chosen(name: str, fallback: Callable[..., Any], args: Sequence[Any]) -> Callable[..., Any]:
    """:func:`kernel` for a kernel whose every caller passes arguments of the same types (its
    own buffers, and arrays and scalars it makes the same way at each call): chosen once a
    process from the first call's `args` (:func:`accepts`), then the same at every call."""
    fn = _chosen.get(name)
    if fn is None:
        fn = _chosen[name] = kernel(name, fallback) if accepts(name, args) else fallback
    return fn


def _array_ok(a: Any, spec: str) -> bool:
    """`a` is an array of the type spec: "f8[::1]", "f8[:,::1]" (C), "f8[::1,:]" (F)..."""
    dtype = {"f8": np.float64, "i4": np.int32, "i8": np.int64}[spec[:2]]
    dims = spec[3:-1].split(",")
    if type(a) is not np.ndarray or a.dtype != dtype or a.ndim != len(dims) \
            or not a.flags.aligned:
        return False
    if dims == [":"]:
        return True  # any stride ("i4[:]": MuJoCo's warning counters)
    return bool(a.flags.f_contiguous if dims[0] == "::1" and len(dims) > 1
                else a.flags.c_contiguous)


def accepts(name: str, args: Sequence[Any]) -> bool:
    """Whether `args` have exactly the types the export `name` declares (arrays: dtype,
    dimensions, contiguity; b1 a bool, i8 an int, f8 a float)."""
    sig = (MUJOCO_EXPORTS[name] if name in MUJOCO_EXPORTS else EXPORTS[name])[2]
    specs = _split(_arguments(sig))
    if len(specs) != len(args):
        return False
    for a, spec in zip(args, specs, strict=True):
        if "[" in spec:
            if not _array_ok(a, spec):
                return False
        elif spec == "b1":
            if type(a) is not bool:
                return False
        elif spec == "i8":
            if type(a) is not int or not -2**63 <= a < 2**63:
                return False
        elif spec == "f8":
            if type(a) is not float:
                return False
    return True


def _arguments(sig: str) -> str:
    """The argument list of a signature string: the last parenthesised group (a return type
    such as ``UniTuple(i8,2)`` has its own parentheses)."""
    depth = 0
    for i in range(len(sig) - 1, -1, -1):
        depth += (sig[i] == ")") - (sig[i] == "(")
        if depth == 0:
            return sig[i + 1:-1]
    raise ValueError(f"not a signature: {sig!r}")


def _split(args: str) -> list[str]:
    """The argument types of a signature string (commas inside [] kept)."""
    out: list[str] = []
    depth, cur = 0, ""
    for ch in args:
        depth += (ch == "[") - (ch == "]")
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    out.append(cur)
    return out
