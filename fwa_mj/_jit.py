"""Optional numba compilation: the same Python source runs compiled when numba is installed.

Kernels decorated with :func:`jit` are written in the subset of Python that numba compiles
(floats, numpy arrays, loops), so without numba they run unchanged, only slower.
Set FWA_MJ_NO_NUMBA=1 to force the plain-Python path (the tests compare the two).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_njit: Any = None
try:  # pragma: no cover - depends on the environment
    if os.environ.get("FWA_MJ_NO_NUMBA"):
        raise ImportError("disabled by FWA_MJ_NO_NUMBA")
    from numba import njit as _njit
except ImportError:  # pragma: no cover
    _njit = None
HAVE_NUMBA = _njit is not None


def jit(func: F) -> F:
    """Compile `func` with numba (nopython, cached) when available, else return it as is."""
    if _njit is None:
        return func
    compiled: F = _njit(cache=True)(func)
    return compiled
