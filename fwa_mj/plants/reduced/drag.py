"""The reduced plant's wind drag, derived from the MuJoCo model's beat-averaged aerodynamics in
free flight (docs/design.md §13).

The reduced plant feels wind as a quasi-steady wrench in the body axes,

    [F_B; M_B] = D u + C (u * u) + E (u * u * u) + K u_x u_z,    u = u_B = R_WB^T (w_W - v_W),

u_B the air's velocity relative to the aircraft. Per body axis the odd part of the response is
D u + E u^3 (D, E: 6 x 3, N and N m per m/s and per (m/s)^3) and the even part C u^2 (a
headwind and a tailwind do not give opposite forces: the flapping wings' mean z force grows
either way); K (6,) couples the along-body and the vertical airflow (airspeed times angle of
attack: the wings' z force and pitching moment in a wind from ahead and below differ from the
sum of the two winds' own). The aircraft is mirror-symmetric, so K's F_y, M_x, M_z entries and
the odd/even terms that would break the symmetry come out zero. Why these terms and no others
(measured on the derivation's 50 runs and judged on 162 runs at winds and attitudes they do
not include, docs/design.md §13): with D and C alone the held-out response was off by up to
37 % along the wind, with E added 25 %, with K too (these) 10 %; a full cubic polynomial in u
fitted its runs better but extrapolated without bound off them.

All of it comes from the MuJoCo aircraft *flying*, in its own body frame: hovering in closed
loop on truth, flown by the cascaded PID (``DERIVATION_CONTROLLER``), in still air and in
steady winds (``DERIVATION_WINDS_MPS``: along each body axis both ways at two or three
airspeeds, and four winds in the x-z plane), each at several constant pitch references
(``DERIVATION_ATTITUDES_DEG``: 10 deg nose-up, level, 5 deg nose-down; ``DERIVATION_RUNS``
leaves out the 3 m/s wind from behind nose-down, which tumbles), so that the regression sees
the relative air's direction in the body over the attitudes hovers meet in winds. For each run
the beat-mean aerodynamic wrench is taken in the world frame (what the momentum balance sets
against the actuators and the weight) and turned into the body frame with the run's mean
attitude R: u = R^T w (the hover's mean velocity is zero), W(u) = R^T W_W; W(0) is the
still-air beat-mean body-frame wrench (the mean over the attitude references: flying, it does
not depend on the held pitch, 0.5 mN and 0.4 mN m apart between -10 and +5 deg, measured);
D, C, E and K are the least-squares fit of the 50 increments W(u) - W(0). The model
cannot follow one feature of the aircraft: in an updraft the wings' beat-mean pitching moment
falls by 0.07 N m between level and 5 deg nose-down (held and flying alike), a kink in the air's
direction no polynomial in u has.

Why the PID: its attitude loop has integral action, so the MuJoCo aircraft hovers near its
attitude reference although its wings' beat-mean pitching moment (0.27 N m nose-down) is not
zero; the article's LADRC-MPC, whose attitude law has none, hovers 7 deg nose-down in still
air and 11-15 deg in a wind from behind, so a fit of its hovers only saw that wind at those
attitudes. The earlier derivation (LADRC-MPC hovers in a "hover frame" offset by that 7 deg)
was that controller's, not the aircraft's (docs/design.md §13, "The derivation grid").

Why flying and not held: a free, flapping body moves at the wingbeat (on the default model it
heaves with 0.35 m/s and pitches and, in a side wind, rolls with 1.2 rad/s RMS), which changes
the wings' relative air and so their mean force: held level, a 3 m/s side wind gives 1.06 N of
side force, flying 0.92 N; the roll moment halves. Why the world frame first: the
instantaneous body-frame force, averaged, mixes the wings' large beat-frequency z force into y
through the roll oscillation (0.80 N), which is no force on the mean body.

The shipped numbers between the markers below are written by ``python tools/derive_drag.py
--write`` (the one place that regenerates them: rerun it after any change to the MuJoCo wing
model, the wing schedule or the PID's defaults); a slow test re-derives them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from fwa_mj.config import Scenario

Array = NDArray[np.float64]

__all__ = ["DERIVATION_ATTITUDES_DEG", "DERIVATION_CONTROLLER", "DERIVATION_RUNS",
           "DERIVATION_WINDS_MPS", "DRAG",
           "Derivation", "DragModel", "body_frame_increment", "body_wrench", "derivation",
           "derive_drag", "drag_terms", "drag_wrench_B", "fit_drag", "flying_wrench"]

_DIAG = 2.0 ** 0.5  # each component of a 2 m/s wind at 45 deg in the x-z plane
Attitude = tuple[float, float, float]
#: the winds the map is fitted on, m/s in the world frame (the hover's yaw is zero, so the
#: level body's axes): along -x, +-y, +-z at 1.5 and 3 m/s (tests/test_wind.py flies 3 m/s,
#: so the fit is tied down there), along +x at 1, 2 and 3 m/s, and 2 m/s at 45 deg in the x-z
#: plane (for K). +x is the wind from behind (the air overtakes the aircraft)
DERIVATION_WINDS_MPS: tuple[tuple[float, float, float], ...] = (
    (1.0, 0.0, 0.0), (2.0, 0.0, 0.0), (3.0, 0.0, 0.0), (-1.5, 0.0, 0.0), (-3.0, 0.0, 0.0),
    (0.0, 1.5, 0.0), (0.0, 3.0, 0.0), (0.0, -1.5, 0.0), (0.0, -3.0, 0.0),
    (0.0, 0.0, 1.5), (0.0, 0.0, 3.0), (0.0, 0.0, -1.5), (0.0, 0.0, -3.0),
    (_DIAG, 0.0, _DIAG), (_DIAG, 0.0, -_DIAG), (-_DIAG, 0.0, _DIAG), (-_DIAG, 0.0, -_DIAG),
)
#: the attitude references (roll, pitch, yaw), deg, each derivation wind is flown at: 10 deg
#: nose-up, level and 5 deg nose-down (positive pitch is nose-down, body FLU), the range the
#: hovers of both controllers meet in 3 m/s winds (docs/design.md §13, "The derivation grid")
DERIVATION_ATTITUDES_DEG: tuple[Attitude, ...] = ((0.0, -10.0, 0.0), (0.0, 0.0, 0.0),
                                                 (0.0, 5.0, 0.0))
#: the (wind, attitude reference) pairs flown: every wind at every attitude but the wind from
#: behind faster than 2 m/s nose-down, where the hover tumbles (its nose-down moment grows as
#: the nose drops, docs/design.md §13, "Wind from behind")
DERIVATION_RUNS: tuple[tuple[tuple[float, float, float], Attitude], ...] = tuple(
    (w, a) for a in DERIVATION_ATTITUDES_DEG for w in DERIVATION_WINDS_MPS
    if not (w[0] > 2.0 and a[1] > 0.0))
#: the controller that flies the derivation's hovers: the cascaded PID, whose attitude loop has
#: integral action, so the MuJoCo aircraft holds (near) the attitude reference despite its
#: wings' still-air pitching moment (docs/design.md §13)
DERIVATION_CONTROLLER = "pid"
#: settling time before the beat-mean window, s (the closed loop's transient is over by then)
SETTLE_S = 4.0
#: length of the beat-mean window, wingbeats (a whole number: the mean of a periodic signal)
WINDOW_BEATS = 22

_Rows = tuple[tuple[float, float, float], ...]
_ZERO3: _Rows = ((0.0, 0.0, 0.0),) * 6


@dataclass(frozen=True)
class DragModel:
    """D, C, E and K of the module doc: rows F_x, F_y, F_z (N), M_x, M_y, M_z (N m) about the
    com; columns (of D, C, E) the air's relative velocity along body x, y, z."""

    linear: _Rows               # D, per m/s
    quadratic: _Rows            # C, per (m/s)^2
    cubic: _Rows = _ZERO3       # E, per (m/s)^3
    cross_xz: tuple[float, ...] = (0.0,) * 6  # K, per (m/s)^2

    def arrays(self) -> tuple[Array, Array, Array, Array]:
        """(D (6, 3), C (6, 3), E (6, 3), K (6,)) as float arrays."""
        return (np.asarray(self.linear, dtype=float), np.asarray(self.quadratic, dtype=float),
                np.asarray(self.cubic, dtype=float), np.asarray(self.cross_xz, dtype=float))


