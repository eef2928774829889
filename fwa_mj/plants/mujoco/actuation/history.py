"""The ``actuators`` history every actuation mode reports (docs/design.md §12): the one form
metrics and recordings read."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = ["actuator_history"]


def actuator_history(names: tuple[str, ...], units: tuple[str, ...], lower: Array,
                     upper: Array, rows: dict[str, list[Array]], n: int) -> dict[str, Any]:
    """The ``actuators`` history every actuation mode reports (docs/design.md §12), n rows:

    names, units (k,): each actuator's name and the unit of its values; lower, upper (k,):
    its range; command (n, k): what was commanded over period k; achieved (n, k): the
    actuator's state at the end of period k (a motor: its period mean); rate_limited (n, k):
    the fraction of period k the actuator moved at its rate limit (NaN: it has none);
    torque_limited (n, 2): the fraction of period k's physics steps in which the left and the
    right flap hinge's servo torque was at the drive's torque limit (NaN: the mode has none);
    residual (n, 6): demanded body wrench minus what the actuators can give at their command
    (F N, M N m); wing_power_W (n, 2): mechanical power of each wing's servos (flap and
    feathering, joint torque x joint rate), left then right. NaN in rows not flown."""
    out: dict[str, Any] = {"names": names, "units": units, "lower": np.asarray(lower, float),
                           "upper": np.asarray(upper, float)}
    k = len(names)
    shapes = {"command": (k,), "achieved": (k,), "rate_limited": (k,), "torque_limited": (2,),
              "residual": (6,), "wing_power_W": (2,)}
    for key, shape in shapes.items():
        got = rows.get(key)
        out[key] = (_rows_padded(got, n) if got else np.full((n, *shape), np.nan))
    return out


def _rows_padded(rows: list[Array], n: int) -> Array:
    """(n, ...) the first n rows; NaN where a period was not flown (the runner stops before
    stepping the period a divergence is found in)."""
    first = np.asarray(rows[0])
    out = np.full((n, *first.shape), np.nan)
    k = min(n, len(rows))
    if k:
        out[:k] = np.array(rows[:k])
    return out
