"""Scenario configuration: one frozen dataclass per section, units in the field names.

Every field declares its range and meaning through :mod:`fwa_mj.schema`; the scenario loader
(:mod:`fwa_mj.scenario`) builds these from YAML and nothing else constructs them from user input.
Defaults are docs/design.md's (article Tables 1 and 2 where the article gives a value).
The plant's and controller's own settings belong to their components (:mod:`fwa_mj.registry`):
``fwa_mj/plants/<name>/config.py`` and ``fwa_mj/control/<name>/config.py``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from fwa_mj.outputs import name_problem
from fwa_mj.registry import CONTROLLERS, ESTIMATORS, PLANTS
from fwa_mj.schema import (
    choice,
    component_kind,
    component_settings,
    flag,
    integer,
    num,
    points,
    section,
    tagged,
    tagged_list,
    text,
    vec,
)

# ------------------------------------------------------------------------------------ aircraft


@dataclass(frozen=True)
class AircraftConfig:
    """Article Table 1 (docs/design.md §2)."""

    mass_kg: float = num(0.6, "total mass m", "kg", lo=0, lo_open=True)
    gravity_mps2: float = num(9.8, "gravitational acceleration g", "m/s^2", lo=0)
    inertia_kgm2: tuple[float, float, float] = vec(
        (0.015, 0.015, 0.030), "principal inertia (Ix, Iy, Iz) about the centre of mass", "kg m^2",
        lo=0, lo_open=True, broadcast=False)
    half_span_m: float = num(0.55, "one wing's span b", "m", lo=0, lo_open=True)
    wing_area_m2: float = num(0.32, "total wing area S (both wings)", "m^2", lo=0, lo_open=True)
    flap_frequency_hz: float = num(5.5, "flapping frequency f", "Hz", lo=0, lo_open=True)
    air_density_kgpm3: float = num(1.225, "air density rho", "kg/m^3", lo=0)


# ------------------------------------------------------------------------------------ initial


@dataclass(frozen=True)
class InitialConfig:
    """Initial state of the aircraft (article §4.2 starts the spiral at (0, 1, 0))."""

    position_m: tuple[float, float, float] = vec((0.0, 0.0, 0.0), "p_W at t = 0", "m")
    velocity_mps: tuple[float, float, float] = vec((0.0, 0.0, 0.0), "v_W at t = 0", "m/s")
    euler_deg: tuple[float, float, float] = vec(
        (0.0, 0.0, 0.0), "(roll, pitch, yaw) at t = 0, Z-Y-X", "deg", lo=-360, hi=360)
    body_rates_radps: tuple[float, float, float] = vec((0.0, 0.0, 0.0), "omega_B at t = 0",
                                                       "rad/s")


# ---------------------------------------------------------------------------------- references


@dataclass(frozen=True)
class StepRef:
    """Hold `start_m` until `time_s`, then `target_m` (article §4.1: z from 0 to 5 m)."""

    start_m: tuple[float, float, float] = vec((0.0, 0.0, 0.0), "position before the step", "m")
    target_m: tuple[float, float, float] = vec((0.0, 0.0, 5.0), "position after the step", "m")
    time_s: float = num(0.0, "time of the step", "s", lo=0)


@dataclass(frozen=True)
class HelixRef:
    """x = cx + r cos(w t + phase), y = cy + r sin(w t + phase), z = cz + vz t
    (docs/design.md §8)."""

    radius_m: float = num(1.0, "radius r", "m", lo=0, lo_open=True)
    omega_radps: float = num(0.5, "angular rate w (negative turns clockwise)", "rad/s")
    climb_mps: float = num(0.25, "vertical speed vz", "m/s")
    center_m: tuple[float, float, float] = vec((0.0, 0.0, 0.0), "centre at t = 0", "m")
    phase_rad: float = num(0.0, "phase at t = 0", "rad")

    def check(self) -> list[tuple[str, str]]:
        if self.omega_radps == 0:
            return [("omega_radps", "expected a non-zero rate, got 0 (use 'step' for a hover)")]
        return []


@dataclass(frozen=True)
class LissajousRef:
    """p = center + amplitude * sin(2 pi t / period + phase) per axis.

    A circle: equal x/y amplitudes, equal periods, phases (pi/2, 0). A figure-8: the y period
    half the x period. An axis with amplitude 0 stays at its centre.
    """

    amplitude_m: tuple[float, float, float] = vec((1.0, 1.0, 0.0), "amplitude per axis", "m")
    period_s: tuple[float, float, float] = vec((12.0, 12.0, 12.0), "period per axis", "s",
                                               lo=0, lo_open=True)
    phase_rad: tuple[float, float, float] = vec((1.5707963267948966, 0.0, 0.0),
                                                "phase per axis", "rad")
    center_m: tuple[float, float, float] = vec((0.0, 0.0, 1.0), "centre", "m")


@dataclass(frozen=True)
class FigureEightRef:
    """Lissajous special case: x = a sin(2 pi t / T), y = (a/2) sin(4 pi t / T) at height z."""

    size_m: float = num(1.0, "half-width a of the figure-8", "m", lo=0, lo_open=True)
    period_s: float = num(20.0, "time for one figure-8", "s", lo=0, lo_open=True)
    center_m: tuple[float, float, float] = vec((0.0, 0.0, 1.0), "centre, where the path starts "
                                               "at t = 0 (set initial.position_m to it to "
                                               "start on the path)", "m")


@dataclass(frozen=True)
class WaypointsRef:
    """Minimum-jerk segments between waypoints, at rest at each waypoint."""

    points_m: tuple[tuple[float, float, float], ...] = points(
        ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)), "waypoints, at least two", "m")
    segment_s: float = num(4.0, "duration of each segment", "s", lo=1e-3, hi=1e6)


@dataclass(frozen=True)
class CruiseRef:
    """Straight flight at speed_mps along heading_deg from start_m (the flapping scenarios,
    docs/autopilot.md), climbing at climb_mps, with an optional step in height (the article's
    5 m step, §4.1, at cruise) and an optional step in speed (the reference point moves at
    speed_mps + speed_step_mps from speed_step_time_s on; its position stays continuous)."""

    start_m: tuple[float, float, float] = vec((0.0, 0.0, 0.0), "position at t = 0", "m")
    heading_deg: float = num(0.0, "direction of flight, counter-clockwise from +x", "deg",
                             lo=-360, hi=360)
    speed_mps: float = num(5.0, "horizontal speed", "m/s", lo=0, hi=100)
    climb_mps: float = num(0.0, "vertical speed", "m/s", lo=-50, hi=50)
    height_step_m: float = num(0.0, "height added at height_step_time_s", "m", lo=-1e4,
                               hi=1e4)
    height_step_time_s: float = num(0.0, "time of the height step", "s", lo=0)
    speed_step_mps: float = num(0.0, "horizontal speed added at speed_step_time_s", "m/s",
                                lo=-100, hi=100)
    speed_step_time_s: float = num(0.0, "time of the speed step", "s", lo=0)

    def check(self) -> list[tuple[str, str]]:
        if self.speed_mps + self.speed_step_mps < 0:
            return [("speed_step_mps", f"expected speed_mps + speed_step_mps >= 0, got "
                     f"{self.speed_mps + self.speed_step_mps:g}")]
        return []


REFERENCES = {
    "step": StepRef,
    "cruise": CruiseRef,
    "helix": HelixRef,
    "lissajous": LissajousRef,
    "figure8": FigureEightRef,
    "waypoints": WaypointsRef,
}


@dataclass(frozen=True)
class AttitudeRefConfig:
    """Attitude reference law (docs/design.md §5; the article does not say)."""

    mode: str = choice("heading", "heading: yaw follows the reference's horizontal velocity; "
                       "constant: fixed angles; coordinated_turn: heading plus bank "
                       "atan(V psi' / g); force_direction: heading, pitch from constant_deg, "
                       "roll that leaves the demanded force no body-y component "
                       "(underactuated flight, docs/design.md §12)",
                       ("heading", "constant", "coordinated_turn", "force_direction"))
    max_bank_deg: float = num(60.0, "largest roll force_direction asks for", "deg", lo=0,
                              lo_open=True, hi=89)
    constant_deg: tuple[float, float, float] = vec(
        (0.0, 0.0, 0.0), "(roll, pitch, yaw) for mode constant; roll/pitch for heading", "deg",
        lo=-90, hi=90)
    min_speed_mps: float = num(0.05, "below this horizontal speed the heading is held", "m/s",
                               lo=0)


# -------------------------------------------------------------------------------- disturbances


@dataclass(frozen=True)
class SinusoidDist:
    """amplitude * sin(2 pi f t + phase) per axis (article Eq. 29: sin(pi t) is f = 0.5 Hz)."""

    amplitude: tuple[float, float, float] = vec((0.0, 0.0, 0.0), "amplitude per axis",
                                                "m/s^2 (force) or rad/s^2 (torque)")
    frequency_hz: tuple[float, float, float] = vec((0.5, 0.5, 0.5), "frequency per axis", "Hz",
                                                   lo=0)
    phase_rad: tuple[float, float, float] = vec((0.0, 0.0, 0.0), "phase per axis", "rad")


@dataclass(frozen=True)
class ConstantDist:
    """A constant value per axis."""

    value: tuple[float, float, float] = vec((0.0, 0.0, 0.0), "value per axis",
                                            "m/s^2 (force) or rad/s^2 (torque)")


@dataclass(frozen=True)
class StepGustDist:
    """`amplitude` from `onset_s` for `duration_s` (a rectangular gust), zero otherwise."""

    amplitude: tuple[float, float, float] = vec((0.0, 0.0, 0.0), "amplitude per axis",
                                                "m/s^2 (force) or rad/s^2 (torque)")
    onset_s: float = num(1.0, "start of the gust", "s", lo=0)
    duration_s: float = num(1.0, "length of the gust", "s", lo=0, lo_open=True)


DISTURBANCES = {"sinusoid": SinusoidDist, "constant": ConstantDist, "step_gust": StepGustDist}


# The wind's terms are the same three shapes, in m/s (velocities, not accelerations): their
# own classes, so the schema, `fwa-mj schema` and the README give their fields the right unit;
# subclasses, so the code that evaluates a term (fwa_mj/disturbances.py) serves both.
@dataclass(frozen=True)
class WindSinusoid(SinusoidDist):
    """amplitude * sin(2 pi f t + phase) per axis, a wind velocity."""

    amplitude: tuple[float, float, float] = vec((0.0, 0.0, 0.0), "amplitude per axis", "m/s")


@dataclass(frozen=True)
class WindConstant(ConstantDist):
    """A steady wind velocity per axis."""

    value: tuple[float, float, float] = vec((0.0, 0.0, 0.0), "wind velocity per axis", "m/s")


@dataclass(frozen=True)
class WindStepGust(StepGustDist):
    """`amplitude` (a wind velocity) from `onset_s` for `duration_s`, zero otherwise."""

    amplitude: tuple[float, float, float] = vec((0.0, 0.0, 0.0), "amplitude per axis", "m/s")


WIND_TERMS = {"sinusoid": WindSinusoid, "constant": WindConstant, "step_gust": WindStepGust}


@dataclass(frozen=True)
class DisturbanceConfig:
    """Article Eq. 9/29: o1 (acceleration, m/s^2) and o2 (angular acceleration, rad/s^2)."""

    force: tuple[object, ...] = tagged_list("terms of o1, summed", DISTURBANCES)
    torque: tuple[object, ...] = tagged_list("terms of o2, summed (body frame)", DISTURBANCES)
    force_frame: str = choice("world", "frame o1 acts in", ("world", "body"))


@dataclass(frozen=True)
class NoiseConfig:
    """Zero-mean Gaussian sensor noise, one generator per channel from the run's seed."""

    position_sigma_m: tuple[float, float, float] = vec((0.0, 0.0, 0.0), "position noise sigma",
                                                       "m", lo=0)
    velocity_sigma_mps: tuple[float, float, float] = vec((0.0, 0.0, 0.0),
                                                         "velocity noise sigma", "m/s", lo=0)
    attitude_sigma_rad: tuple[float, float, float] = vec(
        (0.0, 0.0, 0.0), "roll/pitch/yaw noise sigma", "rad", lo=0)
    body_rate_sigma_radps: tuple[float, float, float] = vec((0.0, 0.0, 0.0),
                                                            "body-rate noise sigma", "rad/s", lo=0)
    air_velocity_sigma_mps: tuple[float, float, float] = vec(
        (0.0, 0.0, 0.0), "air-data noise sigma: the air velocity relative to the body, body "
        "frame (Measurement.v_air_B)", "m/s", lo=0)


