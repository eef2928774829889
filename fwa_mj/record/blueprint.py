"""The default blueprint of a recording: the layout the viewer opens it in
(:func:`build_blueprint`), and the names it shares with the writer (the timeline, the entities
the views are built around, the axis and angle names of the plots).
"""

from __future__ import annotations

import math

import numpy as np
import rerun.blueprint as rrb
from numpy.typing import NDArray

from fwa_mj.sim import RunResult

Array = NDArray[np.float64]

__all__ = ["TIMELINE", "CHASE_CAMERA", "MARKER", "OVERVIEW_EYE_DIRECTION",
           "OVERVIEW_EYE_DISTANCE", "AXES", "ANGLES", "build_blueprint"]

TIMELINE = "sim_time"
#: the close-up view's eye: a pinhole the writer poses at a fixed offset from the aircraft
CHASE_CAMERA = "world/chase_camera"
#: the aircraft's position as a dot of fixed screen size, for the whole-flight view
MARKER = "world/aircraft_now"
#: the whole-flight camera: looking from this W direction, at this many scene sizes away
OVERVIEW_EYE_DIRECTION = np.array([-1.0, -1.3, 0.45])
OVERVIEW_EYE_DISTANCE = 1.3

#: the axis and angle names in the plots' entity paths and titles
AXES = ("x", "y", "z")
ANGLES = ("roll", "pitch", "yaw")


def _fit_range(values: Array) -> tuple[float, float] | None:
    """A symmetric y range holding `values` with a margin (None when there is nothing finite):
    plots fitted to the evaluation window, where the opening transient (the spiral starts 1 m
    off the reference) would otherwise flatten everything after it."""
    v = np.abs(values[np.isfinite(values)])
    if v.size == 0 or float(v.max()) == 0:
        return None
    e = 1.2 * float(v.max())
    return (-e, e)


def _overview_eye(res: RunResult) -> rrb.EyeControls3D | None:
    """A camera that frames the reference and the flown path (the viewer's default frames the
    scene bounds from too close and cuts a tall helix off)."""
    pts = np.vstack([res.p_ref[np.all(np.isfinite(res.p_ref), axis=1)],
                     res.p_W[np.all(np.isfinite(res.p_W), axis=1)]])
    if pts.shape[0] == 0:
        return None
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    size = float(np.max(hi - lo))
    if not math.isfinite(size):
        return None
    centre = (lo + hi) / 2
    direction = OVERVIEW_EYE_DIRECTION / np.linalg.norm(OVERVIEW_EYE_DIRECTION)
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, look_target=centre,
                             position=centre + OVERVIEW_EYE_DISTANCE * max(size, 1.0) * direction,
                             eye_up=[0.0, 0.0, 1.0])


def build_blueprint(res: RunResult, active_tab: str = "Position") -> rrb.Blueprint:
    """The default layout: on top the whole flight, a close-up that follows the aircraft and
    the metrics / scenario documents; below, the time series in tabs (`active_tab` first
    shown: Position, Attitude, Force & moment, LESO, MPC, Estimation)."""

    def ts(origin: str, name: str, legend: bool = True,
           y_range: tuple[float, float] | None = None,
           corner: rrb.Corner2D = rrb.Corner2D.LeftTop) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(
            origin=origin, name=name, plot_legend=rrb.PlotLegend(corner, visible=legend),
            axis_y=rrb.ScalarAxis(range=y_range) if y_range else None)

    sc = res.scenario
    win = res.t >= sc.evaluation_start_s
    fitted = f", y fitted to t ≥ {sc.evaluation_start_s:g} s"
    err = res.p_W - res.p_ref
    err_range = _fit_range(np.c_[err, np.linalg.norm(err, axis=1)][win])
    pair = "actual blue, reference grey"
    tabs: list[rrb.Container] = [
        rrb.Grid(*(ts(f"plots/position/{a}", f"{a} (m): {pair}", legend=False)
                   for a in AXES),
                 ts("plots/position_error", "position error (m)" + (fitted if err_range else ""),
                    y_range=err_range),
                 grid_columns=4, name="Position"),
        rrb.Grid(*(ts(f"plots/attitude/{a}", f"{a} (deg): {pair}", legend=False)
                   for a in ANGLES), grid_columns=3, name="Attitude"),
        rrb.Grid(ts("plots/force", "force F_B (N) commanded: x red, y green, z blue; "
                    "limits grey", legend=False),
                 ts("plots/moment", "moment M_B (N m) commanded: x red, y green, z blue; "
                    "limits grey", legend=False),
                 ts("plots/saturation", "axes at their limit (count)",
                    corner=rrb.Corner2D.RightTop),
                 grid_columns=3, name="Force & moment"),
    ]
    eso_z = res.telemetry.get("eso_z")
    if eso_z is not None and np.isfinite(eso_z[:, :, 2]).any():
        views = []
        for i, a in enumerate(AXES):
            rng = _fit_range(np.c_[eso_z[:, i, 2], res.disturbance_true[:, i]][win])
            views.append(ts(f"plots/eso/{a}", f"{a} (m/s²): LESO z3 orange, true total "
                            "disturbance grey" + (fitted if rng else ""), legend=False,
                            y_range=rng))
        tabs.append(rrb.Grid(*views, grid_columns=3, name="LESO"))
    solve_s = res.telemetry.get("mpc_solve_s")
    if solve_s is not None and np.isfinite(solve_s).any():
        tabs.append(rrb.Grid(ts("plots/mpc/solve_time_us", "MPC solve time (µs)", False),
                             ts("plots/mpc/iterations", "MPC iterations", False),
                             ts("plots/mpc/fallbacks", "MPC fallbacks so far", False),
                             grid_columns=3, name="MPC"))
    if res.extra.get("imu_t") is not None:  # an IMU flew: estimate vs truth (§13)
        tabs.append(rrb.Grid(
            ts("plots/estimation/position_error", "position estimate - truth (m)"),
            ts("plots/estimation/velocity_error", "velocity estimate - truth (m/s)"),
            ts("plots/estimation/attitude_error", "attitude estimate - truth (deg)"),
            ts("plots/imu/gyro", "IMU gyro (rad/s), one reading per period"),
            ts("plots/imu/accel", "IMU accelerometer (m/s²), one reading per period"),
            grid_columns=3, name="Estimation"))
    names = [str(t.name) for t in tabs]
    overview = rrb.Spatial3DView(
        origin="world", contents=["$origin/**", f"-{CHASE_CAMERA}/**"],
        name="flight: reference grey, flown blue, aircraft now",
        eye_controls=_overview_eye(res))
    close_up = rrb.Spatial3DView(
        origin="world", contents=["$origin/**", f"-{MARKER}"],
        name="aircraft: force red, o1 orange, wind green",
        eye_controls=rrb.EyeControls3D(tracking_entity=CHASE_CAMERA))
    docs = rrb.Tabs(rrb.TextDocumentView(origin="metrics", name="metrics"),
                    rrb.TextDocumentView(origin="scenario", name="scenario"))
    return rrb.Blueprint(
        rrb.Vertical(rrb.Horizontal(overview, close_up, docs, column_shares=[2, 2, 1.3]),
                     rrb.Tabs(*tabs, active_tab=names.index(active_tab)
                              if active_tab in names else 0),
                     row_shares=[3, 2]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
    )
