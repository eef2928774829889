"""The default blueprint of a recording: the layout the viewer opens it in
(:func:`build_blueprint`), and the names it shares with the writer (the timeline, the entities
the views are built around, the axis and angle names of the plots, which arrows a run draws).

View titles say only what the view shows (an arrow is named only when the run draws it) and
stay short enough for a panel a third of a laptop screen wide; the plots' colours are in their
legends, not in their titles.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import rerun.blueprint as rrb
from numpy.typing import NDArray

from fwa_mj.record.geometry import qrot
from fwa_mj.sim import RunResult

Array = NDArray[np.float64]

__all__ = ["telemetry_plotted", "MAX_PLOTTED_TELEMETRY_SIZE", "TIMELINE", "CHASE_CAMERA",
           "MARKER", "OVERVIEW_AZIMUTH_RAD",
           "OVERVIEW_ELEVATION_RAD", "OVERVIEW_EYE_DISTANCE", "AXES", "ANGLES", "ARROWS",
           "Arrow", "arrows_drawn", "arrow_vectors", "overview_eye", "close_up_title",
           "build_blueprint"]

TIMELINE = "sim_time"
#: the close-up view's eye: a pinhole the writer poses at a fixed offset from the aircraft
CHASE_CAMERA = "world/chase_camera"
#: the aircraft's position as a dot of fixed screen size, for the whole-flight view
MARKER = "world/aircraft_now"
#: the whole-flight camera: from this azimuth (from +x, about +z), at an elevation between
#: these two: the lower for a path as tall as it is wide (a helix, seen from the side), the
#: higher for a flat one (a figure-8, seen from above rather than edge-on); this many scene
#: sizes away
OVERVIEW_AZIMUTH_RAD = math.radians(-127.6)
OVERVIEW_ELEVATION_RAD = (math.radians(15.0), math.radians(60.0))
OVERVIEW_EYE_DISTANCE = 1.3

#: the axis and angle names in the plots' entity paths and titles
AXES = ("x", "y", "z")
ANGLES = ("roll", "pitch", "yaw")


@dataclass(frozen=True)
class Arrow:
    """An arrow the close-up view can draw at the aircraft: its entity name under
    world/arrows, its label in the view's title and its colour's name there."""

    name: str
    label: str
    colour: str


#: the arrows, in title order: commanded force R_WB F_cmd, the disturbance o1, the wind
ARROWS = (Arrow("force", "force", "red"), Arrow("disturbance", "o1", "orange"),
          Arrow("wind", "wind", "green"))


def arrow_vectors(res: RunResult, rows: NDArray[np.int64] | None = None) -> dict[str, Array]:
    """(n, 3) world-frame vectors of each arrow at `rows` (every row when None): commanded
    force N, o1 m/s^2 (turned to W when it acts in the body frame), wind m/s (zero when the
    plant has none)."""
    rows = np.arange(res.n) if rows is None else rows
    F_W = qrot(res.q_WB[rows], res.F_cmd[rows])
    o1 = res.o1[rows]
    if res.scenario.disturbance.force_frame == "body":  # o1 is stored in the frame it acts in
        o1 = qrot(res.q_WB[rows], o1)
    given = res.extra.get("wind_W")
    wind = np.asarray(given, float)[rows] if given is not None else np.zeros((rows.size, 3))
    return {"force": F_W, "disturbance": o1, "wind": wind}


def arrows_drawn(res: RunResult) -> tuple[Arrow, ...]:
    """The arrows this run draws: those with a finite, non-zero value somewhere (a run
    without wind draws no wind arrow, and its view title does not mention one)."""
    vecs = arrow_vectors(res)
    return tuple(a for a in ARROWS
                 if np.any(np.where(np.isfinite(vecs[a.name]), vecs[a.name], 0.0) != 0.0))


def close_up_title(res: RunResult) -> str:
    """The close-up view's title: the aircraft and the arrows drawn, with their colours."""
    drawn = arrows_drawn(res)
    return "aircraft" + (": " + ", ".join(f"{a.label} {a.colour}" for a in drawn)
                         if drawn else "")


def _fit_range(values: Array) -> tuple[float, float] | None:
    """A symmetric y range holding `values` with a margin (None when there is nothing finite):
    plots fitted to the evaluation window, where the opening transient (the spiral starts 1 m
    off the reference) would otherwise flatten everything after it."""
    v = np.abs(values[np.isfinite(values)])
    if v.size == 0 or float(v.max()) == 0:
        return None
    e = 1.2 * float(v.max())
    return (-e, e)