@dataclass(frozen=True)
class FaultsConfig:
    """Injected faults (all off by default): what a real aircraft's sensors and links do."""

    dropout_start_s: float | None = num(None, "start of a sensor dropout; null: none", "s",
                                        lo=0, nullable=True)
    dropout_duration_s: float = num(0.2, "length of the dropout", "s", lo=0, lo_open=True)
    dropout_mode: str = choice("hold", "hold: the last reading repeats; missing: readings are "
                               "NaN (the controller must cope)", ("hold", "missing"))
    outlier_probability: float = num(0.0, "chance that a reading is an outlier, per control "
                                     "period and sensor", lo=0, hi=1)
    outlier_sigma: float = num(100.0, "outlier size in multiples of that sensor's noise sigma",
                               lo=0)
    sensor_delay_periods: int = integer(0, "measurement latency in control periods", lo=0,
                                        hi=1000)
    actuator_delay_periods: int = integer(0, "command transport delay in control periods",
                                          lo=0, hi=1000)


# ---------------------------------------------------------------------------------- components


class ComponentSlot:
    """The ``plant:`` / ``controller:`` section: its own fields, plus the settings of every
    registered component (:mod:`fwa_mj.registry`) in ``components``, keyed by component name.

    A component's fields are read as attributes of the section, as they are written in YAML:
    ``sc.plant.mujoco`` is the MuJoCo plant's ``mujoco`` settings, ``sc.controller.mpc`` the
    LADRC-MPC's ``mpc`` section.
    """

    components: Mapping[str, Any]

    def __getattr__(self, name: str) -> Any:  # only reached when normal lookup fails
        if name.startswith("__"):
            raise AttributeError(name)
        try:
            comps = object.__getattribute__(self, "components")
        except AttributeError:
            raise AttributeError(name) from None
        for settings in comps.values():
            if settings is not None and name in settings.__dataclass_fields__:
                return getattr(settings, name)
        raise AttributeError(f"{type(self).__name__} has no field or component setting "
                             f"{name!r}")

    def settings(self, component: str) -> Any:
        """The settings dataclass of the named component."""
        return self.components[component]

    def with_settings(self, component: str, **changes: Any) -> Any:
        """A copy with some fields of one component's settings replaced."""
        comps = dict(self.components)
        comps[component] = dataclasses.replace(comps[component], **changes)
        return dataclasses.replace(self, components=comps)  # type: ignore[type-var]

    def replace(self, **changes: Any) -> Any:
        """dataclasses.replace for the section, component settings included: a change to a
        component's field (``mujoco=...``) goes to that component. No validation: user
        input goes through the scenario loader."""
        own = {f.name for f in dataclasses.fields(self)}  # type: ignore[arg-type]
        out = dataclasses.replace(self, **{k: v for k, v in changes.items()  # type: ignore
                                           if k in own})
        for name, settings in self.components.items():
            mine = {k: v for k, v in changes.items()
                    if k not in own and k in settings.__dataclass_fields__}
            if mine:
                out = out.with_settings(name, **mine)
        unknown = set(changes) - own - {k for s in self.components.values()
                                         for k in s.__dataclass_fields__}
        if unknown:
            raise TypeError(f"{type(self).__name__}.replace: unknown fields {sorted(unknown)}")
        return out


