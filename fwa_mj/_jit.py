"""Optional numba compilation: the same Python source runs compiled when numba is installed.

Kernels decorated with :func:`jit` are written in the subset of Python that numba compiles
(floats, numpy arrays, loops), so without numba they run unchanged, only slower.
Set FWA_MJ_NO_NUMBA=1 to force the plain-Python path (the tests compare the two).

The on-disk cache (docs/performance.md, "The kernel cache"). numba keys each cached kernel by
its own file's modification time, so a kernel that calls a kernel of another file (the MuJoCo
plant's step kernel calls the aerodynamics, the actuation modes' kernels, the schedule) would
stay stale when only that other file is edited. This module therefore points numba's cache
(``NUMBA_CACHE_DIR``, numba's public setting, read when numba is imported) at a folder named by
the SHA-256 of the source of every module that defines kernels (:data:`KERNEL_MODULES`,
:func:`kernel_sources_digest`): any edit of any kernel module compiles afresh, never a stale
kernel. It must do so before numba is imported, so the package imports numba here and
nowhere earlier. The folder is :func:`cache_dir` ``("numba-<digest>")`` under
``$FWA_MJ_CACHE_DIR``, else ``$XDG_CACHE_HOME/fwa-mj``, else ``~/.cache/fwa-mj``. When the
user sets ``NUMBA_CACHE_DIR``, or numba was imported before this module, numba's own rule
applies (:data:`DIGEST_CACHE` is False), which is right for an installed package whose files
do not change.
"""

from __future__ import annotations

import hashlib
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

F = TypeVar("F", bound=Callable[..., Any])

_PACKAGE = Path(__file__).resolve().parent
#: the modules whose kernels may call (and so compile in) each other's
KERNEL_MODULES = ("_jit.py", "plants/flapping/interp.py", "plants/flapping/evaluate.py",
                  "plants/flapping/wrench_map.py",
                  "plants/flapping/qp.py", "plants/flapping/solve.py",
                  "plants/flapping/allocator.py", "plants/reduced/plant.py",
                  "plants/mujoco/aero.py",
                  "plants/mujoco/actuation/servos.py", "plants/mujoco/actuation/wrench.py",
                  "plants/mujoco/actuation/drive.py",
                  "plants/mujoco/stepping/layout.py", "plants/mujoco/stepping/kernels.py",
                  "plants/mujoco/stepping/evaluate.py", "plants/mujoco/stepping/compiled.py",
                  "estimators/_kernels.py",
                  "control/ladrc_mpc/_kernels.py")
#: the user's cache folder for the rig's compiled code (numba's kernels, the MuJoCo plugin)
CACHE_DIR_ENV = "FWA_MJ_CACHE_DIR"

_digest: str | None = None


def kernel_sources_digest() -> str:
    """SHA-256 (hex) over the names and contents of :data:`KERNEL_MODULES`."""
    global _digest
    if _digest is None:
        h = hashlib.sha256()
        for rel in KERNEL_MODULES:
            h.update(rel.encode() + b"\0")
            try:
                h.update((_PACKAGE / rel).read_bytes())
            except OSError:
                h.update(b"<missing>")
            h.update(b"\0")
        _digest = h.hexdigest()
    return _digest


def cache_root() -> Path:
    """The user cache folder of the rig's compiled code (:data:`CACHE_DIR_ENV`)."""
    env = os.environ.get(CACHE_DIR_ENV)
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "fwa-mj"


def cache_dir(name: str) -> Path:
    """The folder `name` under :func:`cache_root` for compiled code the rig will run (numba's
    kernels, the MuJoCo plugin's library): the one place such a folder is chosen, made
    private to the user (mode 0700) when it is created. numba unpickles its cache's index
    files and links their machine code, and the plugin's library is loaded into the process,
    so a folder (or a file in it) that someone else owns or may write is refused with
    :class:`fwa_mj.cache_trust.UntrustedCache`, which says how to fix it (README, "Security")."""
    from fwa_mj.cache_trust import trusted_folder

    return trusted_folder(cache_root() / name, what="kernel cache folder",
                          setting=f"${CACHE_DIR_ENV}", entries=True)


#: the ``NUMBA_CACHE_DIR`` this module set, which child processes inherit with it: a child
#: (a sweep worker, a process of another source version) that finds the two equal chooses its
#: own digest's folder instead of taking the parent's for the user's setting
RIG_SET_ENV = "FWA_MJ_NUMBA_CACHE_DIR_SET"


def _point_numba_at_digest_folder() -> bool:
    """Set ``NUMBA_CACHE_DIR`` to this source's folder before numba is imported; False when
    the user set it, numba is already imported, or the folder cannot be made."""
    own = os.environ.get("NUMBA_CACHE_DIR")
    if own and own != os.environ.get(RIG_SET_ENV):
        # the user's folder is numba's to use, and as much code as ours: trusted or refused
        from fwa_mj.cache_trust import trusted_folder

        trusted_folder(own, what="numba cache folder", setting="$NUMBA_CACHE_DIR",
                       create=False, entries=False)
        return False
    if "numba" in sys.modules:
        return False
    try:
        folder = cache_dir(f"numba-{kernel_sources_digest()[:20]}")
    except OSError:
        return False  # an unwritable cache: numba's own (beside the sources)
    os.environ["NUMBA_CACHE_DIR"] = os.environ[RIG_SET_ENV] = str(folder)
    return True


_njit: Any = None
DIGEST_CACHE = False
if not os.environ.get("FWA_MJ_NO_NUMBA"):
    DIGEST_CACHE = _point_numba_at_digest_folder()
    try:  # pragma: no cover - depends on the environment
        from numba import njit as _njit
    except ImportError:  # pragma: no cover
        _njit = None
        DIGEST_CACHE = False
HAVE_NUMBA = _njit is not None


def vec3(a: Any) -> Any:
    """`a` as a contiguous (3,) float64 array, the argument type the kernels are compiled
    for (``a`` itself when it is one: no copy on the hot path; anything else converted, so a
    list or a strided view neither fails nor compiles a new specialisation)."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.shape == (3,) \
            and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64).reshape(3)


def jit(func: F) -> F:
    """Compile `func` with numba (nopython, cached) when available, else return it as is."""
    if _njit is None:
        return func
    compiled: F = _njit(cache=True)(func)
    return compiled


@jit
def clip3(a: Any, lim: Any, out: Any) -> None:
    """out = np.clip(a, -lim, lim) for (3,) arrays, in numpy's arithmetic (a NaN stays NaN;
    out may be a)."""
    for i in range(3):
        v = a[i]
        if v < -lim[i]:
            v = -lim[i]
        if v > lim[i]:
            v = lim[i]
        out[i] = v
