"""Where the shipped models and scenarios live: one helper for the checkout and the wheel.

In a checkout (and an editable install) they are the repository's top-level ``models/`` and
``scenarios/`` folders. A wheel carries the same folders inside the package, as
``fwa_mj/_data/models`` and ``fwa_mj/_data/scenarios`` (mapped by pyproject.toml), so that
``pip install .`` followed by ``fwa-mj run`` works from any directory.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

__all__ = ["data_root", "data_path", "models_dir", "scenarios_dir", "repo_root"]

_PACKAGE = Path(__file__).resolve().parent
_CHECKOUT = _PACKAGE.parent


def repo_root() -> Path | None:
    """The checkout this package runs from, if it runs from one (git commit, tools)."""
    return _CHECKOUT if (_CHECKOUT / "pyproject.toml").is_file() else None


def data_root() -> Path:
    """The folder holding ``models/`` and ``scenarios/``: the wheel's packaged copy when it is
    there, else the checkout."""
    packaged = Path(str(importlib.resources.files("fwa_mj"))) / "_data"
    if (packaged / "models").is_dir():
        return packaged
    return _CHECKOUT


def data_path(relative: str | Path) -> Path:
    """A shipped file by its repository-relative name, e.g. ``models/ornithopter.xml``."""
    return data_root() / relative


def models_dir() -> Path:
    return data_root() / "models"


def scenarios_dir() -> Path:
    return data_root() / "scenarios"