def overview_eye(res: RunResult) -> tuple[Array, Array] | None:
    """(eye position, look target) in W of the whole-flight camera, framing the reference and
    the flown path (the viewer's default frames the scene bounds from too close and cuts a
    tall helix off); None when nothing finite was flown.

    The elevation follows the path's shape: flatness = vertical extent / horizontal extent;
    OVERVIEW_ELEVATION_RAD[0] at flatness >= 1 (a tall helix from the side), [1] at 0 (a flat
    figure-8 from above), linear between."""
    pts = np.vstack([res.p_ref[np.all(np.isfinite(res.p_ref), axis=1)],
                     res.p_W[np.all(np.isfinite(res.p_W), axis=1)]])
    if pts.shape[0] == 0:
        return None
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    extent = hi - lo
    size = float(np.max(extent))
    if not math.isfinite(size):
        return None
    horizontal = float(np.max(extent[:2]))
    flatness = min(1.0, float(extent[2]) / horizontal) if horizontal > 0 else 1.0
    low, high = OVERVIEW_ELEVATION_RAD
    elevation = high + (low - high) * flatness
    direction = np.array([math.cos(elevation) * math.cos(OVERVIEW_AZIMUTH_RAD),
                          math.cos(elevation) * math.sin(OVERVIEW_AZIMUTH_RAD),
                          math.sin(elevation)])
    centre = (lo + hi) / 2
    return centre + OVERVIEW_EYE_DISTANCE * max(size, 1.0) * direction, centre


def _overview_controls(res: RunResult) -> rrb.EyeControls3D | None:
    eye = overview_eye(res)
    if eye is None:
        return None
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, look_target=eye[1], position=eye[0],
                             eye_up=[0.0, 0.0, 1.0])


def _actuator_tabs(res: RunResult, ts: Callable[..., rrb.TimeSeriesView]) -> list[rrb.Grid]:
    """The Actuators tab when the plant keeps an actuator history (the MuJoCo plant, either
    mode, docs/design.md §12), and the Air tab in flapping mode."""
    act = res.extra.get("actuators")
    if act is None:
        return []
    views = [ts(f"plots/actuators/{name}", f"{name} ({'deg' if unit == 'rad' else unit})",
                corner=rrb.Corner2D.RightTop)
             for name, unit in zip(act["names"], act["units"], strict=True)]
    views += [ts("plots/residual/force", "residual force (N)"),
              ts("plots/residual/moment", "residual moment (N m)"),
              ts("plots/wing_power", "wing power, beat mean (W)")]
    tabs = [rrb.Grid(*views, grid_columns=4, name="Actuators")]
    if res.scenario.plant.mujoco.actuation == "flapping":
        tabs.append(rrb.Grid(ts("plots/air/airspeed", "airspeed (m/s)"),
                             ts("plots/air/angle_of_attack", "angle of attack (deg)"),
                             ts("plots/air/sideslip", "sideslip (deg)"),
                             grid_columns=3, name="Air"))
    return tabs


#: telemetry channels the LESO and MPC tabs draw already
_DRAWN_TELEMETRY = frozenset({"eso_z", "mpc_solve_s", "mpc_iterations", "mpc_fallback"})
#: a telemetry channel of more numbers per period than this is left to the data file
MAX_PLOTTED_TELEMETRY_SIZE = 16


def telemetry_plotted(res: RunResult) -> list[str]:
    """The controller's telemetry channels the Telemetry tab draws, as plots/telemetry/<name>:
    every channel the other tabs do not, a custom controller's included, of at most
    MAX_PLOTTED_TELEMETRY_SIZE numbers a period (all are in the histories' Parquet file)."""
    return [name for name, a in res.telemetry.items()
            if name not in _DRAWN_TELEMETRY
            and 1 <= math.prod(a.shape[1:]) <= MAX_PLOTTED_TELEMETRY_SIZE]