@dataclass(frozen=True)
class LimitsConfig:
    """Actuator limits per body axis (both plants; docs/design.md §9 defaults)."""

    force_N: tuple[float, float, float] = vec((15.0, 15.0, 15.0), "|F_B| limit per axis", "N",
                                              lo=0, lo_open=True)
    moment_Nm: tuple[float, float, float] = vec((0.5, 0.5, 0.5), "|M_B| limit per axis", "N m",
                                                lo=0, lo_open=True)
    lag_s: float = num(0.0, "first-order actuator lag time constant (0: none)", "s", lo=0)


@dataclass(frozen=True)
class PlantConfig(ComponentSlot):
    """Which plant flies, the model mismatch and limits every plant applies, and each
    registered plant's own settings (``plant.reduced``, ``plant.mujoco``, ...)."""

    kind: str = component_kind("reduced", "which plant flies the scenario", PLANTS)
    mass_scale: float = num(1.0, "true mass / nominal mass: the plant flies m * mass_scale "
                            "while the controller keeps the nominal aircraft (model mismatch)",
                            lo=0, lo_open=True, hi=100)
    inertia_scale: tuple[float, float, float] = vec(
        (1.0, 1.0, 1.0), "true inertia / nominal inertia per axis (model mismatch)", lo=0,
        lo_open=True)
    limits: LimitsConfig = section(LimitsConfig, "actuator limits, both plants")
    components: Mapping[str, Any] = component_settings(PLANTS, "each plant's own settings")


