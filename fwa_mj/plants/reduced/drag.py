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
(measured over a grid of 53 flown winds, docs/design.md §13): with D and C alone the response
off the derivation points was off by up to 30 %; the cubic term takes the along-wind error
along each axis below 5 % from 1 to 4 m/s, and K the x-z diagonals' pitching moment from 0.16
to 0.05 N m; a full cubic polynomial in u did not do better away from its fit points.

All of it comes from the MuJoCo aircraft *flying*: hovering in closed loop (the scenario's own
controller, on truth) in still air and in steady winds, ``DERIVATION_WINDS_MPS``: along each
body axis both ways at two airspeeds, and four winds in the x-z plane. For each run the
beat-mean aerodynamic wrench is taken in the world frame (what the momentum balance sets
against the actuators and the weight) and turned into the run's *hover frame* (below); D, C,
E and K are the least-squares fit of the 16 increments W(u) - W(0).

The hover frame: in still air the MuJoCo aircraft does not hover level. Its wings' beat-mean
pitching moment (0.25 N m nose-down on the default model) is held by an attitude law without
integral action, so it hovers 7 deg nose-down (positive pitch: body FLU, docs/design.md §1),
where the reduced aircraft, whose actuators carry that moment, hovers level. The two hovers
correspond attitude for attitude through that offset: a reduced aircraft at R_WB stands for the
MuJoCo aircraft at R_WB R_0, R_0 the MuJoCo hover's mean attitude. So a run's wind and wrench
enter the fit as T u and T W, T = R_0 R^T (R the run's mean attitude), and the still-air wrench
subtracted is the hover's own, in its own frame. Expressed in the MuJoCo body frame instead
(the earlier derivation), a 3 m/s wind met the level reduced aircraft 7 deg away from the
angle it met the MuJoCo one at, and the model's strong u_z terms turned that into 0.3 N of
extra force along the wind (measured).

Why flying and not held (the earlier derivation): a free, flapping body moves at the wingbeat
(on the default model it heaves with 0.35 m/s and pitches and, in a side wind, rolls with 1.2
rad/s RMS), which changes the wings' relative air and so their mean force: held level, a 3 m/s
side wind gives 1.06 N of side force, flying 0.92 N; the roll moment halves. Why the world
frame: the instantaneous body-frame force, averaged, mixes the wings' large beat-frequency z
force into y through the roll oscillation (0.80 N), which is no force on the mean body.

The shipped numbers between the markers below are written by ``python tools/derive_drag.py
--write`` (the one place that regenerates them: rerun it after any change to the MuJoCo wing
model, the wing schedule or the default controller); a slow test re-derives them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from fwa_mj.config import Scenario

Array = NDArray[np.float64]

__all__ = ["DERIVATION_WINDS_MPS", "DRAG", "Derivation", "DragModel", "derivation",
           "derive_drag", "drag_terms", "drag_wrench_B", "fit_drag", "flying_wrench",
           "hover_frame_wrench"]

_DIAG = 2.0 ** 0.5  # each component of a 2 m/s wind at 45 deg in the x-z plane
#: the winds the map is fitted on, m/s in the world frame (the hover's yaw is zero, so the
#: body axes): along -x, +-y, +-z at 1.5 and 3 m/s (tests/test_wind.py flies 3 m/s, so the
#: fit is tied down there), along +x at 1 and 2 m/s, and 2 m/s at 45 deg in the x-z plane
#: (for K). +x is the wind from behind (the air overtakes the aircraft): in it the MuJoCo
#: hover pitches nose-down (11, 15, 19 deg at 1, 2, 2.5 m/s) and tumbles at 3 m/s
#: (docs/design.md §13, "Wind from behind"), so 2 m/s is the fastest it holds with a margin
DERIVATION_WINDS_MPS: tuple[tuple[float, float, float], ...] = (
    (1.0, 0.0, 0.0), (2.0, 0.0, 0.0), (-1.5, 0.0, 0.0), (-3.0, 0.0, 0.0),
    (0.0, 1.5, 0.0), (0.0, 3.0, 0.0), (0.0, -1.5, 0.0), (0.0, -3.0, 0.0),
    (0.0, 0.0, 1.5), (0.0, 0.0, 3.0), (0.0, 0.0, -1.5), (0.0, 0.0, -3.0),
    (_DIAG, 0.0, _DIAG), (_DIAG, 0.0, -_DIAG), (-_DIAG, 0.0, _DIAG), (-_DIAG, 0.0, -_DIAG),
)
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
# 30 deg stroke, the article controller) from 16 winds (DERIVATION_WINDS_MPS) in the
# hover frame of the MuJoCo hover at pitch 6.97 deg, roll 0.00 deg in still air; 4
# significant digits, |x| < 1e-6 written as 0
DRAG = DragModel(
    linear=(
        (0.1899, 0.0, -0.4738),
        (0.0, 0.232, 0.0),
        (-0.2236, 0.0, 1.903),
        (0.0, -0.04805, 0.0),
        (0.0634, 0.0, 0.07023),
        (0.0, -0.04795, 0.0),
    ),
    quadratic=(
        (0.01364, 0.01056, 0.05405),
        (0.0, 0.0, 0.0),
        (0.03499, 0.008516, 0.02502),
        (0.0, 0.0, 0.0),
        (-0.0102, 7.203e-05, 0.003361),
        (0.0, 0.0, 0.0),
    ),
    cubic=(
        (0.009594, 0.0, -0.001553),
        (0.0, 0.009051, 0.0),
        (-0.00691, 0.0, 0.01995),
        (0.0, 0.0002661, 0.0),
        (-0.003664, 0.0, 0.002568),
        (0.0, -0.002157, 0.0),
    ),
    cross_xz=(-0.04218, 0.0, 0.05119, 0.0, 0.03571, 0.0),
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


def _hover(scenario: Scenario, wind_W: Array) -> Scenario:
    """The scenario's MuJoCo aircraft and controller holding its start point in a steady
    wind, on truth, with no disturbance, noise, fault or turbulence."""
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
    return scenario_from_dict(d, "<derive_drag>")


def flying_wrench(scenario: Scenario, wind_W: Array) -> tuple[Array, Array]:
    """The flying aircraft's beat-mean aerodynamic wrench in a steady wind (module doc).

    Returns (wrench (6,) [F N; M N m about the com] in the world frame, the run's mean
    attitude R_WB (3, 3)). The mean is over the whole beats after SETTLE_S, of the wrench the
    plant logs once per control period (at that period's first physics step): the samples'
    phases within the beat are spread uniformly, a quadrature of the periodic mean.
    """
    from fwa_mj.rotations import quat_to_rotmat
    from fwa_mj.sim import ExitStatus, simulate

    sc = _hover(scenario, np.asarray(wind_W, dtype=float))
    res = simulate(sc)
    if res.status is not ExitStatus.COMPLETED:
        raise RuntimeError(f"derive_drag: the hover in wind {list(wind_W)} m/s did not "
                           f"complete ({res.status.value}: {res.reason})")
    sel = res.t >= SETTLE_S - 1e-9
    total_W = sum(res.extra["aero_wrench_W"].values())[sel]
    q = res.extra["body_poses"]["fuselage"][sel, 3:7]
    q_mean = q.mean(axis=0)  # chordal mean: the attitude moves by a few degrees
    return total_W.mean(axis=0), quat_to_rotmat(q_mean / np.linalg.norm(q_mean))


@dataclass(frozen=True)
class Derivation:
    """What :func:`derivation` flew and fitted: the model, the MuJoCo hover's mean attitude in
    still air (R_0 of the module doc) and, per windy run, the wind (3,) m/s in the world frame,
    the relative air u (3,) and the wrench increment W(u) - W(0) (6,) in the hover frame."""

    model: DragModel
    hover_R_WB: Array
    winds_W: Array  # (n, 3)
    u_H: Array      # (n, 3)
    dW_H: Array     # (n, 6)


def hover_frame_wrench(still: tuple[Array, Array], run: tuple[Array, Array],
                       wind_W: Array) -> tuple[Array, Array]:
    """(u (3,), W(u) - W(0) (6,)) of one windy run in the hover frame (module doc): still and
    run are :func:`flying_wrench`'s (world wrench, mean attitude) in still air and in wind_W."""
    (W0, R0), (W, R) = still, run
    T = R0 @ R.T
    u = T @ np.asarray(wind_W, dtype=float)
    return u, np.concatenate([T @ W[0:3], T @ W[3:6]]) - W0


def fit_drag(u_H: Array, dW_H: Array) -> DragModel:
    """The least-squares D, C, E, K of increments dW_H (n, 6) at relative airs u_H (n, 3)."""
    X = np.array([drag_terms(u) for u in np.asarray(u_H, dtype=float)])
    if X.shape[0] < X.shape[1] or np.linalg.matrix_rank(X) < X.shape[1]:
        raise ValueError(f"fit_drag: {X.shape[0]} winds do not determine the {X.shape[1]} "
                         "terms per wrench row (need each axis both ways at two airspeeds "
                         "and an x-z diagonal)")
    coef, *_ = np.linalg.lstsq(X, np.asarray(dW_H, dtype=float), rcond=None)  # (10, 6)

    def tup(a: Array) -> _Rows:
        return tuple((float(r[0]), float(r[1]), float(r[2])) for r in a)

    return DragModel(linear=tup(coef[0:3].T), quadratic=tup(coef[3:6].T),
                     cubic=tup(coef[6:9].T), cross_xz=tuple(float(v) for v in coef[9]))


def derivation(scenario: Scenario,
               winds_mps: tuple[tuple[float, float, float], ...] = DERIVATION_WINDS_MPS
               ) -> Derivation:
    """D, C, E, K from closed-loop MuJoCo hovers (module doc): still air and each wind of
    winds_mps; each windy run gives ``W(u) - W(0)`` at its own u (in the hover frame, a few
    degrees off the wind's direction), fitted by least squares (:func:`fit_drag`)."""
    still = flying_wrench(scenario, np.zeros(3))
    us, dWs = [], []
    for w in winds_mps:
        wind = np.asarray(w, dtype=float)
        u, dW = hover_frame_wrench(still, flying_wrench(scenario, wind), wind)
        us.append(u)
        dWs.append(dW)
    U, dW_all = np.array(us), np.array(dWs)
    return Derivation(fit_drag(U, dW_all), still[1], np.array(winds_mps, dtype=float), U,
                      dW_all)


def derive_drag(scenario: Scenario,
                winds_mps: tuple[tuple[float, float, float], ...] = DERIVATION_WINDS_MPS
                ) -> DragModel:
    """The model of :func:`derivation`."""
    return derivation(scenario, winds_mps).model
