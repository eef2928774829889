"""The flapping actuation's five settings (docs/design.md §12): their names and units, in the
allocator's order, their bounds from the drive's and the tail's ranges, and the actuator set a
controller commanding them directly knows (``controller.output: flapping``)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from fwa_mj.control.base import Actuator, ActuatorSet

Array = NDArray[np.float64]

__all__ = ["SETTINGS", "SETTING_UNITS", "OUTPUT", "bounds", "nominal", "actuator_set"]

#: the flapping mode's actuator settings, in the allocator's order
SETTINGS = ("frequency", "amplitude_left", "amplitude_right", "elevator", "rudder")
#: the unit of each setting's value
SETTING_UNITS = ("Hz", "rad", "rad", "rad", "rad")
#: the five settings as a controller output (a controller declaring it returns
#: ``Command(actuators=(f, A_L, A_R, elevator, rudder))``)
OUTPUT = "flapping"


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


def nominal(frequency_hz: float, amplitude_rad: float, lower: Array, upper: Array) -> Array:
    """(5,) the settings at t = 0: the aircraft's frequency and the schedule's amplitude on
    both sides, the tail centred, each within its bounds."""
    return np.clip(np.array([frequency_hz, amplitude_rad, amplitude_rad, 0.0, 0.0]), lower,
                   upper)


def actuator_set(*, frequency_range_hz: Sequence[float], amplitude_range_deg: Sequence[float],
                 tail_range_deg: float, frequency_tau_s: float, amplitude_tau_s: float,
                 tail_rate_degps: float, torque_limit_Nm: float, initial: Array
                 ) -> ActuatorSet:
    """The five settings as a flight computer knows them (:class:`ActuatorSet` named
    :data:`OUTPUT`): bounds from the drive's and the tail's ranges, the drive's first-order
    slews, the tail servos' rate limit, the values at t = 0 (`initial`, (5,))."""
    lo, hi = bounds(frequency_range_hz, amplitude_range_deg, tail_range_deg)
    rate = math.radians(tail_rate_degps)
    torque = (f"; the flap hinges' servo torque is limited to {torque_limit_Nm:g} N m, and "
              f"where a beat needs more the drive lags its command")
    docs = (f"flap frequency of both wings, first order (tau {frequency_tau_s:g} s){torque}",
            f"stroke amplitude of the left wing, first order (tau {amplitude_tau_s:g} s)"
            f"{torque}",
            f"stroke amplitude of the right wing, first order (tau {amplitude_tau_s:g} s)"
            f"{torque}",
            f"all-moving elevator, leading edge up > 0 (nose-down moment); a stiff position "
            f"servo whose target slews at {tail_rate_degps:g} deg/s",
            f"all-moving rudder, leading edge right > 0 (nose-left moment); a stiff position "
            f"servo whose target slews at {tail_rate_degps:g} deg/s")
    taus = (frequency_tau_s, amplitude_tau_s, amplitude_tau_s, None, None)
    rates = (None, None, None, rate, rate)
    acts = tuple(Actuator(name, unit, float(lo[i]), float(hi[i]), float(initial[i]),
                          time_constant_s=taus[i], rate_limit_per_s=rates[i], doc=docs[i])
                 for i, (name, unit) in enumerate(zip(SETTINGS, SETTING_UNITS, strict=True)))
    return ActuatorSet(OUTPUT, acts, doc="the flapping mode's flap drive and tail "
                       "(docs/design.md §12): frequency Hz, amplitude left and right, "
                       "elevator, rudder rad")
