"""When a run is declared diverged: small checks, each returning a reason or None.

The runner chains them (``reason = a(...) or b(...) or ...``) once per control period, on the
period's state and command; a new check is one function here and one link in the chain.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fwa_mj.config import DivergenceConfig
from fwa_mj.control.base import Command
from fwa_mj.plants.base import PlantState

Array = NDArray[np.float64]

__all__ = ["non_finite_command", "controller_failed", "position_error", "AttitudeWatch"]


def non_finite_command(cmd: Command) -> str | None:
    """A command with a NaN or an infinity is never flown (a wrench, or actuator commands)."""
    if cmd.actuators is not None:
        if all(map(math.isfinite, np.ravel(cmd.actuators).tolist())):
            return None
        return "non-finite command"
    F, M = cmd.F_B, cmd.M_B
    if isinstance(F, np.ndarray) and isinstance(M, np.ndarray) and F.dtype == M.dtype == float:
        # six Python floats: a tenth of two np.all(np.isfinite(...)) on the hot path
        if all(map(math.isfinite, F.ravel().tolist())) and \
                all(map(math.isfinite, M.ravel().tolist())):
            return None
        return "non-finite command"
    if F is not None and M is not None and np.all(np.isfinite(F)) and np.all(np.isfinite(M)):
        return None
    return "non-finite command"


def controller_failed(cmd: Command) -> str | None:
    """The controller said it cannot go on (e.g. an MPC failure streak)."""
    return cmd.failed or None


def position_error(s: PlantState, p_ref: Array, bound_m: float) -> str | None:
    """The aircraft is further from the reference than the bound."""
    d = s.p_W - p_ref
    err = math.sqrt(float(np.dot(d, d)))  # np.linalg.norm's arithmetic, without its overhead
    if err > bound_m:
        return f"position error {err:.3g} m beyond the bound {bound_m:g} m"
    return None


class AttitudeWatch:
    """Tilt (|roll| or |pitch|) or body rate beyond its bound for `persistence_s` (about a
    wingbeat: the wingbeat alone may cross a bound for a moment)."""

    def __init__(self, div: DivergenceConfig, control_period_s: float):
        self.div = div
        self.max_tilt = math.radians(div.max_tilt_deg)
        self.persist_steps = max(1, int(math.ceil(div.persistence_s / control_period_s)))
        self.over = 0

    def __call__(self, s: PlantState, euler: Array) -> str | None:
        tilt = max(abs(euler[0]), abs(euler[1]))
        w = s.omega_B
        rate = math.sqrt(float(np.dot(w, w)))  # np.linalg.norm's arithmetic
        div = self.div
        if not (tilt > self.max_tilt or rate > div.max_rate_radps):
            self.over = 0
            return None
        self.over += 1
        if self.over < self.persist_steps:
            return None
        what = (f"tilt {math.degrees(tilt):.1f} deg beyond {div.max_tilt_deg:g} deg"
                if tilt > self.max_tilt else
                f"body rate {rate:.3g} rad/s beyond {div.max_rate_radps:g} rad/s")
        return f"{what} for {div.persistence_s:g} s"
