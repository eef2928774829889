"""fwa-mj: a MuJoCo validation rig for flapping-wing aircraft flight controllers.

Python API (the CLI is a thin layer over it)::

    from fwa_mj import load_scenario, simulate, compute_metrics
    sc = load_scenario("scenarios/paper_spiral_disturbed.yaml", {"controller.kind": "pid"})
    res = simulate(sc)                     # RunResult: histories + status
    print(res.status, compute_metrics(res)["position_rmse_m"])
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

__all__ = ["__version__", "Scenario", "load_scenario", "simulate", "RunResult", "ExitStatus",
           "compute_metrics", "ConfigError"]

# The API is imported on first use (PEP 562), so that `import fwa_mj.cli` is quick: the
# command line installs its SIGINT/SIGTERM handling before the heavy imports (numpy, scipy,
# MuJoCo), and a signal during them ends the command with exit 130 (docs/design.md, "Outputs").
_EXPORTS = {"Scenario": "fwa_mj.config", "compute_metrics": "fwa_mj.metrics",
            "ConfigError": "fwa_mj.scenario", "load_scenario": "fwa_mj.scenario",
            "ExitStatus": "fwa_mj.sim", "RunResult": "fwa_mj.sim", "simulate": "fwa_mj.sim"}

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.metrics import compute_metrics
    from fwa_mj.scenario import ConfigError, load_scenario
    from fwa_mj.sim import ExitStatus, RunResult, simulate


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'fwa_mj' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
