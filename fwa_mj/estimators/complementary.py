"""``estimator.kind: complementary``: attitude and body rates from the IMU through Mahony's
filter (:mod:`fwa_mj.estimators.attitude`); position and velocity from the measurement chain
(truth through ``noise`` and ``faults``), so what the attitude estimate alone does to a flight
shows apart from position estimation (docs/design.md §13)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from fwa_mj.control.base import Measurement
from fwa_mj.estimators.base import EstimatorBase
from fwa_mj.estimators.common import attitude_step, make_attitude_filter, needs_imu
from fwa_mj.estimators.metrics import ESTIMATION_DOC, metrics
from fwa_mj.estimators.settings import ComplementarySettings
from fwa_mj.registry import EstimatorComponent, register_estimator
from fwa_mj.rotations import euler_to_quat, quat_to_rotmat

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.control.base import ControllerContext
    from fwa_mj.sensors import SensorReading


class ComplementaryEstimator(EstimatorBase):
    def __init__(self, sc: Scenario):
        self.filter = make_attitude_filter(sc)
        self.dt_s = 1.0 / sc.sensors.imu.rate_hz
        self._bias: list[Any] = []

    def reset(self, reading: SensorReading) -> None:
        """Aligned at the start (as a pre-flight alignment would be): the chain's attitude."""
        e = reading.chain.euler
        self.filter.reset(euler_to_quat(float(e[0]), float(e[1]), float(e[2])))
        self.filter.omega = np.asarray(reading.chain.omega_B, dtype=float).copy()
        self._bias = []

    def update(self, t: float, reading: SensorReading) -> Measurement:
        c = reading.chain
        v_B = quat_to_rotmat(self.filter.q).T @ np.asarray(c.v_W, dtype=float)
        attitude_step(self.filter, self.dt_s, reading, v_B)  # v_B: the centripetal option
        self._bias.append(self.filter.bias.copy())
        c = reading.chain
        return Measurement(t, c.p_W, c.v_W, self.filter.euler, self.filter.omega.copy(),
                           c.applied_F_B, c.applied_M_B, c.v_air_B)

    def history(self, n: int) -> dict[str, Any]:
        """gyro_bias_estimate_B (n, 3) rad/s."""
        return {"gyro_bias_estimate_B": np.array(self._bias[:n]).reshape(-1, 3)}


def build(sc: Scenario, ctx: ControllerContext) -> ComplementaryEstimator:
    return ComplementaryEstimator(sc)


register_estimator(EstimatorComponent(
    name="complementary", doc="Mahony attitude from gyro + accelerometer; position and "
    "velocity from the measurement chain", settings=ComplementarySettings, build=build,
    checks=needs_imu, metrics=metrics,
    metrics_doc=ESTIMATION_DOC))