@dataclass(frozen=True)
class ControllerConfig(ComponentSlot):
    """Which controller flies, the attitude reference law, and each registered controller's
    own settings (``controller.ladrc``, ``controller.mpc``, ``controller.pid``, ...)."""

    kind: str = component_kind("ladrc_mpc", "which controller flies", CONTROLLERS)
    attitude_reference: AttitudeRefConfig = section(AttitudeRefConfig, "attitude reference law")
    components: Mapping[str, Any] = component_settings(CONTROLLERS,
                                                       "each controller's own settings")


# ---------------------------------------------------------------------------- wind (§13)


@dataclass(frozen=True)
class TurbulenceConfig:
    """Dryden turbulence, MIL-F-8785C / MIL-HDBK-1797 low altitude (docs/design.md §13)."""

    severity: str = choice("none", "W20 = 15 kt light, 30 kt moderate, 45 kt severe",
                           ("none", "light", "moderate", "severe"))
    w20_mps: float | None = num(None, "wind at 20 ft; set, it replaces severity", "m/s", lo=0,
                                nullable=True)
    altitude_floor_m: float = num(3.0, "the scale lengths use max(altitude, this); at most 1000 "
                                  "ft, where the low-altitude model ends", "m", lo=0.01,
                                  hi=304.8)
    airspeed_floor_mps: float = num(1.0, "the filters use max(airspeed, this): frozen "
                                    "turbulence fails near hover", "m/s", lo=0.01, hi=1000.0)


