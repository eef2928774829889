"""Scalar linear extended state observers for the ornithopter autopilot's LADRC option
(docs/autopilot.md, "LADRC option"): the article's observer (Eq. 16, with e = y - z1 as
docs/design.md §4 corrects it) for one channel, Euler-discretised as the article does.

:class:`FirstOrderEso` observes a first-order channel ``y' = u_known + d`` (the energy and the
bank): z1 estimates y, z2 the total disturbance d, poles at -w0 (beta = 2 w0, w0^2).
:class:`SecondOrderEso` observes ``y'' = b0 u + f`` (the pitch): z1, z2, z3 estimate y, y' and
f, poles at -w0 (beta = 3 w0, 3 w0^2, w0^3).
"""

from __future__ import annotations

__all__ = ["FirstOrderEso", "SecondOrderEso"]


class FirstOrderEso:
    """y' = u_known + d; w0 rad/s, ts s (stable for w0 ts < 1)."""

    def __init__(self, w0: float, ts: float):
        self.w0, self.ts = float(w0), float(ts)
        self.b1, self.b2 = 2.0 * w0, w0 * w0
        self.z1 = 0.0
        self.z2 = 0.0
        self.started = False

    def update(self, y: float, u_known: float) -> None:
        """Advance one period with the reading y and the modelled rate u_known that acted."""
        if not self.started:
            self.z1, self.z2, self.started = y, 0.0, True
            return
        e = y - self.z1
        ts = self.ts
        self.z1 += ts * (self.z2 + u_known + self.b1 * e)
        self.z2 += ts * self.b2 * e

    @property
    def disturbance(self) -> float:
        return self.z2


class SecondOrderEso:
    """y'' = b0 u + f; w0 rad/s, ts s."""

    def __init__(self, w0: float, ts: float):
        self.w0, self.ts = float(w0), float(ts)
        self.b1, self.b2, self.b3 = 3.0 * w0, 3.0 * w0 * w0, w0 ** 3
        self.z1 = self.z2 = self.z3 = 0.0
        self.started = False

    def update(self, y: float, b0u: float) -> None:
        """Advance one period with the reading y and b0 u, the modelled acceleration of the
        control that acted over the period."""
        if not self.started:
            self.z1, self.z2, self.z3, self.started = y, 0.0, 0.0, True
            return
        e = y - self.z1
        ts = self.ts
        z1, z2, z3 = self.z1, self.z2, self.z3
        self.z1 = z1 + ts * (z2 + self.b1 * e)
        self.z2 = z2 + ts * (z3 + b0u + self.b2 * e)
        self.z3 = z3 + ts * self.b3 * e
