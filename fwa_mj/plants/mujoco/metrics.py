"""The MuJoCo plant's own metrics: what the wingbeat does to the flight."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.metrics import AXES, finite, tone

if TYPE_CHECKING:
    from fwa_mj.sim import RunResult

__all__ = ["wingbeat"]


def wingbeat(res: RunResult, win: NDArray[np.bool_]) -> dict[str, Any] | None:
    """The fuselage's position and attitude amplitude at the flapping frequency, and, when the
    controller records LESO states (telemetry ``eso_z``), the LESO's gain there
    (|z3| / |true disturbance| at f)."""
    f = res.scenario.aircraft.flap_frequency_hz
    ok = win & np.all(np.isfinite(res.p_W), axis=1)
    if ok.sum() < 16 or f >= 0.5 / res.scenario.control_period_s:
        return None
    t = res.t[ok]
    out: dict[str, Any] = {"frequency_hz": f}
    out["position_amplitude_m"] = {a: finite(abs(tone(t, res.p_W[ok, i], f)))
                                   for i, a in enumerate(AXES)}
    out["attitude_amplitude_rad"] = {n: finite(abs(tone(t, res.euler[ok, i], f)))
                                     for i, n in enumerate(("roll", "pitch", "yaw"))}
    eso_z = res.telemetry.get("eso_z")
    if eso_z is None:
        return out
    eso_ok = ok & np.all(np.isfinite(eso_z[:, :, 2]), axis=1) & np.all(
        np.isfinite(res.disturbance_true), axis=1)
    if eso_ok.sum() >= 16:
        te = res.t[eso_ok]
        gains = {}
        for i, a in enumerate(AXES):
            d = abs(tone(te, res.disturbance_true[eso_ok, i], f))
            z = abs(tone(te, eso_z[eso_ok, i, 2], f))
            gains[a] = finite(z / d) if d > 1e-9 else None
        out["disturbance_amplitude_mps2"] = {
            a: finite(abs(tone(te, res.disturbance_true[eso_ok, i], f)))
            for i, a in enumerate(AXES)}
        out["eso_gain_at_wingbeat"] = gains
    return out
