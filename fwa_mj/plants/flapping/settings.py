"""The flapping actuation's five settings (docs/design.md §12): their names and units, in the
allocator's order, and their bounds from the drive's and the tail's ranges."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = ["SETTINGS", "SETTING_UNITS", "bounds"]

#: the flapping mode's actuator settings, in the allocator's order
SETTINGS = ("frequency", "amplitude_left", "amplitude_right", "elevator", "rudder")
#: the unit of each setting's value
SETTING_UNITS = ("Hz", "rad", "rad", "rad", "rad")


def bounds(frequency_range_hz: Sequence[float], amplitude_range_deg: Sequence[float],
           tail_range_deg: float) -> tuple[Array, Array]:
    """(5,) lower and upper bounds of the settings (Hz, rad), in :data:`SETTINGS` order: the
    drive's frequency and amplitude ranges (both sides alike) and the tail surfaces'
    +-range."""
    a_lo, a_hi = (math.radians(v) for v in amplitude_range_deg)
    r = math.radians(tail_range_deg)
    lo = np.array([frequency_range_hz[0], a_lo, a_lo, -r, -r])
    hi = np.array([frequency_range_hz[1], a_hi, a_hi, r, r])
    return lo, hi
