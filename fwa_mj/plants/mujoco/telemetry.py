"""The MuJoCo plant's telemetry (docs/design.md §9): per control period, the bodies' poses and
the wing angles at the period's start, the aerodynamic wrench per part and the wind of its
first physics step, kept by :meth:`fwa_mj.plants.mujoco.plant.MujocoPlant.log_step` and read
back by its ``history``."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.plants.mujoco import aero
from fwa_mj.plants.mujoco.model.check import BODIES, SERVO_JOINTS

Array = NDArray[np.float64]

__all__ = ["Telemetry"]


class Telemetry:
    """The period's snapshot and its rows (grown as the run goes)."""

    def __init__(self) -> None:
        self.pose = np.zeros((len(BODIES), 7))
        self.angles = np.zeros(4)
        self.aero = np.zeros((len(aero.PART_NAMES), 6))
        self.wind = np.zeros(3)
        self._rows = {"pose": np.zeros((1024, len(BODIES), 7)), "angles": np.zeros((1024, 4)),
                      "aero": np.zeros((1024, len(aero.PART_NAMES), 6)),
                      "wind": np.zeros((1024, 3))}

    def keep(self, k: int) -> None:
        """Row k: the snapshot of the period just flown."""
        rows = self._rows
        if k >= rows["pose"].shape[0]:
            n = max(2 * rows["pose"].shape[0], k + 1)
            for key, a in rows.items():
                rows[key] = np.resize(a, (n,) + a.shape[1:])
        rows["pose"][k] = self.pose
        rows["angles"][k] = self.angles
        rows["aero"][k] = self.aero
        rows["wind"][k] = self.wind

    def history(self, n: int, bodies: Any, with_wind: bool) -> dict[str, Any]:
        """The first n rows (see MujocoPlant.history); bodies: the body names in row order."""
        rows = self._rows
        n = min(n, rows["pose"].shape[0])
        out: dict[str, Any] = {"wind_W": rows["wind"][:n].copy()} if with_wind else {}
        out["body_poses"] = {name: rows["pose"][:n, i].copy() for i, name in enumerate(bodies)}
        out["wing_angles"] = {name: rows["angles"][:n, i].copy()
                              for i, name in enumerate(SERVO_JOINTS)}
        out["aero_wrench_W"] = {name: rows["aero"][:n, i].copy()
                                for i, name in enumerate(aero.PART_NAMES)}
        return out
