"""Disturbance and wind signals: sums of sinusoid, constant and step-gust terms.

Each term answers ``at(t)`` for an array of times, returning (n, 3). The article's o1/o2
(Eq. 29) are the sum of their terms; the plant evaluates them at its own integration times.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from fwa_mj.config import ConstantDist, DisturbanceConfig, SinusoidDist, StepGustDist

Array = NDArray[np.float64]

__all__ = ["Signal", "Disturbance"]


class Signal:
    """A vector signal of time, the sum of configured terms; (n, 3) for n times."""

    def __init__(self, terms: Sequence[object]):
        self._sin: list[tuple[Array, Array, Array]] = []
        self._const = np.zeros(3)
        self._gusts: list[tuple[Array, float, float]] = []
        for term in terms:
            if isinstance(term, SinusoidDist):
                self._sin.append((np.asarray(term.amplitude, float),
                                  2.0 * math.pi * np.asarray(term.frequency_hz, float),
                                  np.asarray(term.phase_rad, float)))
            elif isinstance(term, ConstantDist):
                self._const = self._const + np.asarray(term.value, float)
            elif isinstance(term, StepGustDist):
                self._gusts.append((np.asarray(term.amplitude, float), term.onset_s,
                                    term.onset_s + term.duration_s))
            else:
                raise TypeError(f"unknown disturbance term {type(term).__name__}")
        self.is_zero = not self._sin and not self._gusts and not np.any(self._const)

    def at(self, t: Array) -> Array:
        """(n, 3) value at the (n,) times t."""
        t = np.atleast_1d(np.asarray(t, float))
        out = np.broadcast_to(self._const, (t.size, 3)).copy()
        for A, w, ph in self._sin:
            out += A * np.sin(np.outer(t, w) + ph)
        for A, t0, t1 in self._gusts:
            on = (t >= t0) & (t < t1)
            out[on] += A
        return out

    def at_scalar(self, t: float) -> Array:
        """(3,) value at one time: row 0 of :meth:`at`, bit for bit. Without sinusoids it is
        the same sum in the same order without building (1, n) arrays (the MuJoCo plant asks
        for the wind at the com twice a control period, docs/performance.md)."""
        if self._sin:
            return self.at(np.array([t]))[0]
        out = self._const.copy()
        for A, t0, t1 in self._gusts:
            if t0 <= t < t1:
                out += A
        return out


class Disturbance:
    """o1 (m/s^2, world or body frame) and o2 (rad/s^2, body frame): article Eq. 9, 29."""

    #: each row of the output depends on its own time only, through the same elementwise
    #: operations whatever the array's length: a caller may evaluate many periods in one call
    #: and slice (the MuJoCo plant does, docs/performance.md)
    elementwise_in_time = True

    def __init__(self, cfg: DisturbanceConfig):
        self.force = Signal(cfg.force)
        self.torque = Signal(cfg.torque)
        self.o1_body = cfg.force_frame == "body"
        self.is_zero = self.force.is_zero and self.torque.is_zero

    def __call__(self, t: Array) -> tuple[Array, Array]:
        return self.force.at(t), self.torque.at(t)
