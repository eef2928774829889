"""Settings of the MuJoCo plant: the ``plant.mujoco`` section."""

from __future__ import annotations

from dataclasses import dataclass

from fwa_mj.config import WIND_TERMS
from fwa_mj.schema import choice, flag, integer, num, section, tagged_list, text, vec

#: the shipped model, as scenarios name it (found through fwa_mj.paths: checkout or package)
DEFAULT_MODEL = "models/ornithopter.xml"


@dataclass(frozen=True)
class WindConfig:
    """Wind field read by the MuJoCo plant's aerodynamics (world frame, m/s). Terms summed."""

    terms: tuple[object, ...] = tagged_list("wind velocity terms (m/s)", WIND_TERMS)


@dataclass(frozen=True)
class FlappingConfig:
    """Flapping schedule phi_w(t) = amplitude sin(2 pi f t) + bias (f from aircraft)."""

    amplitude_deg: float = num(30.0, "stroke amplitude A", "deg", lo=0, hi=80)
    bias_deg: float = num(5.0, "stroke bias (dihedral) about the body x axis", "deg",
                          lo=-45, hi=45)
    pitch_down_deg: float = num(0.0, "wing pitch on the downstroke (flat)", "deg", lo=-90, hi=90)
    pitch_up_deg: float = num(45.0, "wing pitch on the upstroke (feathered)", "deg",
                              lo=-90, hi=90)
    hold: bool = flag(False, "hold the wings at mid-stroke (no flapping)")


@dataclass(frozen=True)
class AeroConfig:
    """Article Eqs. 4-7 aerodynamics on the MuJoCo plant (docs/design.md §9)."""

    wings: bool = flag(True, "blade-element wing forces (Eq. 4)")
    fuselage: bool = flag(True, "fuselage drag (Eq. 5)")
    tail: bool = flag(True, "tail lift (Eq. 6)")
    strips: int = integer(10, "spanwise blade-element strips per wing", lo=1, hi=200)
    coefficients: str = choice("flat_plate", "C_L(alpha), C_D(alpha) set",
                               ("flat_plate", "dickinson1999", "wang2004"))
    backend: str = choice("auto", "aerodynamics kernel: numba if installed, else numpy",
                          ("auto", "numba", "numpy"))
    center_of_pressure: str = choice("moving", "where a wing strip's force acts: moving, "
                                     "travelling along the chord with the angle of attack "
                                     "(x_cp/c = 0.05 + 0.82 a/pi, Whitney & Wood 2010); "
                                     "quarter_chord, fixed (docs/design.md §9)",
                                     ("moving", "quarter_chord"))


@dataclass(frozen=True)
class FlapDriveConfig:
    """The flap drive of ``actuation: flapping`` (docs/design.md §12): one frequency for both
    wings, an amplitude per side, the wing angle ``bias + A_s sin(phase)`` with
    ``phase' = 2 pi f`` integrated every physics step (a frequency change never makes a wing
    jump). The upstroke feathering and the stroke bias are those of ``plant.mujoco.flapping``."""

    frequency_range_hz: tuple[float, float] = vec((3.0, 9.0), "commandable flapping frequency "
                                                  "(min, max)", "Hz", size=2, lo=0.5, hi=20,
                                                  broadcast=False)
    frequency_tau_s: float = num(0.15, "first-order slew time constant of the frequency (a "
                                 "motor spinning up)", "s", lo=0, lo_open=True, hi=5)
    amplitude_range_deg: tuple[float, float] = vec((5.0, 60.0), "commandable stroke amplitude "
                                                   "per side (min, max)", "deg", size=2, lo=0,
                                                   hi=80, broadcast=False)
    amplitude_tau_s: float = num(0.18, "first-order time constant of an amplitude change "
                                 "(about one beat at 5.5 Hz)", "s", lo=0, lo_open=True, hi=5)
    torque_limit_Nm: float = num(6.0, "drive torque limit per flapping hinge (the flap servo's "
                                 "forcerange; a geared brushless drive)", "N m", lo=0,
                                 lo_open=True, hi=100)


@dataclass(frozen=True)
class TailConfig:
    """Elevator and rudder of ``actuation: flapping`` (docs/design.md §12): all-moving surfaces on
    position servos. Positive elevator: leading edge up (nose-down moment, M_y > 0, in forward
    flight); positive rudder: leading edge right (nose-left moment, M_z > 0)."""

    range_deg: float = num(30.0, "deflection limit of both surfaces (+-)", "deg", lo=0,
                           lo_open=True, hi=60)
    rate_degps: float = num(300.0, "servo slew-rate limit (a hobby servo: about 0.2 s per "
                            "60 deg)", "deg/s", lo=0, lo_open=True, hi=5000)


#: the fastest airspeed the plant's tools take (the wrench map's grid, trim's --speed): a
#: flapping aircraft of this size flies well below it
MAX_AIRSPEED_MPS = 40.0