def build_blueprint(res: RunResult, active_tab: str = "Position") -> rrb.Blueprint:
    """The default layout: on top the whole flight, a close-up that follows the aircraft and
    the metrics / scenario documents; below, the time series in tabs (`active_tab` first
    shown: Position, Attitude, Force & moment, LESO, MPC, Estimation, Actuators, Air, Telemetry)."""

    def ts(origin: str, name: str, legend: bool = True,
           y_range: tuple[float, float] | None = None,
           corner: rrb.Corner2D = rrb.Corner2D.RightBottom) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(
            origin=origin, name=name, plot_legend=rrb.PlotLegend(corner, visible=legend),
            axis_y=rrb.ScalarAxis(range=y_range) if y_range else None)

    sc = res.scenario
    win = res.t >= sc.evaluation_start_s
    fitted = f", t ≥ {sc.evaluation_start_s:g} s"  # the y range fits the metrics window
    err = res.p_W - res.p_ref
    err_range = _fit_range(np.c_[err, np.linalg.norm(err, axis=1)][win])
    tabs: list[rrb.Container] = [
        rrb.Grid(*(ts(f"plots/position/{a}", f"{a} (m)") for a in AXES),
                 ts("plots/position_error", "error (m)" + (fitted if err_range else ""),
                    y_range=err_range),
                 grid_columns=4, name="Position"),
        rrb.Grid(*(ts(f"plots/attitude/{a}", f"{a} (deg)") for a in ANGLES), grid_columns=3,
                 name="Attitude"),
        rrb.Grid(ts("plots/force", "force F_B (N)"), ts("plots/moment", "moment M_B (N m)"),
                 ts("plots/saturation", "axes at limit", corner=rrb.Corner2D.RightTop),
                 grid_columns=3, name="Force & moment"),
    ]
    eso_z = res.telemetry.get("eso_z")
    if eso_z is not None and np.isfinite(eso_z[:, :, 2]).any():
        views = []
        for i, a in enumerate(AXES):
            rng = _fit_range(np.c_[eso_z[:, i, 2], res.disturbance_true[:, i]][win])
            views.append(ts(f"plots/eso/{a}", f"LESO {a} (m/s²)" + (fitted if rng else ""),
                            y_range=rng))
        tabs.append(rrb.Grid(*views, grid_columns=3, name="LESO"))
    solve_s = res.telemetry.get("mpc_solve_s")
    if solve_s is not None and np.isfinite(solve_s).any():
        tabs.append(rrb.Grid(ts("plots/mpc/solve_time_us", "solve time (µs)", False),
                             ts("plots/mpc/iterations", "iterations", False),
                             ts("plots/mpc/fallbacks", "fallbacks so far", False),
                             grid_columns=3, name="MPC"))
    if res.extra.get("imu_t") is not None:  # an IMU flew: estimate vs truth (§13)
        tabs.append(rrb.Grid(
            ts("plots/estimation/position_error", "position estimate - truth (m)"),
            ts("plots/estimation/velocity_error", "velocity estimate - truth (m/s)"),
            ts("plots/estimation/attitude_error", "attitude estimate - truth (deg)"),
            ts("plots/imu/gyro", "IMU gyro (rad/s), one reading per period"),
            ts("plots/imu/accel", "IMU accelerometer (m/s²), one reading per period"),
            grid_columns=3, name="Estimation"))
    tabs += _actuator_tabs(res, ts)
    channels = telemetry_plotted(res)
    if channels:  # the controller's own signals, a custom controller's included
        tabs.append(rrb.Grid(*(ts(f"plots/telemetry/{name}", name) for name in channels),
                             grid_columns=min(4, len(channels)), name="Telemetry"))
    names = [str(t.name) for t in tabs]
    overview = rrb.Spatial3DView(
        origin="world", contents=["$origin/**", f"-{CHASE_CAMERA}/**"],
        name="flight: reference grey, flown blue",
        eye_controls=_overview_controls(res))
    close_up = rrb.Spatial3DView(
        origin="world", contents=["$origin/**", f"-{MARKER}"],
        name=close_up_title(res),
        eye_controls=rrb.EyeControls3D(tracking_entity=CHASE_CAMERA))
    docs = rrb.Tabs(rrb.TextDocumentView(origin="metrics", name="metrics"),
                    rrb.TextDocumentView(origin="scenario", name="scenario"))
    return rrb.Blueprint(
        rrb.Vertical(rrb.Horizontal(overview, close_up, docs, column_shares=[2, 2, 1.5]),
                     rrb.Tabs(*tabs, active_tab=names.index(active_tab)
                              if active_tab in names else 0),
                     row_shares=[3, 2]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
    )