# BEGIN derived: python tools/derive_drag.py --write (default model, flat plate, 5.5 Hz,
# 30 deg stroke, flown by the cascaded PID) from 50 runs (DERIVATION_RUNS) at pitch
# references -10, 0, 5 deg, in the body frame; 4 significant digits, |x| < 1e-6 written as 0
DRAG = DragModel(
    linear=(
        (0.2909, 0.0, -0.6683),
        (0.0, 0.2473, 0.0),
        (-0.4145, 0.0, 1.758),
        (0.0, -0.06719, 0.0),
        (0.05336, 0.0, 0.0842),
        (0.0, -0.02545, 0.0),
    ),
    quadratic=(
        (0.01426, 0.005441, 0.03809),
        (0.0, 0.0, 0.0),
        (0.0206, 0.01049, 0.03904),
        (0.0, 0.0, 0.0),
        (-0.01407, 0.002047, 0.004858),
        (0.0, 0.0, 0.0),
    ),
    cubic=(
        (0.01127, 0.0, -0.003259),
        (0.0, 0.008153, 0.0),
        (-0.01035, 0.0, 0.01973),
        (0.0, 0.002537, 0.0),
        (-0.002685, 0.0, 0.001475),
        (0.0, -0.003112, 0.0),
    ),
    cross_xz=(-0.06611, 0.0, 0.03627, 0.0, 0.03283, 0.0),
)
# END derived