@dataclass(frozen=True)
class WindSectionConfig:
    """Wind acting on both plants (world frame, m/s): steady wind and gusts as terms, summed,
    plus Dryden turbulence. The MuJoCo plant's own ``plant.mujoco.wind.terms`` stays as an
    alias acting on that plant only; a scenario may not write both."""

    terms: tuple[object, ...] = tagged_list("wind velocity terms (m/s), summed", WIND_TERMS)
    turbulence: TurbulenceConfig = section(TurbulenceConfig, "Dryden turbulence")

    @property
    def active(self) -> bool:
        t = self.turbulence
        return bool(self.terms) or t.severity != "none" or t.w20_mps is not None


# ------------------------------------------------------------------------- sensors (§13)
# IMU defaults: TDK InvenSense ICM-42688-P, datasheet DS-000347 (rev. 1.7), low-noise mode:
# gyro noise 2.8 mdps/sqrt(Hz), accelerometer noise 70 ug/sqrt(Hz), full scale +-2000 dps and
# +-16 g; gyro zero-rate offset +-0.5 dps, accelerometer zero-g offset +-20 mg, sensitivity
# tolerance +-0.5 % (taken as 1-sigma spreads). The datasheet gives no bias random walk: the
# values below are the rig's choice (docs/design.md §13).
_DEG = 0.017453292519943295
_G0 = 9.80665


@dataclass(frozen=True)
class GyroConfig:
    """Per-axis gyro error model (docs/design.md §13; defaults: ICM-42688-P, DS-000347)."""

    noise_density_radps_rthz: float = num(2.8e-3 * _DEG, "white rate noise density N "
                                          "(2.8 mdps/sqrt(Hz))", "rad/s/sqrt(Hz)", lo=0)
    bias_walk_radps2_rthz: float = num(1e-5, "bias random walk K (not a datasheet figure)",
                                       "rad/s^2/sqrt(Hz)", lo=0)
    turn_on_bias_radps: float = num(0.5 * _DEG, "1-sigma turn-on bias (zero-rate offset "
                                    "0.5 dps)", "rad/s", lo=0)
    scale_factor_sigma: float = num(0.005, "1-sigma scale-factor error (0.5 %)", lo=0, hi=0.5)
    range_radps: float = num(2000 * _DEG, "full-scale range (2000 dps): readings saturate",
                             "rad/s", lo=0, lo_open=True)


