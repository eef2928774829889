"""The LADRC-MPC's own metrics: how well its LESO tracks the total disturbance, and what its
attitude QP cost."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.metrics import AXES, finite
from fwa_mj.registry import MetricDoc

if TYPE_CHECKING:
    from fwa_mj.sim import RunResult

__all__ = ["eso_metrics", "mpc_metrics", "metrics"]


#: the keys eso_metrics writes (a controller with telemetry eso_z has them)
ESO_DOC = (
    MetricDoc("eso", "", "null without LESO states (telemetry eso_z); else how well the "
              "LESO's z3 follows the true total disturbance f = a - b0 U_applied (window)"),
    MetricDoc("eso.z3_rmse_mps2", "m/s^2", "RMS of z3 - f per channel {x, y, z}"),
    MetricDoc("eso.disturbance_rms_mps2", "m/s^2", "RMS of f per channel, for scale"),
)
#: the keys mpc_metrics writes
MPC_DOC = (
    MetricDoc("mpc", "", "null for a controller without an MPC; else its QP solves over the "
              "whole run"),
    MetricDoc("mpc.solves", "", "QPs solved"),
    MetricDoc("mpc.median_solve_us", "us", "median wall time of a solve"),
    MetricDoc("mpc.p99_solve_us", "us", "99th percentile of the solve time"),
    MetricDoc("mpc.max_iter", "", "most solver iterations any solve took"),
    MetricDoc("mpc.fallbacks", "", "periods that fell back on the last plan or held"),
)


def eso_metrics(res: RunResult, win: NDArray[np.bool_]) -> dict[str, Any] | None:
    """RMS error of the LESO's z3 (telemetry ``eso_z``) against the true total disturbance per
    channel, over the window (null when the run has no LESO states there)."""
    eso_z = res.telemetry.get("eso_z")
    if eso_z is None:
        return None
    ok = win & np.all(np.isfinite(eso_z[:, :, 2]), axis=1) & np.all(
        np.isfinite(res.disturbance_true), axis=1)
    if not ok.any():
        return None
    de = eso_z[ok, :, 2] - res.disturbance_true[ok]
    return {
        "z3_rmse_mps2": {a: finite(np.sqrt(np.mean(de[:, i] ** 2))) for i, a in enumerate(AXES)},
        "disturbance_rms_mps2": {a: finite(np.sqrt(np.mean(res.disturbance_true[ok, i] ** 2)))
                                 for i, a in enumerate(AXES)},
    }


def mpc_metrics(res: RunResult) -> dict[str, Any] | None:
    """Solves, solve time (median, p99, µs), the most iterations and the fallbacks."""
    solve_s = res.telemetry.get("mpc_solve_s")
    if solve_s is None:
        return None
    solved = np.isfinite(solve_s)
    if not solved.any():
        return None
    us = solve_s[solved] * 1e6
    return {"solves": int(solved.sum()), "median_solve_us": finite(np.median(us)),
            "p99_solve_us": finite(np.percentile(us, 99)),
            "max_iter": int(res.telemetry["mpc_iterations"].max()),
            "fallbacks": int(res.telemetry["mpc_fallback"].sum())}


def metrics(res: RunResult, win: NDArray[np.bool_]) -> dict[str, Any]:
    return {"eso": eso_metrics(res, win), "mpc": mpc_metrics(res)}