@dataclass(frozen=True)
class AllocationConfig:
    """The control allocator of ``actuation: flapping`` (docs/design.md §12,
    :mod:`fwa_mj.plants.flapping`): the cycle-averaged wrench map built by a virtual wind
    tunnel."""

    max_airspeed_mps: float = num(8.0, "largest airspeed of the map's grid", "m/s", lo=0,
                                  lo_open=True, hi=MAX_AIRSPEED_MPS)
    airspeed_points: int = integer(5, "airspeeds in the map's grid (0 to max)", lo=2, hi=64)
    alpha_range_deg: tuple[float, float] = vec((-15.0, 22.5), "angle-of-attack range of the "
                                               "map's grid (min, max; the trim's bounds)",
                                               "deg", size=2, lo=-60, hi=60, broadcast=False)
    alpha_points: int = integer(6, "angles of attack in the map's grid", lo=2, hi=64)
    sideslip_max_deg: float = num(20.0, "largest sideslip of the map's grid (it spans +-)",
                                  "deg", lo=0, lo_open=True, hi=60)
    sideslip_points: int = integer(3, "sideslips in the map's grid (odd: zero is a node; the "
                                   "wind tunnel runs the half >= 0, the mirror gives the "
                                   "rest)", lo=1, hi=63)
    frequency_points: int = integer(5, "frequencies in the map's grid", lo=2, hi=32)
    amplitude_points: int = integer(8, "amplitudes in the map's grid", lo=2, hi=32)
    deflection_points: int = integer(7, "tail deflections in the map's grid", lo=3, hi=64)
    rate_frequency_points: int = integer(3, "frequencies of the body-rate derivatives' grid",
                                         lo=1, hi=32)
    rate_amplitude_points: int = integer(3, "amplitudes of the body-rate derivatives' grid",
                                         lo=1, hi=32)
    build_workers: int | None = integer(None, "worker processes of the map's build; null: "
                                        "every CPU this process may use", lo=1, hi=256,
                                        nullable=True)
    regularisation_null: float = num(0.3, "weight of the allocator's pull toward the last "
                                     "command along its near-null (frequency, amplitude) "
                                     "direction, per unit of the normalised settings "
                                     "(docs/aero_database.md, \"The allocator\"); 0: off", lo=0,
                                     hi=1e6)
    coefficients: str | None = text(None, "wing coefficient set the map is built with; null: the "
                                    "plant's own (another set: allocation model mismatch)",
                                    nullable=True)
    cache_dir: str | None = text(None, "where built maps are cached; null: the user cache "
                                 "(~/.cache/fwa-mj/wrench_maps or $FWA_MJ_CACHE)", nullable=True)
    body_rates: bool = flag(False, "count the aerodynamic wrench of the body's rotation (the "
                            "map's body-rate derivatives, measured in the wind tunnel) in "
                            "each period's allocation and in the delivered wrench; off: it "
                            "cancels the airframe's own rate damping, and the shipped turn "
                            "then diverges (docs/design.md §12)")


@dataclass(frozen=True)
class MujocoPlantConfig:
    """The MJCF ornithopter (docs/design.md §9)."""

    model: str = text(DEFAULT_MODEL, "MJCF file: absolute, relative to the scenario's folder, or "
                      "a shipped model (models/...)")
    # null: the cheapest setting within 1 % (and 0.5 mm) of a 0.125 ms reference on every
    # converging shipped MuJoCo scenario, by how the inputs enter a step (physics_step):
    # docs/timestep_study.md (tools/timestep_study.py)
    timestep_s: float | None = num(None, "physics timestep; null: 1 ms when the inputs are "
                                   "coupled per RK4 stage (coupling), else 0.25 ms "
                                   "(docs/timestep_study.md)", "s", lo=0, lo_open=True,
                                   hi=0.01, nullable=True)
    integrator: str = choice("RK4", "MuJoCo integrator", ("Euler", "RK4", "implicit",
                                                          "implicitfast"))
    coupling: str = choice("auto", "when the aerodynamics, the disturbance and the wing and "
                           "tail servo targets enter a physics step: stage, at each of RK4's "
                           "four stages; step, once per step, held over it; auto: stage with "
                           "RK4, else step (docs/design.md §9)", ("auto", "stage", "step"))
    flapping: FlappingConfig = section(FlappingConfig, "wing schedule")
    aero: AeroConfig = section(AeroConfig, "aerodynamics switches and settings")
    wind: WindConfig = section(WindConfig, "wind field")
    actuation: str = choice("wrench", "wrench: the controller's body wrench through six ideal "
                            "motors at the com (the article's assumption); flapping: no motors, "
                            "the flap drive and the tail through the control allocator "
                            "(docs/design.md §12)", ("wrench", "flapping"))
    flapping_drive: FlapDriveConfig = section(FlapDriveConfig, "flap drive (actuation: flapping)")
    tail: TailConfig = section(TailConfig, "elevator and rudder (actuation: flapping)")
    allocation: AllocationConfig = section(AllocationConfig,
                                           "control allocator (actuation: flapping)")


@dataclass(frozen=True)
class MujocoSettings:
    """The keys the MuJoCo plant owns under ``plant:``."""

    mujoco: MujocoPlantConfig = section(MujocoPlantConfig, "MuJoCo-plant settings")


#: the default physics step (``timestep_s: null``) when the inputs are coupled per RK4 stage,
#: and when they are held over a step: the timestep study's choices (docs/timestep_study.md)
STEP_STAGE_COUPLED_S = 0.001
STEP_HELD_S = 0.00025


def stage_coupled(cfg: MujocoPlantConfig) -> bool:
    """Whether the plant evaluates its inputs at every RK4 stage (``coupling``; built for RK4,
    :mod:`fwa_mj.plants.mujoco.stepping.evaluate`)."""
    return cfg.coupling != "step" and cfg.integrator == "RK4"


def physics_step(cfg: MujocoPlantConfig) -> float:
    """The physics step the plant flies: ``timestep_s``, or its default by the coupling."""
    if cfg.timestep_s is not None:
        return float(cfg.timestep_s)
    return STEP_STAGE_COUPLED_S if stage_coupled(cfg) else STEP_HELD_S