@dataclass(frozen=True)
class AccelConfig:
    """Per-axis accelerometer error model (specific force; defaults: ICM-42688-P)."""

    noise_density_mps2_rthz: float = num(70e-6 * _G0, "white noise density N (70 ug/sqrt(Hz))",
                                         "m/s^2/sqrt(Hz)", lo=0)
    bias_walk_mps3_rthz: float = num(1e-4, "bias random walk K (not a datasheet figure)",
                                     "m/s^3/sqrt(Hz)", lo=0)
    turn_on_bias_mps2: float = num(0.020 * _G0, "1-sigma turn-on bias (zero-g offset 20 mg)",
                                   "m/s^2", lo=0)
    scale_factor_sigma: float = num(0.005, "1-sigma scale-factor error (0.5 %)", lo=0, hi=0.5)
    range_mps2: float = num(16 * _G0, "full-scale range (16 g): readings saturate", "m/s^2",
                            lo=0, lo_open=True)


@dataclass(frozen=True)
class ImuConfig:
    """Gyro and accelerometer at the model's ``imu`` site (at the centre of mass on the
    reduced plant), sampled at rate_hz inside the physics loop."""

    enabled: bool = flag(False, "fly with an IMU (an estimator other than truth needs one)")
    rate_hz: float = num(1000.0, "sample rate: a whole number of physics steps, and of samples "
                         "per control period", "Hz", lo=0, lo_open=True, hi=100000)
    gyro: GyroConfig = section(GyroConfig, "gyro error model")
    accel: AccelConfig = section(AccelConfig, "accelerometer error model")


@dataclass(frozen=True)
class MocapConfig:
    """Motion capture: position and heading of the rigid body, fast and precise."""

    enabled: bool = flag(False, "fly with motion capture")
    rate_hz: float = num(100.0, "fix rate: a whole number of control periods per fix", "Hz",
                         lo=0, lo_open=True)
    sigma_m: tuple[float, float, float] = vec((0.0005, 0.0005, 0.0005), "position noise "
                                              "sigma per world axis", "m", lo=0)
    yaw_sigma_rad: float = num(0.005, "heading noise sigma", "rad", lo=0)
    latency_s: float = num(0.005, "time from capture to the flight computer", "s", lo=0, hi=10)
    dropout_probability: float = num(0.0, "chance that a fix is lost", lo=0, hi=1)


@dataclass(frozen=True)
class GnssConfig:
    """GNSS receiver: slow, metre-level, late (white errors: a real receiver's are coloured)."""

    enabled: bool = flag(False, "fly with GNSS")
    rate_hz: float = num(10.0, "fix rate: a whole number of control periods per fix", "Hz",
                         lo=0, lo_open=True)
    sigma_m: tuple[float, float, float] = vec((1.0, 1.0, 2.0), "position noise sigma per "
                                              "world axis", "m", lo=0)
    latency_s: float = num(0.15, "time from fix to the flight computer", "s", lo=0, hi=10)
    dropout_probability: float = num(0.0, "chance that a fix is lost", lo=0, hi=1)


@dataclass(frozen=True)
class BarometerConfig:
    """Barometric altitude (height above the start, white noise)."""

    enabled: bool = flag(False, "fly with a barometer")
    rate_hz: float = num(50.0, "reading rate: a whole number of control periods per reading",
                         "Hz", lo=0, lo_open=True)
    sigma_m: float = num(0.1, "altitude noise sigma", "m", lo=0)
    latency_s: float = num(0.02, "time from reading to the flight computer", "s", lo=0, hi=10)
    dropout_probability: float = num(0.0, "chance that a reading is lost", lo=0, hi=1)


@dataclass(frozen=True)
class SensorsConfig:
    """What the flight computer's estimator reads (docs/design.md §13). All off by default:
    the truth estimator reads the true state through the ``noise``/``faults`` chain."""

    imu: ImuConfig = section(ImuConfig, "inertial measurement unit")
    mocap: MocapConfig = section(MocapConfig, "motion capture")
    gnss: GnssConfig = section(GnssConfig, "GNSS receiver")
    barometer: BarometerConfig = section(BarometerConfig, "barometer")


