"""The built-in estimators' settings (the keys each owns under ``estimator:``), apart from
their filters: a scenario holds every registered estimator's settings, and reading one
back (the recording helper unpickling a run, fwa_mj/recording_helper.py) then needs only
this module, not the filters' compiled kernels and numba. Each estimator's module
(:mod:`.truth`, :mod:`.complementary`, :mod:`.kf`) re-exports its own and registers it.
"""

from __future__ import annotations

from dataclasses import dataclass

from fwa_mj.schema import num, section

__all__ = ["TruthSettings", "ComplementarySettings", "KfConfig", "KfSettings"]


@dataclass(frozen=True)
class TruthSettings:
    """The truth estimator has no settings."""


@dataclass(frozen=True)
class ComplementarySettings:
    """No settings of its own: the gains are ``estimator.attitude``."""


@dataclass(frozen=True)
class KfConfig:
    """The position Kalman filter's tuning (docs/design.md §13)."""

    accel_noise_mps2_rthz: float = num(
        0.02, "process noise density of the acceleration: the accelerometer's noise plus what "
        "attitude errors put into R f_B", "m/s^2/sqrt(Hz)", lo=0, lo_open=True)
    bias_walk_mps3_rthz: float | None = num(
        None, "accelerometer bias walk; null: the IMU's sensors.imu.accel.bias_walk_mps3_rthz",
        "m/s^3/sqrt(Hz)", lo=0, nullable=True)
    initial_position_sigma_m: float = num(0.05, "prior sigma of the initial position", "m",
                                          lo=0, lo_open=True)
    initial_velocity_sigma_mps: float = num(0.05, "prior sigma of the initial velocity",
                                            "m/s", lo=0, lo_open=True)
    initial_bias_sigma_mps2: float | None = num(
        None, "prior sigma of the accelerometer bias; null: the IMU's turn-on bias sigma",
        "m/s^2", lo=0, lo_open=True, nullable=True)
    history_s: float = num(0.5, "how far back a late fix can be fused (longer: dropped)", "s",
                           lo=0, hi=10)
    tilt_sigma_rad: float = num(
        0.02, "stationary sigma of the attitude filter's tilt error (a horizontal "
        "acceleration of 0.2 m/s^2 read as tilt); 0: no tilt states (the 9-state filter)",
        "rad", lo=0)
    tilt_time_constant_s: float | None = num(
        None, "correlation time of the tilt error; null: 1 / estimator.attitude.kp_radps",
        "s", lo=0, lo_open=True, nullable=True)


@dataclass(frozen=True)
class KfSettings:
    """The keys the Kalman filter owns under ``estimator:``."""

    kf: KfConfig = section(KfConfig, "position Kalman filter")
