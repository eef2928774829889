"""Time histories of a run: the buffers the runner fills and what is derived after the flight.

:class:`TelemetryLog` keeps the controller's telemetry channels, the declared ones allocated up
front and any other numeric one the first time it appears. :func:`true_disturbance` is the total
disturbance an extended state observer should see, from the plant's truth.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.registry import Telemetry

Array = NDArray[np.float64]

__all__ = ["TelemetryLog", "true_disturbance", "quat_to_rotmats", "MAX_CHANNELS",
           "MAX_CHANNEL_SIZE", "beat_mean"]


#: at most this many telemetry channels, each at most this many numbers per period, are
#: recorded (a controller's output must not exhaust memory: n periods x channels x size)
MAX_CHANNELS = 64
MAX_CHANNEL_SIZE = 64


class TelemetryLog:
    """One array of n rows per telemetry channel."""

    def __init__(self, declared: Sequence[Telemetry], n: int, *,
                 known: Mapping[str, tuple[str, Telemetry]] | None = None):
        """declared: the flying controller's channels (allocated now). known: channels other
        components declare, by name (:func:`fwa_mj.registry.declared_telemetry`): the rig
        reads them by name, so one sent by this controller takes that shape and type."""
        self.n = n
        self.arrays: dict[str, NDArray[Any]] = {c.name: c.allocate(n) for c in declared}
        self._known = {name: owner for name, owner in (known or {}).items()
                       if name not in self.arrays}
        #: name: (array, dtype kind, row shape) of the channels a value went into as it was
        #: (the common case, once per period and channel: no call and no look-ups)
        self._plain: dict[str, tuple[NDArray[Any], str, tuple[int, ...]]] = {}

    def put(self, k: int, values: Mapping[str, Any]) -> None:
        """Row k of every channel in `values`. Raises TypeError/ValueError, naming the channel,
        for a value that is not numeric, does not fit its channel's shape and type, or would
        open a channel beyond the limits (the runner ends the run as invalid); nothing of a
        refused value is written."""
        arrays, plain = self.arrays, self._plain
        for name, v in values.items():
            hit = plain.get(name)
            if hit is not None:
                known, kind, row = hit
                tv = type(v)
                if not row:
                    if (tv is float and kind == "f") or (tv is bool and kind == "b") or (
                            tv is int and kind in "if" and -2**62 < v < 2**62):
                        known[k] = v  # _plain_scalar_fits, inlined
                        continue
                elif tv is np.ndarray and kind == "f" and v.dtype.kind == "f" \
                        and v.shape == row:
                    known[k] = v
                    continue
            arr = arrays.get(name)
            if arr is not None and arr.ndim == 1 and _plain_scalar_fits(v, arr.dtype.kind):
                arr[k] = v  # the common case, once per period: a Python number into its channel
                plain[name] = (arr, arr.dtype.kind, ())
                continue
            if (arr is not None and type(v) is np.ndarray and v.dtype.kind == "f"
                    and arr.dtype.kind == "f" and v.shape == arr.shape[1:]):
                arr[k] = v  # a float array of its channel's shape: every check below passes
                plain[name] = (arr, "f", arr.shape[1:])
                continue
            if not isinstance(name, str):
                raise TypeError(f"telemetry: expected channel names that are strings, got "
                                f"{name!r}")
            try:
                value = np.asarray(v)
            except (TypeError, ValueError) as exc:  # ragged lists, objects numpy refuses
                raise TypeError(f"telemetry {name!r}: expected numbers, got "
                                f"{type(v).__name__} ({exc})") from None
            if value.dtype.kind not in "biuf":
                raise TypeError(f"telemetry {name!r}: expected numbers, got "
                                f"{type(v).__name__} of {value.dtype}")
            arr = arrays.get(name)
            where = "as in earlier periods"
            owner = self._known.get(name)
            if owner is not None:
                where = (f"as the controller {owner[0]!r} declares it (the rig reads this "
                         f"channel by its name)")
            if arr is None and owner is not None:
                arr = owner[1].allocate(self.n)
                arrays[name] = arr
            if arr is None:
                if len(arrays) >= MAX_CHANNELS or value.size > MAX_CHANNEL_SIZE:
                    raise ValueError(f"telemetry {name!r}: at most {MAX_CHANNELS} channels of "
                                     f"at most {MAX_CHANNEL_SIZE} numbers each are recorded, "
                                     f"got channel {len(arrays) + 1} of shape {value.shape}")
                arr = np.full((self.n, *value.shape), np.nan)
                arrays[name] = arr
            if value.shape != arr.shape[1:]:
                raise ValueError(f"telemetry {name!r}: expected shape {arr.shape[1:]} {where}, "
                                 f"got {value.shape}")
            if arr.dtype.kind in "biu" and value.dtype.kind == "f":
                if not np.all(np.isfinite(value)) or np.any(value != np.round(value)):
                    raise ValueError(f"telemetry {name!r}: expected whole numbers "
                                     f"({arr.dtype}), got {value.tolist()}")
            arr[k] = value

    def trimmed(self, n: int) -> dict[str, NDArray[Any]]:
        return {name: a[:n] for name, a in self.arrays.items()}


def _plain_scalar_fits(v: Any, kind: str) -> bool:
    """A Python float, int or bool that its scalar channel of dtype kind `kind` takes as it is
    (the checks of :meth:`TelemetryLog.put` would all pass)."""
    tv = type(v)
    return ((tv is float and kind == "f") or (tv is int and kind in "if" and -2**62 < v < 2**62)
            or (tv is bool and kind == "b"))


def quat_to_rotmats(q_WB: Array) -> Array:
    """(n, 3, 3) :func:`fwa_mj.rotations.quat_to_rotmat` of each row of q_WB (n, 4) wxyz: the
    same elementwise arithmetic on whole columns, so the same bits, without a call per row."""
    w, x, y, z = (np.asarray(q_WB, dtype=np.float64).reshape(-1, 4)[:, i] for i in range(4))
    R = np.empty((w.shape[0], 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - w * z)
    R[:, 0, 2] = 2 * (x * z + w * y)
    R[:, 1, 0] = 2 * (x * y + w * z)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - w * x)
    R[:, 2, 0] = 2 * (x * z - w * y)
    R[:, 2, 1] = 2 * (y * z + w * x)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def true_disturbance(q_WB: Array, v_W: Array, v_next: Array, F_applied: Array, *, mass_kg: float,
                     gravity_mps2: float, b0: float, ts: float) -> Array:
    """(n, 3) total disturbance per channel over each period, m/s^2 (docs/design.md §4):
    f = a_W - b0 U_applied, with a_W the period-mean acceleration (v_{k+1} - v_k) / ts and
    U_applied the virtual control the delivered force gives through the attitude held at the
    period's start, U = R_WB F_B / m - g e_z."""
    R = quat_to_rotmats(q_WB)
    U_app = np.einsum("nij,nj->ni", R, F_applied) / mass_kg - np.array([0.0, 0.0, gravity_mps2])
    a_mean = (v_next - v_W) / ts
    out: Array = a_mean - b0 * U_app
    return out


def beat_mean(x: Array, n: int) -> Array:
    """(m, k) or (m,) the mean of each column over the last n rows (fewer at the start): with
    n the periods of one wingbeat, the beat-averaged signal a slow loop sees (it lags by
    (n - 1) / 2 periods). NaN rows stay NaN and are not averaged in."""
    if x.ndim == 1:
        return beat_mean(x[:, None], n)[:, 0]
    ok = np.isfinite(x)
    c = np.cumsum(np.where(ok, x, 0.0), axis=0)
    k = np.cumsum(ok, axis=0)
    c = np.vstack([np.zeros((1, x.shape[1])), c])
    k = np.vstack([np.zeros((1, x.shape[1])), k])
    lo = np.maximum(np.arange(1, x.shape[0] + 1) - n, 0)
    hi = np.arange(1, x.shape[0] + 1)
    cnt = k[hi] - k[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (c[hi] - c[lo]) / cnt
    return np.where(ok, out, np.nan)
