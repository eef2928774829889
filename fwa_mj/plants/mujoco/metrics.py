"""The MuJoCo plant's own metrics: what the wingbeat does to the flight."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.config import HelixRef
from fwa_mj.metrics import AXES, SATURATION_TOL, finite, tone
from fwa_mj.plants.flapping.settings import SETTINGS
from fwa_mj.plants.mujoco.model.check import MOTORS, TAIL_SURFACES
from fwa_mj.registry import MetricDoc
from fwa_mj.rotations import vector_to_body, wrap_angle

if TYPE_CHECKING:
    from fwa_mj.sim import RunResult

Array = NDArray[np.float64]

__all__ = ["wingbeat", "tracking_error_amplitudes", "actuation", "bank", "flight",
           "control_saturation", "air_data", "ACTUATORS", "WRENCH_AXES", "DRIVE_HINGES",
           "BANK_LATE_S", "FLIGHT_METRICS"]


def tracking_error_amplitudes(res: RunResult, ok: NDArray[np.bool_],
                              f: float) -> dict[str, dict[str, float | None]]:
    """Amplitudes at f (Hz) of the position tracking error p_W - p_ref (m, per axis) and of the
    attitude error euler - euler_ref (rad), over the periods ok.

    From the error, not the state: a tone fitted to the position itself over a window of a
    climb at v_z picks up the ramp's own projection on sin(2 pi f t), about 2 v_z / omega for a
    whole number of beats (docs/design.md §9), and a turn's heading ramp does the same to yaw."""
    t = res.t[ok]
    e_p = res.p_W[ok] - res.p_ref[ok]
    e_a = wrap_angle(res.euler[ok] - res.euler_ref[ok])
    return {"position_amplitude_m": {a: finite(abs(tone(t, e_p[:, i], f)))
                                     for i, a in enumerate(AXES)},
            "attitude_amplitude_rad": {n: finite(abs(tone(t, e_a[:, i], f)))
                                       for i, n in enumerate(("roll", "pitch", "yaw"))}}


def wingbeat(res: RunResult, win: NDArray[np.bool_]) -> dict[str, Any] | None:
    """The amplitude of the position and attitude tracking errors at the flapping frequency
    (:func:`tracking_error_amplitudes`), and, when the controller records LESO states (telemetry
    ``eso_z``), the LESO's gain there (|z3| / |true disturbance| at f)."""
    f = res.scenario.aircraft.flap_frequency_hz
    ok = (win & np.all(np.isfinite(res.p_W), axis=1) & np.all(np.isfinite(res.p_ref), axis=1)
          & np.all(np.isfinite(res.euler_ref), axis=1))
    if ok.sum() < 16 or f >= 0.5 / res.scenario.control_period_s:
        return None
    out: dict[str, Any] = {"frequency_hz": f, **tracking_error_amplitudes(res, ok, f)}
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


#: every actuator either actuation mode has, in this order: the six motors (``wrench``), then
#: the flap drive and tail settings (``flapping``). Both modes' metrics carry every name (null
#: where the mode has no such actuator), so sweep and compare columns stay one set.
ACTUATORS = MOTORS + SETTINGS
#: the axes of a residual body wrench
WRENCH_AXES = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
#: the torque-limited drive hinges (the flap servos' ``forcerange``, flapping mode)
DRIVE_HINGES = ("flap_left", "flap_right")


def _share(mask: NDArray[np.bool_]) -> float | None:
    return finite(float(np.mean(mask))) if mask.size else None


