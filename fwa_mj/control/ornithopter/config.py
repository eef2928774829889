"""Settings of the ornithopter autopilot: the ``controller.tecs`` section
(docs/autopilot.md says what each loop does and how its gains follow from the airframe).

Every loop is set by a time constant or a natural frequency, never by a raw gain: the gains are
computed from them and from the aircraft's aerodynamic database at the flight condition, so a
user who changes the aircraft keeps the same closed-loop speeds.
"""

from __future__ import annotations

from dataclasses import dataclass

from fwa_mj.schema import flag, num, section


@dataclass(frozen=True)
class GuidanceConfig:
    """Path following: the reference path to a bank, a climb rate and an airspeed."""

    cross_track_radps: float = num(0.8, "natural frequency of the cross-track loop (lateral "
                                   "acceleration from the cross-track error and its rate)",
                                   "rad/s", lo=0, lo_open=True, hi=10)
    cross_track_damping: float = num(0.75, "damping ratio of the cross-track loop", lo=0.1,
                                     hi=3)
    along_track_s: float = num(1.0, "time constant of the along-track loop (the airspeed "
                               "command leads the reference by along-track error / this)",
                               "s", lo=0.05, hi=60)
    altitude_s: float = num(1.25, "time constant of the altitude loop (climb rate command = "
                            "reference climb + altitude error / this)", "s", lo=0.05, hi=60)
    max_bank_deg: float = num(35.0, "largest bank the guidance commands", "deg", lo=1, hi=80)
    max_climb_mps: float = num(1.0, "largest climb or sink rate the guidance commands", "m/s",
                               lo=0, lo_open=True, hi=20)
    max_airspeed_offset_mps: float = num(0.7, "largest airspeed the along-track loop adds to "
                                         "or takes from the reference's", "m/s", lo=0, hi=10)
    max_vertical_accel_mps2: float = num(1.5, "the altitude reference is shaped by a tracking "
                                         "differentiator (article Eq. 15) with this "
                                         "acceleration bound, so a step becomes a flyable "
                                         "climb", "m/s^2", lo=0, lo_open=True, hi=50)


@dataclass(frozen=True)
class EnergyConfig:
    """Total-energy control (TECS): flap frequency for the total energy rate, pitch for the
    balance between height and speed."""

    speed_s: float = num(0.67, "time constant of the airspeed loop (acceleration command = "
                         "airspeed error / this)", "s", lo=0.05, hi=60)
    total_gain: float = num(1.0, "proportional gain of the total-energy-rate loop (share of "
                            "the weight of thrust per unit of flight-path-angle error)",
                            lo=0, hi=20)
    total_integral_radps: float = num(0.5, "integral corner of the total-energy loop",
                                      "rad/s", lo=0, hi=20)
    balance_gain: float = num(0.5, "proportional gain of the energy-balance loop (rad of pitch "
                              "per rad of balance error)", lo=0, hi=20)
    balance_integral_radps: float = num(0.4, "integral corner of the energy-balance loop",
                                        "rad/s", lo=0, hi=20)
    integrator_limit: float = num(0.3, "bound of each energy integrator (rad of flight-path "
                                  "angle equivalent)", lo=0, hi=2)
    elevator_headroom: float = num(0.8, "share of the elevator's range a steady trim may "
                                   "use (the amplitude flown grows from the least-power one "
                                   "until its trim keeps within it; the rest pitches)", lo=0.1,
                                   hi=1)
    climb_headroom: float = num(0.85, "share of the frequency range a steady climb may use "
                                "(the guidance climbs no steeper than the database's trim "
                                "allows within it; the rest regulates)", lo=0.1, hi=1)
    amplitude_deg: float | None = num(None, "symmetric stroke amplitude flown; null: the "
                                      "least-power trim's at the commanded airspeed",
                                      "deg", lo=0, lo_open=True, hi=80, nullable=True)


