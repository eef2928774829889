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
}

_module: Any = None
_resolved = False


def aot_dir() -> Path:
    """Where this kernel source's module is built (beside its numba cache)."""
    return _jit.cache_root() / _jit.kernel_sources_digest()[:20] / "aot"


def _so_path() -> Path:
    return aot_dir() / (MODULE + str(sysconfig.get_config_var("EXT_SUFFIX") or ".so"))


def build() -> Path:
    """Compile :data:`EXPORTS` into the module file (a C compiler is needed); returns its path.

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
        cc = CC(MODULE)
        cc.output_dir = str(tmp)
        cc.target_cpu = "host"  # the CPU numba's JIT compiles its cached kernels for
        cc.verbose = False
        for name, (mod, func, sig) in EXPORTS.items():
            cc.export(name, sig)(getattr(importlib.import_module(mod), func).py_func)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cc.compile()
        built = tmp / _so_path().name
        os.replace(built, _so_path())
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return _so_path()


def module() -> Any | None:
    """The compiled module (built at the first call for this source), or None: no numba,
    ``FWA_MJ_NO_AOT`` set, ``NUMBA_CACHE_DIR`` set (the cache is numba's then), or the build
    failed (recorded, not retried)."""
    global _module, _resolved
    if _resolved:
        return _module
    _resolved = True
    if not _jit.HAVE_NUMBA or os.environ.get(NO_AOT_ENV) or not _jit.CONTENT_CACHE:
        return None
    path = _so_path()
    failed = aot_dir() / "build-failed.txt"
    if not path.exists():
        if failed.exists():
            return None
        try:
            build()
        except Exception as exc:  # no compiler, no setuptools, a read-only cache: numba's JIT
            try:
                failed.parent.mkdir(parents=True, exist_ok=True)
                failed.write_text(f"{type(exc).__name__}: {exc}\n")
            except OSError:
                pass
            return None
    try:
        spec = importlib.util.spec_from_file_location(MODULE, path)
        if spec is None or spec.loader is None:
            return None
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    except (ImportError, OSError):
        return None
    sys.modules.setdefault(MODULE, mod)
    _module = mod
    return mod


def kernel(name: str, fallback: Callable[..., Any]) -> Callable[..., Any]:
    """The compiled export `name`, or `fallback` (its numba kernel) without the module."""
    mod = module()
    return fallback if mod is None else getattr(mod, name)


def _array_ok(a: Any, spec: str) -> bool:
    """`a` is an array of the type spec: "f8[::1]", "f8[:,::1]" (C), "f8[::1,:]" (F)..."""
    dtype = {"f8": np.float64, "i4": np.int32}[spec[:2]]
    dims = spec[3:-1].split(",")
    if type(a) is not np.ndarray or a.dtype != dtype or a.ndim != len(dims) \
            or not a.flags.aligned:
        return False
    return bool(a.flags.f_contiguous if dims[0] == "::1" and len(dims) > 1
                else a.flags.c_contiguous)


def accepts(name: str, args: Sequence[Any]) -> bool:
    """Whether `args` have exactly the types the export `name` declares (arrays: dtype,
    dimensions, contiguity; b1 a bool, i8 an int, f8 a float)."""
    sig = EXPORTS[name][2]
    specs = _split(sig[sig.index("(") + 1:-1])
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