def actuation(res: RunResult, win: NDArray[np.bool_]) -> dict[str, Any] | None:
    """What the actuators did (docs/design.md §12), from the actuation mode's ``actuators``
    history (:func:`fwa_mj.plants.mujoco.actuation.actuator_history`), over the periods of
    the metrics window that were flown (a diverged run's last, unflown row is left out):

    - saturation_fraction {actuator}: share of periods whose command is at a bound (within
      SATURATION_TOL of its half range: a motor's demand at or beyond its limit, as
      ``control.saturation_fraction`` counts it); rate_limit_fraction {actuator}: share of
      the time it moved at its rate limit (null for an actuator without one);
      torque_limit_fraction {flap_left, flap_right}: share of the physics steps whose flap
      servo torque was at the drive's torque limit (null in wrench mode, whose schedule
      servos have none); each with the worst actuator (``*_max``, ``*_max_actuator``);
    - residual_rms {Fx..Mz}: demanded minus achievable body wrench (the allocator's per-period
      residual; a motor's demand beyond its limit), with the force and moment norms;
    - mean_power_W {wing_left, wing_right}: mean mechanical power of each wing's servos;
    - tail_deflection_rms_deg {elevator, rudder} (null in wrench mode: a fixed tail);
    - bank_mean_deg, bank_rms_deg: roll over the window, and coordinated_bank_deg, the
      coordinated-turn roll -sign(w) atan(V^2 / (g r)) of a helix reference (V = r w, the
      horizontal speed; roll < 0 is left wing down, a left turn for w > 0); null otherwise;
    - airspeed_mean_mps (the allocator's), frequency_mean_hz (the drive's): flapping only.

    None when the plant keeps no actuator history.
    """
    act = res.extra.get("actuators")
    if act is None:
        return None
    sc = res.scenario
    names = tuple(act["names"])
    cmd = np.asarray(act["command"], float)
    flown = win & np.all(np.isfinite(cmd), axis=1)
    lo, hi = np.asarray(act["lower"], float), np.asarray(act["upper"], float)
    tol = SATURATION_TOL * (hi - lo) / 2.0
    u = cmd[flown]
    at_bound = (u <= lo + tol) | (u >= hi - tol)
    rate = np.asarray(act["rate_limited"], float)[flown]
    sat: dict[str, float | None] = dict.fromkeys(ACTUATORS)
    lim: dict[str, float | None] = dict.fromkeys(ACTUATORS)
    for i, name in enumerate(names):
        sat[name] = _share(at_bound[:, i]) if u.shape[0] else None
        r = rate[:, i]
        lim[name] = finite(float(np.mean(r))) if u.shape[0] and np.all(np.isfinite(r)) else None
    out: dict[str, Any] = {"mode": sc.plant.mujoco.actuation}
    out.update(_worst("saturation", sat))
    out.update(_worst("rate_limit", lim))
    torque = np.asarray(act.get("torque_limited", np.full((cmd.shape[0], 2), np.nan)),
                        float)[flown]
    tq: dict[str, float | None] = dict.fromkeys(DRIVE_HINGES)
    for i, name in enumerate(DRIVE_HINGES):
        r = torque[:, i]
        tq[name] = finite(float(np.mean(r))) if r.size and np.all(np.isfinite(r)) else None
    out.update(_worst("torque_limit", tq))
    resid = np.asarray(act["residual"], float)[flown]
    resid = resid[np.all(np.isfinite(resid), axis=1)]
    rms = np.sqrt(np.mean(resid ** 2, axis=0)) if resid.shape[0] else np.full(6, np.nan)
    out["residual_rms"] = {a: finite(v) for a, v in zip(WRENCH_AXES, rms, strict=True)}
    out["residual_force_rms_N"] = finite(float(np.sqrt(np.sum(rms[0:3] ** 2))))
    out["residual_moment_rms_Nm"] = finite(float(np.sqrt(np.sum(rms[3:6] ** 2))))
    power = np.asarray(act["wing_power_W"], float)[flown]
    power = power[np.all(np.isfinite(power), axis=1)]
    mean_p = np.mean(power, axis=0) if power.shape[0] else np.full(2, np.nan)
    out["mean_power_W"] = {"wing_left": finite(mean_p[0]), "wing_right": finite(mean_p[1])}
    tail: dict[str, float | None] = dict.fromkeys(TAIL_SURFACES)
    achieved = np.asarray(act["achieved"], float)[flown]
    for surface in TAIL_SURFACES:
        if surface in names:
            x = achieved[:, names.index(surface)]
            x = x[np.isfinite(x)]
            tail[surface] = finite(math.degrees(float(np.sqrt(np.mean(x ** 2))))) \
                if x.size else None
    out["tail_deflection_rms_deg"] = tail
    out.update(bank(res, win))
    al = res.extra.get("allocation") or {}  # the allocator's airspeed (flapping mode, when
    # the allocator flew: an actuator-output controller's run has none)
    speed = np.asarray(al["airspeed"], float)[flown, 0] if "airspeed" in al else np.zeros(0)
    speed = speed[np.isfinite(speed)]
    out["airspeed_mean_mps"] = finite(float(np.mean(speed))) if speed.size else None
    f = achieved[:, names.index("frequency")] if "frequency" in names else np.zeros(0)
    f = f[np.isfinite(f)]
    out["frequency_mean_hz"] = finite(float(np.mean(f))) if f.size else None
    return out