def drag_terms(u: Array) -> Array:
    """(10,) the model's regressors at the relative air u (3,): u, u^2, u^3 per axis, u_x u_z
    (the columns of D, C, E and K in that order)."""
    u = np.asarray(u, dtype=float)
    return np.concatenate([u, u * u, u * u * u, [u[0] * u[2]]])


def drag_wrench_B(R_WB: Array, v_W: Array, wind_W: Array,
                  drag: DragModel | tuple[Array, Array, Array, Array] = DRAG
                  ) -> tuple[Array, Array]:
    """Body-frame (force (3,) N, moment (3,) N m) from the air's velocity relative to the
    aircraft; drag: a :class:`DragModel` or its arrays (:meth:`DragModel.arrays`)."""
    D, C, E, K = drag.arrays() if isinstance(drag, DragModel) else drag
    u = R_WB.T @ (np.asarray(wind_W, float) - np.asarray(v_W, float))
    w = D @ u + C @ (u * u) + E @ (u * u * u) + K * (u[0] * u[2])
    return w[0:3], w[3:6]


def _hover(scenario: Scenario, wind_W: Array, attitude_deg: Attitude) -> Scenario:
    """The scenario's MuJoCo aircraft holding its start point in a steady wind, flown by the
    derivation's controller (DERIVATION_CONTROLLER, the scenario's own settings for it) with
    the constant attitude reference attitude_deg (roll, pitch, yaw), on truth, with no
    disturbance, noise, fault or turbulence."""
    from fwa_mj.scenario import scenario_from_dict, scenario_to_dict

    d: dict[str, Any] = scenario_to_dict(scenario)
    beat_s = 1.0 / scenario.aircraft.flap_frequency_hz
    duration = SETTLE_S + WINDOW_BEATS * beat_s
    p0 = list(d["initial"]["position_m"])
    for key in ("disturbance", "noise", "faults", "sensors", "estimator", "wind", "expect",
                "divergence"):
        d.pop(key, None)
    d.update(name="derive_drag", duration_s=duration, evaluation_start_s=SETTLE_S,
             initial={"position_m": p0},
             reference={"kind": "step", "start_m": p0, "target_m": p0},
             wind={"terms": [{"kind": "constant", "value": [float(v) for v in wind_W]}]})
    d["plant"]["kind"] = "mujoco"
    d["controller"]["kind"] = DERIVATION_CONTROLLER
    d["controller"]["attitude_reference"] = {
        "mode": "constant", "constant_deg": [float(a) for a in attitude_deg]}
    return scenario_from_dict(d, "<derive_drag>")


def flying_wrench(scenario: Scenario, wind_W: Array,
                  attitude_deg: Attitude = (0.0, 0.0, 0.0)) -> tuple[Array, Array]:
    """The flying aircraft's beat-mean aerodynamic wrench in a steady wind, hovering with the
    attitude reference attitude_deg (module doc).

    Returns (wrench (6,) [F N; M N m about the com] in the world frame, the run's mean
    attitude R_WB (3, 3)). The mean is over the whole beats after SETTLE_S, of the wrench the
    plant logs once per control period (at that period's first physics step): the samples'
    phases within the beat are spread uniformly, a quadrature of the periodic mean.
    """
    from fwa_mj.rotations import quat_to_rotmat
    from fwa_mj.sim import ExitStatus, simulate

    sc = _hover(scenario, np.asarray(wind_W, dtype=float), attitude_deg)
    res = simulate(sc)
    if res.status is not ExitStatus.COMPLETED:
        raise RuntimeError(f"derive_drag: the hover in wind {list(wind_W)} m/s at attitude "
                           f"{list(attitude_deg)} deg did not complete ({res.status.value}: "
                           f"{res.reason})")
    sel = res.t >= SETTLE_S - 1e-9
    total_W = sum(res.extra["aero_wrench_W"].values())[sel]
    q = res.extra["body_poses"]["fuselage"][sel, 3:7]
    q_mean = q.mean(axis=0)  # chordal mean: the attitude moves by a few degrees
    return total_W.mean(axis=0), quat_to_rotmat(q_mean / np.linalg.norm(q_mean))


