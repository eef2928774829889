"""Shared test helpers: one scenario builder taking dotted overrides."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from fwa_mj import Scenario, load_scenario
from fwa_mj.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"

#: the smallest valid scenario: hold the origin for a second
MINIMAL: dict[str, Any] = {"name": "test", "duration_s": 1.0, "evaluation_start_s": 0.0,
                           "reference": {"kind": "step", "target_m": [0.0, 0.0, 0.0]}}


def make_scenario(base: str | Path | Mapping[str, Any] | None = None,
                  overrides: Mapping[str, Any] | None = None, **top: Any) -> Scenario:
    """A validated scenario: `base` is a shipped scenario's name, a file, a mapping, or None
    (:data:`MINIMAL`); `overrides` are dotted keys (``{"plant.kind": "mujoco"}``), `top` plain
    top-level keys (``duration_s=2.0``). Everything goes through the scenario loader, so a
    test builds exactly what a user's file would."""
    ov = {**top, **(overrides or {})}
    if base is None or isinstance(base, Mapping):
        return scenario_from_dict(dict(MINIMAL if base is None else base), "<test>", ov)
    return load_scenario(base, ov)
