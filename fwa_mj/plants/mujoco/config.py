"""Settings of the MuJoCo plant: the ``plant.mujoco`` section."""

from __future__ import annotations

from dataclasses import dataclass

from fwa_mj.config import DISTURBANCES
from fwa_mj.schema import choice, flag, integer, num, section, tagged_list, text

#: the shipped model, as scenarios name it (found through fwa_mj.paths: checkout or package)
DEFAULT_MODEL = "models/ornithopter.xml"


@dataclass(frozen=True)
class WindConfig:
    """Wind field read by the MuJoCo plant's aerodynamics (world frame, m/s). Terms summed."""

    terms: tuple[object, ...] = tagged_list("wind velocity terms (m/s)", DISTURBANCES)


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


@dataclass(frozen=True)
class MujocoPlantConfig:
    """The MJCF ornithopter (docs/design.md §9)."""

    model: str = text(DEFAULT_MODEL, "MJCF file: absolute, relative to the scenario's folder, or "
                      "a shipped model (models/...)")
    timestep_s: float = num(0.0005, "physics timestep", "s", lo=0, lo_open=True, hi=0.01)
    integrator: str = choice("RK4", "MuJoCo integrator", ("Euler", "RK4", "implicit",
                                                          "implicitfast"))
    flapping: FlappingConfig = section(FlappingConfig, "wing schedule")
    aero: AeroConfig = section(AeroConfig, "aerodynamics switches and settings")
    wind: WindConfig = section(WindConfig, "wind field")


@dataclass(frozen=True)
class MujocoSettings:
    """The keys the MuJoCo plant owns under ``plant:``."""

    mujoco: MujocoPlantConfig = section(MujocoPlantConfig, "MuJoCo-plant settings")
