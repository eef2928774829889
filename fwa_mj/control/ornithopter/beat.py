"""Measurements per wingbeat (docs/autopilot.md, "What the loops see").

The wings modulate every reading at the flap frequency f: the fuselage bobs a centimetre and
pitches a few degrees each beat, and its air-relative velocity swings with it. A loop slower
than the beat should see the beat-mean, not the ripple, or it spends its actuators chasing a
motion the wings will undo half a beat later. :class:`BeatMean` keeps the last readings and
returns their mean over the last whole beat, ``n = round(1 / (f ts))`` control periods: a moving
mean whose window is one period of the ripple removes its fundamental and every harmonic, at
the cost of a lag of half a beat (``(n - 1) ts / 2``), which the caller may take back by adding
the mean rate times that lag.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = ["BeatMean", "beat_periods"]


def beat_periods(frequency_hz: float, ts: float, most: int) -> int:
    """Control periods in one wingbeat at frequency_hz (Hz), period ts (s), within [1, most]."""
    if not (frequency_hz > 0 and math.isfinite(frequency_hz)):
        return 1
    return max(1, min(most, int(round(1.0 / (frequency_hz * ts)))))


class BeatMean:
    """Moving mean of a reading vector over the last n control periods.

    size: the reading's length; most: the longest window (the slowest beat's periods).
    :meth:`push` stores a reading and returns the mean over the last min(n, readings so far).
    Running sums make it O(size) a period: a prefix-sum ring (``total[k]`` = sum of the first
    k readings) so any window is one subtraction.
    """

    def __init__(self, size: int, most: int):
        self.size = int(size)
        self.most = max(1, int(most))
        self._prefix = np.zeros((self.most + 1, self.size))
        self._count = 0
        self._total = np.zeros(self.size)

    def reset(self) -> None:
        self._prefix[:] = 0.0
        self._count = 0
        self._total = np.zeros(self.size)

    def push(self, reading: Array, n: int) -> Array:
        """Store (size,) reading; return the (size,) mean of the last n readings."""
        self._total = self._total + reading
        self._count += 1
        ring = self.most + 1
        self._prefix[self._count % ring] = self._total
        n = max(1, min(int(n), self.most, self._count))
        return (self._total - self._prefix[(self._count - n) % ring]) / n
