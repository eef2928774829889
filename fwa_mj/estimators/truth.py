"""``estimator.kind: truth`` (the default): the controller flies on today's measurement chain,
the true state through ``noise`` and ``faults`` (docs/design.md §9, §13), untouched, so every
scenario keeps its numbers bit for bit."""

from __future__ import annotations

from typing import TYPE_CHECKING

from fwa_mj.control.base import Measurement
from fwa_mj.estimators.base import EstimatorBase
from fwa_mj.estimators.settings import TruthSettings
from fwa_mj.registry import EstimatorComponent, register_estimator

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.control.base import ControllerContext
    from fwa_mj.sensors import SensorReading


class TruthEstimator(EstimatorBase):
    """Passes the measurement chain through."""

    def reset(self, reading: SensorReading) -> None:
        """Nothing to initialise."""

    def update(self, t: float, reading: SensorReading) -> Measurement:
        return reading.chain


def build(sc: Scenario, ctx: ControllerContext) -> TruthEstimator:
    return TruthEstimator()


register_estimator(EstimatorComponent(
    name="truth", doc="the true state through the noise and faults chain (no estimation)",
    settings=TruthSettings, build=build))
