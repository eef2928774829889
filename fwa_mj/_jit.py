"""Optional numba compilation: the same Python source runs compiled when numba is installed.

Kernels decorated with :func:`jit` are written in the subset of Python that numba compiles
(floats, numpy arrays, loops), so without numba they run unchanged, only slower.
Set FWA_MJ_NO_NUMBA=1 to force the plain-Python path (the tests compare the two).

The on-disk cache (docs/performance.md, "Start-up"). Numba's own cache sits in
``__pycache__`` beside each file and is keyed by that file's modification time, so a fresh
clone (new mtimes) compiles every kernel again (some 10-20 s), and a kernel that inlines a
kernel of another file (the MuJoCo plant's period loop inlines the aerodynamics) goes stale
silently when only that other file is edited. :class:`ContentCacheLocator` replaces both rules
for the kernels of this package: the cache lives in a user cache folder
(``$FWA_MJ_CACHE_DIR``, else ``$XDG_CACHE_HOME/fwa-mj/numba``, else ``~/.cache/fwa-mj/numba``),
in a subfolder named by the SHA-256 of the source of every module that defines kernels
(:func:`kernel_sources_digest`). Any clone with the same source shares the compiled code; any
edit of any kernel module compiles afresh (never a stale kernel); numba still keys each entry
on the CPU and its own version. ``NUMBA_CACHE_DIR`` set by the user takes precedence (numba's
own rule), and an unwritable folder falls back to numba's default.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

F = TypeVar("F", bound=Callable[..., Any])

_PACKAGE = Path(__file__).resolve().parent
#: the modules whose kernels may call (and so compile in) each other's, and _aot.py, whose
#: signatures the ahead-of-time module is built with
KERNEL_MODULES = ("_jit.py", "_aot.py", "plants/flapping/wrench_map.py",
                  "plants/flapping/allocator.py", "plants/reduced/plant.py",
                  "plants/mujoco/aero.py", "plants/mujoco/plant.py",
                  "plants/mujoco/actuation/servos.py", "plants/mujoco/actuation/wrench.py",
                  "plants/mujoco/actuation/flapping.py",
                  "plants/mujoco/stepping/loop.py", "plants/mujoco/stepping/stages.py",
                  "plants/mujoco/stepping/_stage_callback.py",
                  "plants/mujoco/stepping/_stage_body.py",
                  "estimators/_kernels.py",
                  "control/ladrc_mpc/_kernels.py")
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
    """The user cache folder of the compiled kernels (before the digest subfolder)."""
    env = os.environ.get(CACHE_DIR_ENV)
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "fwa-mj" / "numba"


_njit: Any = None
try:  # pragma: no cover - depends on the environment
    if os.environ.get("FWA_MJ_NO_NUMBA"):
        raise ImportError("disabled by FWA_MJ_NO_NUMBA")
    from numba import njit as _njit
except ImportError:  # pragma: no cover
    _njit = None
HAVE_NUMBA = _njit is not None


def cache_is_warm(plant_kind: str) -> bool:
    """False when this version's kernels for the plant `plant_kind` are not yet compiled on
    this machine (the cache holds a folder per :func:`kernel_sources_digest` and kernel
    module): the first flight then compiles them, some 10-20 s (docs/performance.md,
    "Start-up"). True for a plant without kernels, without numba, or with numba's own cache
    (``NUMBA_CACHE_DIR``), where the rig cannot tell."""
    prefix = f"plants/{plant_kind}/"
    if not HAVE_NUMBA or os.environ.get("NUMBA_CACHE_DIR") \
            or not any(rel.startswith(prefix) for rel in KERNEL_MODULES):
        return True
    return (cache_root() / kernel_sources_digest()[:20] / prefix).is_dir()


def _install_locator() -> bool:
    """Put :class:`ContentCacheLocator` first in numba's list (False: numba's default rules)."""
    if not HAVE_NUMBA or os.environ.get("NUMBA_CACHE_DIR"):
        return False
    try:
        from numba.core import caching
    except ImportError:  # pragma: no cover - numba's internals moved
        return False
    base = getattr(caching, "_CacheLocator", None)
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    if base is None or impl is None or not hasattr(impl, "_locator_classes"):
        return False  # pragma: no cover

    class ContentCacheLocator(base):  # type: ignore[misc, valid-type]
        """This package's kernels, cached by source content in the user cache folder."""

        def __init__(self, py_func: Any, py_file: str):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            rel = Path(py_file).resolve().relative_to(_PACKAGE).with_suffix("")
            self._cache_path = str(cache_root() / kernel_sources_digest()[:20] / rel)

        def get_cache_path(self) -> str:
            return self._cache_path

        def get_source_stamp(self) -> str:
            return kernel_sources_digest()

        def get_disambiguator(self) -> str:
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            try:
                Path(py_file).resolve().relative_to(_PACKAGE)
            except (ValueError, OSError):
                return None  # not one of ours: numba's own locators
            self = cls(py_func, py_file)
            try:
                self.ensure_cache_path()
            except OSError:
                return None  # unwritable: numba's own locators (__pycache__)
            return self

    globals()["ContentCacheLocator"] = ContentCacheLocator
    impl._locator_classes.insert(0, ContentCacheLocator)
    return True


CONTENT_CACHE = _install_locator()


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