def _worst(what: str, shares: dict[str, float | None]) -> dict[str, Any]:
    """{what}_fraction (every actuator), and the largest share with its actuator (null when
    no actuator has one)."""
    known = {k: v for k, v in shares.items() if v is not None}
    top = max(known, key=lambda k: known[k]) if known else None
    return {f"{what}_fraction": shares,
            f"{what}_max_fraction": known[top] if top is not None else None,
            f"{what}_max_actuator": top}


def bank(res: RunResult, win: NDArray[np.bool_]) -> dict[str, float | None]:
    """Mean and RMS roll over the window's finite rows (deg), and the coordinated-turn roll
    of a helix reference (see :func:`actuation`)."""
    roll = res.euler[win, 0]
    roll = roll[np.isfinite(roll)]
    out: dict[str, float | None] = {
        "bank_mean_deg": finite(math.degrees(float(np.mean(roll)))) if roll.size else None,
        "bank_rms_deg": finite(math.degrees(float(np.sqrt(np.mean(roll ** 2)))))
        if roll.size else None,
        "coordinated_bank_deg": None}
    ref = res.scenario.reference
    if isinstance(ref, HelixRef):
        r, w = ref.radius_m, ref.omega_radps
        g = res.scenario.aircraft.gravity_mps2
        V = r * abs(w)
        out["coordinated_bank_deg"] = finite(
            -math.copysign(math.degrees(math.atan2(V * V, g * r)), w)) if g > 0 else None
    return out


#: the last part of the flight whose mean bank is reported besides the window's (s): a turn's
#: settled bank, past the roll-in
BANK_LATE_S = 5.0

#: (key, unit, doc) of every metrics.json key :func:`flight` adds to ``actuation`` (a key
#: covers the keys below it), for the metrics reference; tests/test_flight_metrics.py checks
#: that they are exactly what flight() writes
FLIGHT_METRICS: tuple[MetricDoc, ...] = tuple(MetricDoc(*m) for m in (
    ("actuation.commands_clipped", "", "per actuator, the periods of the whole run whose "
     "command from an actuator-output controller was beyond a bound and clipped to it; null "
     "for a wrench output"),
    ("actuation.along_track_error_mean_m", "m", "mean of p - p_ref along the reference's "
     "velocity (< 0: behind)"),
    ("actuation.along_track_rmse_m", "m", "its RMS"),
    ("actuation.cross_track_error_mean_m", "m", "mean of p - p_ref across the reference's "
     "velocity, horizontal (> 0: left of the track)"),
    ("actuation.cross_track_rmse_m", "m", "its RMS"),
    ("actuation.air", "m/s, deg", "true air data over the window (body velocity relative to "
     "the wind, body frame): airspeed mean, min, max; angle of attack and sideslip mean and "
     "RMS (instantaneous, the wingbeat included)"),
    ("actuation.bank_mean_last_5s_deg", "deg", "mean roll over the flight's last 5 s within "
     "the window: a turn's settled bank"),
    ("actuation.wing_energy_J", "J", "the wings' mechanical work over the window"),
    ("actuation.path_length_m", "m", "distance flown over the window"),
    ("actuation.energy_per_metre_J_per_m", "J/m", "wing_energy_J / path_length_m"),
))