def body_wrench(run: tuple[Array, Array]) -> Array:
    """(6,) a :func:`flying_wrench` result's world-frame wrench in the run's mean body axes."""
    W, R = run
    return np.concatenate([R.T @ W[0:3], R.T @ W[3:6]])


def body_frame_increment(still_B: Array, run: tuple[Array, Array],
                         wind_W: Array) -> tuple[Array, Array]:
    """(u_B (3,), W(u) - W(0) (6,)) of one windy run in its own mean body axes (module doc):
    u_B = R^T w (the hover's mean velocity is zero), the run's :func:`body_wrench` minus
    still_B (6,), the still-air beat-mean wrench in the body axes."""
    return (run[1].T @ np.asarray(wind_W, dtype=float),
            body_wrench(run) - np.asarray(still_B, dtype=float))


@dataclass(frozen=True)
class Derivation:
    """What :func:`derivation` flew and fitted: the model; per attitude reference the still-air
    body-frame wrench (its mean is W(0)); and per windy run the wind (3,) m/s in the world
    frame, the attitude reference (3,) deg, the mean attitude R_WB (3, 3), the relative air u
    (3,) and the wrench increment W(u) - W(0) (6,) in the run's mean body axes."""

    model: DragModel
    attitudes_deg: Array  # (a, 3)
    still_B: Array        # (a, 6)
    winds_W: Array        # (n, 3)
    attitude_ref_deg: Array  # (n, 3)
    R_WB: Array           # (n, 3, 3)
    u_B: Array            # (n, 3)
    dW_B: Array           # (n, 6)


def fit_drag(u_B: Array, dW_B: Array) -> DragModel:
    """The least-squares D, C, E, K of increments dW_B (n, 6) at relative airs u_B (n, 3)."""
    X = np.array([drag_terms(u) for u in np.asarray(u_B, dtype=float)])
    if X.shape[0] < X.shape[1] or np.linalg.matrix_rank(X) < X.shape[1]:
        raise ValueError(f"fit_drag: {X.shape[0]} winds do not determine the {X.shape[1]} "
                         "terms per wrench row (need each axis both ways at two airspeeds "
                         "and an x-z diagonal)")
    coef, *_ = np.linalg.lstsq(X, np.asarray(dW_B, dtype=float), rcond=None)  # (10, 6)

    def tup(a: Array) -> _Rows:
        return tuple((float(r[0]), float(r[1]), float(r[2])) for r in a)

    return DragModel(linear=tup(coef[0:3].T), quadratic=tup(coef[3:6].T),
                     cubic=tup(coef[6:9].T), cross_xz=tuple(float(v) for v in coef[9]))


Runs = tuple[tuple[tuple[float, float, float], Attitude], ...]


def derivation(scenario: Scenario, runs: Runs = DERIVATION_RUNS) -> Derivation:
    """D, C, E, K from closed-loop MuJoCo hovers (module doc): still air at each attitude
    reference of runs, and each (wind, attitude reference) of runs; each windy run gives
    ``W(u) - W(0)`` at its own u in its own mean body axes, W(0) the mean of the still-air
    runs' body-frame wrenches, fitted by least squares (:func:`fit_drag`)."""
    attitudes = tuple(dict.fromkeys(a for _, a in runs))
    still = np.array([body_wrench(flying_wrench(scenario, np.zeros(3), a)) for a in attitudes])
    W0 = still.mean(axis=0)
    Rs, us, dWs = [], [], []
    for w, a in runs:
        wind = np.asarray(w, dtype=float)
        run = flying_wrench(scenario, wind, a)
        u, dW = body_frame_increment(W0, run, wind)
        Rs.append(run[1])
        us.append(u)
        dWs.append(dW)
    U, dW_all = np.array(us), np.array(dWs)
    return Derivation(fit_drag(U, dW_all), np.array(attitudes, dtype=float), still,
                      np.array([w for w, _ in runs], dtype=float),
                      np.array([a for _, a in runs], dtype=float), np.array(Rs), U, dW_all)


def derive_drag(scenario: Scenario, runs: Runs = DERIVATION_RUNS) -> DragModel:
    """The model of :func:`derivation`."""
    return derivation(scenario, runs).model