@dataclass(frozen=True)
class AttitudeFilterConfig:
    """Mahony's complementary filter on the SO(3) (docs/design.md §13), shared by every
    estimator that estimates attitude from the IMU."""

    kp_radps: float = num(1.0, "proportional gain on the accelerometer's gravity direction "
                          "(crossover, rad/s)", "rad/s", lo=0)
    ki_radps2: float = num(0.25, "integral gain (gyro-bias estimate); kp^2 / 4 puts the "
                           "error dynamics s^2 + kp s + ki at a double pole -kp / 2", "rad/s^2",
                           lo=0)
    yaw_kp_radps: float = num(1.0, "gain on the motion capture's heading (when it flies)",
                              "rad/s", lo=0)
    accel_reference: str = choice(
        "normalized", "normalized: Mahony's f / |f| (a vibration that swings |f| rectifies "
        "into a tilt); linear: f / g, so a zero-mean vibration averages out",
        ("normalized", "linear"))
    accel_gate_mps2: float | None = num(
        None, "skip the accelerometer's correction on samples whose | |f| - g | exceeds this "
        "(accelerometer gating); null: off", "m/s^2", lo=0, lo_open=True, nullable=True)
    centripetal: bool = flag(False, "subtract omega x v_B (the centripetal specific force of a "
                             "turn, v_B from the estimate) from the accelerometer first")


@dataclass(frozen=True)
class EstimatorConfig(ComponentSlot):
    """Which estimator turns the sensors into the controller's Measurement, the attitude
    filter's gains, and each registered estimator's own settings."""

    kind: str = component_kind("truth", "which estimator feeds the controller", ESTIMATORS)
    attitude: AttitudeFilterConfig = section(AttitudeFilterConfig, "attitude filter (Mahony)")
    components: Mapping[str, Any] = component_settings(ESTIMATORS,
                                                       "each estimator's own settings")


# ---------------------------------------------------------------------------------- run


@dataclass(frozen=True)
class DivergenceConfig:
    """When a run is declared diverged (docs/design.md §10, issue: reliability)."""

    max_tilt_deg: float = num(85.0, "roll or pitch magnitude bound", "deg", lo=0, lo_open=True,
                              hi=180)
    max_rate_radps: float = num(50.0, "body-rate magnitude bound", "rad/s", lo=0, lo_open=True)
    persistence_s: float = num(0.2, "how long an attitude or rate bound must be exceeded "
                               "(about a wingbeat)", "s", lo=0)
    max_position_error_m: float = num(20.0, "position-error norm bound", "m", lo=0,
                                      lo_open=True)


@dataclass(frozen=True)
class ExpectConfig:
    """What the scenario's author expects (fault scenarios, regression checks): `fwa-mj run`
    reports whether it held, and the test suite asserts it for the shipped scenarios."""

    status: str = choice("any", "expected run status", ("any", "completed", "diverged"))
    reason_contains: str | None = text(None, "text the divergence reason must contain",
                                       nullable=True)
    max_position_rmse_m: float | None = num(None, "upper bound on the position RMSE", "m",
                                            lo=0, lo_open=True, nullable=True)


