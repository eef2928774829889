"""Finding and checking the MJCF file a scenario names (no MuJoCo import at module level)."""

from __future__ import annotations

from pathlib import Path

from fwa_mj.paths import data_root

__all__ = ["model_file"]


def model_file(model: str | Path, scenario_dir: Path | None = None) -> Path:
    """The MJCF file a scenario's ``plant.mujoco.model`` names: an absolute path as it is;
    a relative one in the scenario's folder, else among the shipped files (``models/...``),
    else in the working directory. The loader makes scenario- and cwd-relative paths absolute
    (:func:`fwa_mj.plants.mujoco.resolve`), so the file checked, flown and hashed is one file."""
    p = Path(model)
    if p.is_absolute():
        return p
    bases = ([scenario_dir] if scenario_dir is not None else []) + [data_root(), Path.cwd()]
    for base in bases:
        if (base / p).exists():
            return base / p
    return data_root() / p