def control_saturation(res: RunResult) -> dict[str, float | None] | None:
    """``control.saturation_fraction`` in flapping mode: the share of the run's flown periods
    in which some actuator's command (the allocator's or the controller's own, after
    clipping) is at one of its own bounds (as :func:`actuation` counts per actuator), not at
    the scenario's wrench limits, which this mode does not have. None in wrench mode, whose
    motors' bounds are the wrench limits the core counts against."""
    act = res.extra.get("actuators")
    if act is None or res.scenario.plant.mujoco.actuation != "flapping":
        return None
    cmd = np.asarray(act["command"], float)
    cmd = cmd[np.all(np.isfinite(cmd), axis=1)]
    lo, hi = np.asarray(act["lower"], float), np.asarray(act["upper"], float)
    tol = SATURATION_TOL * (hi - lo) / 2.0
    at_bound = ((cmd <= lo + tol) | (cmd >= hi - tol)).any(axis=1)
    return {"saturation_fraction": _share(at_bound)}


def flight(res: RunResult, win: NDArray[np.bool_]) -> dict[str, Any]:
    """How the aircraft flew, over the window's finite rows (merged into ``actuation``):

    - commands_clipped {actuator}: periods of the whole run whose command from an
      actuator-output controller (RunResult.actuator_cmd, as asked) was beyond a bound and
      was clipped to it; null for every actuator when the controller outputs a wrench;
    - along_track_error_mean_m, along_track_rmse_m: the position error p - p_ref along the
      reference's velocity direction (< 0: behind the reference); cross_track_error_mean_m,
      cross_track_rmse_m: across it, horizontal (> 0: left of the track); rows whose
      reference velocity has no horizontal direction are left out;
    - air {airspeed_mean_mps, airspeed_min_mps, airspeed_max_mps, angle_of_attack_mean_deg,
      angle_of_attack_rms_deg, sideslip_mean_deg, sideslip_rms_deg}: from the true body
      velocity relative to the plant's wind, body frame (u, v, w), alpha = atan2(-w, u),
      beta = asin(-v / V) (FLU: > 0 with the air from the right), instantaneous (the wingbeat
      included: the means are the beat's means);
    - bank_mean_last_5s_deg: the mean roll over the flight's last BANK_LATE_S (within the
      window), a turn's settled bank;
    - wing_energy_J, path_length_m, energy_per_metre_J_per_m: the wings' mechanical energy
      (their servos' booked work) over the window, the distance flown (the sum of |dp|), and
      their ratio.
    """
    out: dict[str, Any] = {"commands_clipped": _clipped(res)}
    out.update(_track(res, win))
    out["air"] = _air(res, win)
    roll = res.euler[:, 0]
    late = win & np.isfinite(roll) & (res.t >= res.t_end_s - BANK_LATE_S)
    out["bank_mean_last_5s_deg"] = finite(math.degrees(float(np.mean(roll[late])))) \
        if late.any() else None
    out.update(_energy_per_metre(res, win))
    return out


def _clipped(res: RunResult) -> dict[str, int | None]:
    counts: dict[str, int | None] = dict.fromkeys(ACTUATORS)
    act = res.extra.get("actuators")
    asked = np.asarray(res.actuator_cmd, float)
    if act is None or asked.ndim != 2 or asked.shape[1] != len(act["names"]):
        return counts
    lo, hi = np.asarray(act["lower"], float), np.asarray(act["upper"], float)
    beyond = (asked < lo) | (asked > hi)  # NaN compares False: a NaN row is an invalid run's
    for i, name in enumerate(act["names"]):
        counts[name] = int(np.sum(beyond[:, i]))
    return counts


