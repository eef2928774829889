"""The estimator protocol (docs/design.md §13): sensors in, the controller's Measurement out.

An estimator is a plain object with ``reset(reading)`` and ``update(t, reading) ->
Measurement``, built from ``(scenario, context)`` by its registered component
(:class:`fwa_mj.registry.EstimatorComponent`), exactly as a controller is. It never sees the
simulator or the true state: a :class:`fwa_mj.sensors.SensorReading` holds today's measurement
chain (truth through ``noise`` and ``faults``), the IMU's readings of the period just flown and
the position fixes that have arrived.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from fwa_mj.control.base import Measurement
from fwa_mj.sensors import SensorReading

__all__ = ["Estimator", "EstimatorBase"]


@runtime_checkable
class Estimator(Protocol):
    """Any estimator the rig can fly."""

    def reset(self, reading: SensorReading) -> None:
        """Initialise from the first reading (t = 0: no IMU samples yet)."""

    def update(self, t: float, reading: SensorReading) -> Measurement:
        """The estimate at t, which the controller flies on."""

    def history(self, n: int) -> dict[str, Any]:
        """The estimator's own histories (merged into RunResult.extra)."""


class EstimatorBase:
    """No-op default of the optional hook."""

    def history(self, n: int) -> dict[str, Any]:
        """No histories of its own by default."""
        return {}