@dataclass(frozen=True)
class Scenario:
    """A complete, resolved scenario."""

    name: str = text("scenario", "name used in output file names")
    description: str = text("-", "one line saying what the scenario shows")
    duration_s: float = num(10.0, "simulated time", "s", lo=0, lo_open=True, hi=1e6)
    control_period_s: float = num(0.01, "control period ts (Table 2); 0.1 ms at least (10 kHz, "
                                  "beyond any flight computer)", "s", lo=1e-4, hi=1.0)
    seed: int = integer(0, "seed of the run's random generators", lo=0, hi=2**32 - 1)
    evaluation_start_s: float = num(2.0, "metrics window starts here (transient excluded)", "s",
                                    lo=0)
    aircraft: AircraftConfig = section(AircraftConfig, "article Table 1")
    initial: InitialConfig = section(InitialConfig, "initial state")
    reference: object = tagged(None, "position reference", REFERENCES)
    disturbance: DisturbanceConfig = section(DisturbanceConfig, "o1 / o2 disturbances")
    noise: NoiseConfig = section(NoiseConfig, "sensor noise")
    faults: FaultsConfig = section(FaultsConfig, "injected sensor and actuator faults")
    plant: PlantConfig = section(PlantConfig, "plant choice and settings")
    controller: ControllerConfig = section(ControllerConfig, "controller choice and settings")
    divergence: DivergenceConfig = section(DivergenceConfig, "divergence bounds")
    expect: ExpectConfig = section(ExpectConfig, "expected outcome (checked, not enforced)")
    sensors: SensorsConfig = section(SensorsConfig, "IMU and position sources (§13)")
    wind: WindSectionConfig = section(WindSectionConfig, "wind on both plants (§13)")
    estimator: EstimatorConfig = section(EstimatorConfig, "estimator choice and settings")

    def check(self) -> list[tuple[str, str]]:
        out: list[tuple[str, str]] = []
        name_issue = name_problem(self.name)  # it becomes file names (docs/design.md, "Outputs")
        if name_issue is not None:
            out.append(("name", name_issue))
        if self.reference is None:
            out.append(("reference", "expected a reference section (kind: step, helix, "
                        "lissajous, figure8 or waypoints), got nothing"))
        if self.evaluation_start_s >= self.duration_s:
            out.append(("evaluation_start_s", f"expected a value < duration_s = "
                        f"{self.duration_s:g}, got {self.evaluation_start_s:g}"))
        ts = self.control_period_s
        n_ctrl = self.duration_s / ts  # finite: ts >= 1e-4 s, duration <= 1e6 s
        if abs(n_ctrl - round(n_ctrl)) > 1e-9 * max(1.0, n_ctrl):
            out.append(("duration_s", f"expected a whole number of control periods "
                        f"({ts:g} s), got {self.duration_s:g} s"))
        f, nz = self.faults, self.noise
        if f.outlier_probability > 0 and f.outlier_sigma > 0 and not any(
                max(v) > 0 for v in (nz.position_sigma_m, nz.velocity_sigma_mps,
                                     nz.attitude_sigma_rad, nz.body_rate_sigma_radps)):
            out.append(("faults.outlier_probability", "outliers are multiples of a sensor's "
                        "noise sigma, but every noise sigma is 0: set one under noise"))
        out.extend(_sensor_rate_checks(self))
        mj = self.plant.components.get("mujoco")
        if self.wind.terms and mj is not None and mj.mujoco.wind.terms:
            out.append(("wind.terms", "expected the wind written once: plant.mujoco.wind.terms "
                        "(the MuJoCo plant only) and wind.terms (both plants) are both set"))
        return out


def _whole(x: float) -> bool:
    """x is a whole number >= 1 (to 1e-9 relative); False for inf and NaN (a rate of 1e-308
    Hz gives an infinite number of periods per fix)."""
    return math.isfinite(x) and abs(x - round(x)) <= 1e-9 * max(1.0, abs(x)) and round(x) >= 1


def _sensor_rate_checks(sc: Scenario) -> list[tuple[str, str]]:
    """Sensor rates on the control grid (docs/design.md §13): a whole number of IMU samples
    per control period, a whole number of control periods per position fix."""
    out: list[tuple[str, str]] = []
    ts, sn = sc.control_period_s, sc.sensors
    if sn.imu.enabled and not _whole(ts * sn.imu.rate_hz):
        out.append(("sensors.imu.rate_hz", f"expected a rate giving a whole number of samples "
                    f"per control period ({ts:g} s), got {sn.imu.rate_hz:g} Hz"))
    for name in ("mocap", "gnss", "barometer"):
        src = getattr(sn, name)
        fixes_per_period = src.rate_hz * ts  # 0 for a denormal rate: no whole number either
        if src.enabled and not (fixes_per_period > 0 and _whole(1.0 / fixes_per_period)):
            out.append((f"sensors.{name}.rate_hz", f"expected a rate giving a whole number of "
                        f"control periods ({ts:g} s) per fix, got {src.rate_hz:g} Hz"))
    return out


def resolved_aircraft(sc: Scenario) -> AircraftConfig:
    """The aircraft the plant flies: the nominal one scaled by plant.mass_scale and
    plant.inertia_scale (model mismatch; the controller keeps the nominal values)."""
    p = sc.plant
    if p.mass_scale == 1.0 and p.inertia_scale == (1.0, 1.0, 1.0):
        return sc.aircraft
    ix, iy, iz = (float(i * s) for i, s in zip(sc.aircraft.inertia_kgm2, p.inertia_scale,
                                                strict=True))
    return dataclasses.replace(sc.aircraft, mass_kg=sc.aircraft.mass_kg * p.mass_scale,
                               inertia_kgm2=(ix, iy, iz))