def _track(res: RunResult, win: NDArray[np.bool_]) -> dict[str, float | None]:
    e = res.p_W - res.p_ref
    v = res.v_ref
    h = np.hypot(v[:, 0], v[:, 1])
    speed = np.linalg.norm(v, axis=1)
    ok = win & np.all(np.isfinite(e), axis=1) & np.all(np.isfinite(v), axis=1) & (h > 1e-6)
    e, v, h, speed = e[ok], v[ok], h[ok], speed[ok]
    along = np.sum(e * v, axis=1) / speed if ok.any() else np.zeros(0)
    cross = (-v[:, 1] * e[:, 0] + v[:, 0] * e[:, 1]) / h if ok.any() else np.zeros(0)

    def mean(x: Array) -> float | None:
        return finite(float(np.mean(x))) if x.size else None

    def rms(x: Array) -> float | None:
        return finite(float(np.sqrt(np.mean(x ** 2)))) if x.size else None

    return {"along_track_error_mean_m": mean(along), "along_track_rmse_m": rms(along),
            "cross_track_error_mean_m": mean(cross), "cross_track_rmse_m": rms(cross)}


def air_data(res: RunResult) -> tuple[Array, Array, Array]:
    """(n,) each: the true airspeed V (m/s), angle of attack alpha and sideslip beta (rad) per
    period, from the body's velocity relative to the plant's wind (``wind_W``; still air when
    the run has none) in the body frame (u, v, w): alpha = atan2(-w, u), beta = asin(-v / V)
    (FLU: alpha > 0 with the air from below, beta > 0 with the air from the right). NaN where
    the state is not finite or the body is at rest in the air. Instantaneous: the wingbeat is
    in them."""
    n = res.n
    wind = res.extra.get("wind_W")
    wind = np.zeros((n, 3)) if wind is None else np.asarray(wind, float)[:n]
    V, alpha, beta = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    v_rel = np.asarray(res.v_W, float)[:n] - wind
    q = np.asarray(res.q_WB, float)[:n]
    for k in np.flatnonzero(np.all(np.isfinite(v_rel), axis=1) & np.all(np.isfinite(q), axis=1)):
        u, v, w = vector_to_body(q[k], v_rel[k])
        speed = math.sqrt(u * u + v * v + w * w)
        if speed > 1e-6:
            V[k], alpha[k] = speed, math.atan2(-w, u)
            beta[k] = math.asin(max(-1.0, min(1.0, -v / speed)))
    return V, alpha, beta


def _air(res: RunResult, win: NDArray[np.bool_]) -> dict[str, float | None]:
    V, alpha, beta = air_data(res)
    ok = win & np.isfinite(V)
    V, alpha, beta = V[ok], np.degrees(alpha[ok]), np.degrees(beta[ok])
    out: dict[str, float | None] = dict.fromkeys(
        ("airspeed_mean_mps", "airspeed_min_mps", "airspeed_max_mps", "angle_of_attack_mean_deg",
         "angle_of_attack_rms_deg", "sideslip_mean_deg", "sideslip_rms_deg"))
    if V.size:
        out.update(airspeed_mean_mps=finite(float(np.mean(V))),
                   airspeed_min_mps=finite(float(np.min(V))),
                   airspeed_max_mps=finite(float(np.max(V))),
                   angle_of_attack_mean_deg=finite(float(np.mean(alpha))),
                   angle_of_attack_rms_deg=finite(float(np.sqrt(np.mean(alpha ** 2)))),
                   sideslip_mean_deg=finite(float(np.mean(beta))),
                   sideslip_rms_deg=finite(float(np.sqrt(np.mean(beta ** 2)))))
    return out


def _energy_per_metre(res: RunResult, win: NDArray[np.bool_]) -> dict[str, float | None]:
    out: dict[str, float | None] = dict.fromkeys(
        ("wing_energy_J", "path_length_m", "energy_per_metre_J_per_m"))
    act = res.extra.get("actuators")
    if act is None:
        return out
    ts = res.scenario.control_period_s
    power = np.asarray(act["wing_power_W"], float)[:res.n]
    ok = win & np.all(np.isfinite(power), axis=1)
    energy = float(np.sum(power[ok])) * ts  # both wings, each period's mean power x its length
    p = res.p_W[win]
    p = p[np.all(np.isfinite(p), axis=1)]
    length = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0
    out["wing_energy_J"] = finite(energy) if ok.any() else None
    out["path_length_m"] = finite(length)
    out["energy_per_metre_J_per_m"] = finite(energy / length) if ok.any() and length > 0 \
        else None
    return out
