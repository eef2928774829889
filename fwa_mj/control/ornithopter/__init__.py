"""The ornithopter autopilot as a component (``controller.kind: ornithopter_tecs``;
docs/autopilot.md): total-energy control on the flap frequency and the pitch, lateral path
following to a bank, bank by differential amplitude and rudder, the aircraft's aerodynamic
database fed forward. It commands the flapping actuation's settings directly (controller
output ``flapping``), so it flies the MuJoCo plant in ``plant.mujoco.actuation: flapping``
only; the loader refuses it anywhere else before anything flies.

Telemetry per control period (beat means): ``airspeed_mps``, ``alpha_rad``, ``beta_rad``,
``gamma_rad`` (the air data it flies on), ``airspeed_cmd_mps``, ``along_track_m``,
``cross_track_m`` (guidance), ``beta_cmd_rad`` (the sideslip a rudder-limited turn flies) and
``alpha_trim_rad`` (the database's trim angle of attack).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from fwa_mj.control.ornithopter.config import TecsConfig, TecsSettings
from fwa_mj.registry import ControllerComponent, Telemetry, register_controller

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.control.base import ControllerContext
    from fwa_mj.control.ornithopter.controller import OrnithopterTecs

__all__ = ["TecsConfig", "TecsSettings", "TELEMETRY", "OUTPUT", "build"]

#: the actuator set the autopilot commands (fwa_mj/plants/flapping/settings.py)
OUTPUT = "flapping"

TELEMETRY = (
    Telemetry("airspeed_mps", unit="m/s", doc="beat-mean airspeed the autopilot flies on"),
    Telemetry("alpha_rad", unit="rad", doc="beat-mean angle of attack"),
    Telemetry("beta_rad", unit="rad", doc="beat-mean sideslip (air from the left positive)"),
    Telemetry("gamma_rad", unit="rad", doc="beat-mean air-path climb angle"),
    Telemetry("airspeed_cmd_mps", unit="m/s", doc="airspeed the guidance commands"),
    Telemetry("along_track_m", unit="m", doc="along-track error (ahead of the reference +)"),
    Telemetry("cross_track_m", unit="m", doc="cross-track error (right of the path +)"),
    Telemetry("beta_cmd_rad", unit="rad", doc="sideslip a rudder-limited turn flies"),
    Telemetry("alpha_trim_rad", unit="rad", doc="the database's trim angle of attack"),
)


def build(sc: Scenario, ctx: ControllerContext) -> OrnithopterTecs:
    from fwa_mj.control.ornithopter.controller import ActuatorLimits, OrnithopterTecs

    acts, aero = ctx.actuators, ctx.aero_database
    if acts is None or aero is None or ctx.output != OUTPUT:
        raise ValueError(f"the ornithopter autopilot commands the actuator set {OUTPUT!r} "
                         f"and needs the plant's aerodynamic database; this plant gives "
                         f"output {ctx.output!r}")
    by_name = {a.name: a for a in acts.actuators}
    return OrnithopterTecs(
        sc.controller.tecs, aero, ActuatorLimits(acts.lower, acts.upper),
        mass_kg=ctx.mass_kg, gravity_mps2=ctx.gravity_mps2, inertia_kgm2=ctx.inertia_kgm2,
        ts=ctx.control_period_s,
        frequency_tau_s=by_name["frequency"].time_constant_s or 0.0,
        amplitude_tau_s=by_name["amplitude_left"].time_constant_s or 0.0,
        initial=acts.initial)


register_controller(ControllerComponent(
    name="ornithopter_tecs",
    doc="an ornithopter autopilot: total-energy control on flap frequency and pitch, bank by "
        "differential amplitude, rudder for coordination, the aerodynamic database fed forward",
    settings=TecsSettings, build=build, telemetry=TELEMETRY,
    output=lambda sc: OUTPUT, output_key="controller.kind"))
