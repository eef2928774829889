"""fwa-mj: a MuJoCo validation rig for flapping-wing aircraft flight controllers.

Python API (the CLI is a thin layer over it)::

    from fwa_mj import load_scenario, simulate, compute_metrics
    sc = load_scenario("scenarios/paper_spiral_disturbed.yaml", {"controller.kind": "pid"})
    res = simulate(sc)                     # RunResult: histories + status
    print(res.status, compute_metrics(res)["position_rmse_m"])
"""

from __future__ import annotations

__version__ = "0.1.0"

from fwa_mj.config import Scenario  # noqa: E402
from fwa_mj.metrics import compute_metrics  # noqa: E402
from fwa_mj.scenario import ConfigError, load_scenario  # noqa: E402
from fwa_mj.sim import ExitStatus, RunResult, simulate  # noqa: E402

__all__ = ["__version__", "Scenario", "load_scenario", "simulate", "RunResult", "ExitStatus",
           "compute_metrics", "ConfigError"]
