"""The ``estimation`` metrics of an estimator other than truth (docs/design.md §13): how far the
estimate the controller flew on was from the truth, beside the tracking error; for the Kalman
filter also its normalised innovations (NIS)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.metrics import finite
from fwa_mj.registry import MetricDoc
from fwa_mj.rotations import wrap_angle

Array = NDArray[np.float64]

__all__ = ["metrics", "nis_summary"]


def _rms(x: Array) -> float | None:
    x = x[np.all(np.isfinite(x), axis=1)] if x.ndim == 2 else x[np.isfinite(x)]
    if x.shape[0] == 0:
        return None
    v = float(np.sqrt(np.mean(np.sum(x * x, axis=1)) if x.ndim == 2 else np.mean(x * x)))
    return v if math.isfinite(v) else None


def nis_summary(whitened: Array) -> dict[str, Any]:
    """(m, dof) whitened innovations -> mean NIS (dof expected), its 95 % band for m fixes,
    and the lag-1 autocorrelation of the whitened innovations (0 expected; |r| < 2/sqrt(m)
    at 95 %)."""
    m, dof = whitened.shape
    nis = np.sum(whitened * whitened, axis=1)
    # mean of m chi^2(dof) / m: normal approximation of its 95 % band
    half = 1.96 * math.sqrt(2.0 * dof / m)
    w = whitened - whitened.mean(axis=0)
    r1 = float(np.sum(w[1:] * w[:-1]) / np.sum(w * w)) if m > 2 else None
    return {"fixes": int(m), "dof": int(dof), "mean_nis": finite(np.mean(nis)),
            "band_95": [dof - half, dof + half],
            "lag1_autocorrelation": finite(r1), "lag1_band_95": 2.0 / math.sqrt(m)}


#: the keys metrics() writes (docs/reference/metrics.md; docs/design.md §13)
ESTIMATION_DOC = (
    MetricDoc("estimation", "", "how far what the controller flew on was from the truth "
              "(window; estimators other than truth)"),
    MetricDoc("estimation.position_rmse_m", "m", "RMS of |estimate - true position|"),
    MetricDoc("estimation.velocity_rmse_mps", "m/s", "RMS of |estimate - true velocity|"),
    MetricDoc("estimation.attitude_rmse_rad", "rad", "RMS attitude error {roll, pitch, yaw}"),
    MetricDoc("estimation.attitude_mean_error_rad", "rad", "mean attitude error (a bias)"),
    MetricDoc("estimation.body_rate_rmse_radps", "rad/s", "RMS of |estimate - true body "
              "rates|"),
    MetricDoc("estimation.nis", "", "per position source {mocap, gnss, barometer}: fixes, "
              "dof, mean_nis (dof when consistent) with its band_95, lag1_autocorrelation "
              "(0 when white) with its lag1_band_95 (kf)"),
    MetricDoc("estimation.fixes_dropped", "", "position fixes the KF dropped (kf)"),
)


def metrics(res: Any, window: NDArray[np.bool_]) -> dict[str, Any]:
    """{'estimation': {...}}: RMS errors of the estimate (position m, velocity m/s, roll /
    pitch / yaw rad, body rates rad/s) over the metrics window, and the KF's NIS."""
    w = window
    p_err = (res.meas_p - res.p_W)[w]
    v_hat = res.extra.get("meas_v_W")
    v_err = (v_hat - res.v_W)[w] if v_hat is not None else np.zeros((0, 3))
    e_err = wrap_angle(res.meas_euler - res.euler)[w]
    r_err = (res.meas_omega - res.omega_B)[w]
    out: dict[str, Any] = {
        "position_rmse_m": _rms(p_err),
        "velocity_rmse_mps": _rms(v_err),
        "attitude_rmse_rad": {name: _rms(e_err[:, i]) for i, name in
                              enumerate(("roll", "pitch", "yaw"))},
        "attitude_mean_error_rad": {name: (finite(np.mean(e_err[:, i])) if e_err.shape[0]
                                           else None)
                                    for i, name in enumerate(("roll", "pitch", "yaw"))},
        "body_rate_rmse_radps": _rms(r_err),
    }
    white = res.extra.get("kf_whitened")
    if white is not None:  # fixes taken inside the metrics window
        t0 = res.scenario.evaluation_start_s
        out["nis"] = {src: nis_summary(wh[ts >= t0]) for src, (ts, wh) in white.items()
                      if np.count_nonzero(ts >= t0) > 2}
        out["fixes_dropped"] = int(res.extra.get("kf_dropped", 0))
    return {"estimation": out}
