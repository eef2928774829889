"""Settings of the reduced plant: the ``plant.reduced`` section."""

from __future__ import annotations

from dataclasses import dataclass

from fwa_mj.schema import integer, section


@dataclass(frozen=True)
class ReducedPlantConfig:
    """The article's 6-DOF rigid body (docs/design.md §3)."""

    substeps: int = integer(10, "RK4 sub-steps per control period", lo=1, hi=10000)


@dataclass(frozen=True)
class ReducedSettings:
    """The keys the reduced plant owns under ``plant:``."""

    reduced: ReducedPlantConfig = section(ReducedPlantConfig, "reduced-plant settings")