@dataclass(frozen=True)
class PitchConfig:
    """Pitch by elevator, the drive's pitching moment fed forward from the map."""

    natural_radps: float = num(6.0, "natural frequency of the pitch loop", "rad/s", lo=0,
                               lo_open=True, hi=100)
    damping: float = num(0.8, "damping ratio of the pitch loop", lo=0.05, hi=5)
    integral_ratio: float = num(0.15, "integral corner as a fraction of the natural frequency "
                                "(the map's elevator feed forward usually suffices)", lo=0,
                                hi=2)
    min_deg: float = num(-20.0, "lowest nose-up pitch commanded", "deg", lo=-90, hi=0)
    max_deg: float = num(25.0, "highest nose-up pitch commanded", "deg", lo=0, hi=90)


@dataclass(frozen=True)
class LateralConfig:
    """Bank by differential amplitude, rudder for coordination and yaw damping; the two moments
    allocated together through the map (the amplitude difference also yaws)."""

    bank_radps: float = num(4.0, "bandwidth of the bank loop (the airframe's own roll damping "
                            "is its rate term)", "rad/s", lo=0, lo_open=True, hi=50)
    bank_integral_ratio: float = num(0.15, "integral corner of the bank loop as a fraction of "
                                     "its bandwidth (what the map's rate moments miss)", lo=0,
                                     hi=2)
    sideslip_gain: float = num(0.3, "yaw moment per rad of sideslip error", "N m/rad", lo=0,
                               hi=10)
    sideslip_integral_radps: float = num(1.0, "integral corner of the sideslip loop", "rad/s",
                                         lo=0, hi=50)
    yaw_rate_gain: float = num(0.1, "yaw moment per rad/s of yaw-rate error", "N m s/rad",
                               lo=0, hi=10)
    rudder_share: float = num(0.6, "share of the rudder's range a steady turn may use; a turn "
                              "that needs more flies the sideslip whose moments supply the "
                              "rest (a rudder-limited turn)", lo=0.05, hi=1)
    max_sideslip_deg: float = num(8.0, "largest sideslip a rudder-limited turn flies", "deg",
                                  lo=0, hi=30)
    max_difference_deg: float = num(15.0, "largest half-difference of the amplitudes",
                                    "deg", lo=0, lo_open=True, hi=40)


@dataclass(frozen=True)
class LadrcOptionConfig:
    """The article's idea where it fits this aircraft: an extended state observer per channel
    (energy, pitch, bank) estimates the total disturbance of each loop's model and the law
    cancels it (article Eqs. 16-17), in place of the integrators."""

    enabled: bool = flag(False, "run the energy, pitch and bank loops as LADRC")
    energy_w0_radps: float = num(4.0, "observer bandwidth of the energy channel", "rad/s",
                                 lo=0, lo_open=True, hi=200)
    pitch_w0_radps: float = num(20.0, "observer bandwidth of the pitch channel", "rad/s", lo=0,
                                lo_open=True, hi=200)
    bank_w0_radps: float = num(15.0, "observer bandwidth of the bank channel", "rad/s", lo=0,
                               lo_open=True, hi=200)


@dataclass(frozen=True)
class BeatConfig:
    """Measurements per wingbeat: what the slow loops see."""

    average: bool = flag(True, "average the readings over the last wingbeat (moving mean over "
                         "1 / f at the drive's frequency) before the loops see them")
    lead: bool = flag(True, "add the averaged rate times half a beat to position and attitude "
                      "(the moving mean lags a ramp by half its window)")


@dataclass(frozen=True)
class TecsConfig:
    """The ornithopter autopilot (docs/autopilot.md)."""

    guidance: GuidanceConfig = section(GuidanceConfig, "path following")
    energy: EnergyConfig = section(EnergyConfig, "total-energy control")
    pitch: PitchConfig = section(PitchConfig, "pitch by elevator")
    lateral: LateralConfig = section(LateralConfig, "bank and yaw")
    ladrc: LadrcOptionConfig = section(LadrcOptionConfig, "LADRC option")
    beat: BeatConfig = section(BeatConfig, "per-wingbeat measurements")


@dataclass(frozen=True)
class TecsSettings:
    """The keys the ornithopter autopilot owns under ``controller:``."""

    tecs: TecsConfig = section(TecsConfig, "ornithopter autopilot")
