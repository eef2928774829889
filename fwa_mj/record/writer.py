"""Writing a run's recording (:func:`write_recording`): every entity but the blueprint, the
time columns, and the Ctrl-C handling that keeps the file verifiable (see the package
docstring for the entity paths and the file's life as ``<file>.partial``).
"""

from __future__ import annotations

import errno
import json
import math
import os
import re
import signal
import threading
import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
import rerun as rr  # at import time: a Ctrl-C while writing must not land in a lazy import
import yaml
from numpy.typing import NDArray

from fwa_mj.config import Scenario
from fwa_mj.metrics import saturation_axes
from fwa_mj.outputs import OutputError
from fwa_mj.plants.mujoco.model.files import model_file
from fwa_mj.record.blueprint import (
    ANGLES,
    AXES,
    CHASE_CAMERA,
    MARKER,
    TIMELINE,
    arrow_vectors,
    arrows_drawn,
    build_blueprint,
)
from fwa_mj.record.geometry import (
    AircraftModel,
    GeomSet,
    aircraft_poses,
    load_actuated_model,
    load_aircraft_model,
)
from fwa_mj.rotations import quat_wxyz_to_xyzw
from fwa_mj.scenario import scenario_hash, scenario_to_dict
from fwa_mj.sim import RunResult

Array = NDArray[np.float64]

__all__ = ["APPLICATION_ID", "DEFAULT_POSE_RATE_HZ", "FORCE_ARROW_M_PER_N",
           "DISTURBANCE_ARROW_M_PER_MPS2", "WIND_ARROW_M_PER_MPS", "CHASE_CAMERA_OFFSET_M",
           "CHASE_CAMERA_FOV_Y_RAD", "REFERENCE_PATH_POINTS", "REFERENCE_DASHES",
           "FLOWN_PATH_RADIUS_PX", "REFERENCE_PATH_RADIUS_PX", "recording_id", "Writer",
           "write_recording", "reference_dashes"]

APPLICATION_ID = "fwa-mj"
DEFAULT_POSE_RATE_HZ = 60.0
#: arrow lengths in the 3-D view: metres per newton, per m/s^2 and per m/s
FORCE_ARROW_M_PER_N = 0.05
DISTURBANCE_ARROW_M_PER_MPS2 = 1.0
WIND_ARROW_M_PER_MPS = 0.1
#: the chase camera of the close-up view: its offset from the aircraft in W (fixed in W, so
#: the view turns with the path, not with the aircraft's yaw), m, and its vertical field of view
CHASE_CAMERA_OFFSET_M = np.array([-1.2, -1.5, 0.7])
CHASE_CAMERA_FOV_Y_RAD = math.radians(50.0)
#: at most this many points on the static reference line
REFERENCE_PATH_POINTS = 600
#: how long closing the file sink may take before the write counts as failed, s
FLUSH_TIMEOUT_S = 30.0
#: the reference is drawn dashed, thinner than the flown path (screen-space pixels): two line
#: strips lying on each other z-fight into alternating stripes; a thin dashed grey line over
#: or under a wider blue one reads as "reference on the path" from every side
REFERENCE_DASHES = 240
REFERENCE_PATH_RADIUS_PX = 1.0
FLOWN_PATH_RADIUS_PX = 2.5
_NS_PER_S = 1e9
_MAX = rr.components.AggregationPolicy.Max

_BLUE, _ORANGE, _GREEN, _GREY, _RED = ((31, 119, 180), (255, 127, 14), (44, 160, 44),
                                       (150, 150, 150), (214, 39, 40))
_AXIS_COLORS = ((214, 39, 40), (44, 160, 44), (31, 119, 180))  # x red, y green, z blue


def reference_path(res: RunResult) -> Array:
    """(m, 3) the recorded reference, decimated to at most REFERENCE_PATH_POINTS points."""
    ok = np.all(np.isfinite(res.p_ref), axis=1)
    pts = res.p_ref[ok]
    if pts.shape[0] > REFERENCE_PATH_POINTS:
        pts = pts[np.linspace(0, pts.shape[0] - 1, REFERENCE_PATH_POINTS).round().astype(int)]
    return pts


def reference_dashes(path: Array, dashes: int = REFERENCE_DASHES) -> list[Array]:
    """The polyline `path` (m, 3) cut into `dashes` dashes of equal arc length with equal gaps
    between them (each dash a list of >= 2 points: the path's own points inside it and its
    two ends interpolated); [path] when it is too short to dash."""
    if path.shape[0] < 2:
        return [path]
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]
    total = float(s[-1])
    if not total > 0:
        return [path]
    period = total / dashes
    out = []
    for k in range(dashes):
        a, b = k * period, (k + 0.5) * period
        inside = (s > a) & (s < b)
        ends = [np.array([np.interp(x, s, path[:, i]) for i in range(3)]) for x in (a, b)]
        out.append(np.vstack([ends[0], path[inside], ends[1]]))
    return out


def _model_path(sc: Scenario) -> Path:
    """The MJCF file whose geometry draws the aircraft (the MuJoCo plant's model, on either
    plant)."""
    return model_file(sc.plant.mujoco.model)



def _drawn_model(res: RunResult, model_path: Path | None) -> AircraftModel:
    """The aircraft drawn: the MJCF's; when the plant posed the tail surfaces apart
    (``surface_poses``), the model as the actuation mode built it, with those surfaces as
    bodies of their own (the plain file's if that one does not load)."""
    sc = res.scenario
    path = model_path if model_path is not None else _model_path(sc)
    if res.extra.get("surface_poses") and Path(path).is_file():
        try:
            return load_actuated_model(Path(path), sc)
        except ValueError:
            pass  # drawn as the file is, the surfaces fixed on the tail
    return load_aircraft_model(path, sc.aircraft)


def _running_mean(x: Array, n: int) -> Array:
    """(m, k) the mean of each column over the last n rows (fewer at the start); NaN rows
    stay NaN and are not averaged in."""
    ok = np.isfinite(x)
    c = np.cumsum(np.where(ok, x, 0.0), axis=0)
    k = np.cumsum(ok, axis=0)
    c = np.vstack([np.zeros((1, x.shape[1])), c])
    k = np.vstack([np.zeros((1, x.shape[1])), k])
    lo = np.maximum(np.arange(1, x.shape[0] + 1) - n, 0)
    hi = np.arange(1, x.shape[0] + 1)
    cnt = k[hi] - k[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (c[hi] - c[lo]) / cnt
    return np.where(ok, out, np.nan)


def _filled(poses: Mapping[str, Any]) -> dict[str, Array]:
    """Each (n, 7) pose history with its rows not flown (NaN, the last row of a diverged run)
    holding the last flown pose (the identity before any)."""
    out = {}
    for name, pose in poses.items():
        p = np.array(pose, float)
        ok = np.all(np.isfinite(p), axis=1)
        idx = np.maximum.accumulate(np.where(ok, np.arange(p.shape[0]), -1))
        ident = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        out[name] = np.where((idx >= 0)[:, None], p[np.maximum(idx, 0)], ident)
    return out


# ------------------------------------------------------------------------------ recording


def recording_id(res: RunResult) -> str:
    """A UUID derived from the run: the resolved scenario (seed, plant and controller
    included), its exit status and length; the same run gives the same id."""
    key = f"{scenario_hash(res.scenario)}:{res.status.value}:{res.n}"
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"fwa-mj:{key}"))


def _time_column(t: Array) -> rr.TimeColumn:
    ns = np.round(np.asarray(t, float) * _NS_PER_S).astype(np.int64)
    return rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))


def _pose_rows(t: Array, rate_hz: float, ts: float) -> NDArray[np.int64]:
    """Control rows (period ts) nearest to the pose instants j / rate_hz; every row if the
    rate is at least the control rate."""
    n = t.size
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if rate_hz * ts >= 1.0:
        return np.arange(n, dtype=np.int64)
    want = np.arange(0.0, float(t[-1]) + 0.5 / rate_hz, 1.0 / rate_hz)
    return np.unique(np.clip(np.round(want / ts).astype(np.int64), 0, n - 1))


def _rgba8(rgba: Sequence[float] | Array) -> list[int]:
    return [int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in rgba]



def yaw_reference_unwrapped(yaw: Any, yaw_ref: Any) -> Any:
    """The yaw reference on the branch the flown yaw is drawn on: the flown yaw is unwrapped
    (continuous through +-180 deg), a controller's yaw reference need not be, and a wrapped
    reference beside an unwrapped yaw draws a 360 deg sawtooth where the two agree. The finite
    samples are unwrapped in time and shifted by whole turns so that the first lies within half
    a turn of the flown yaw there; NaN stays NaN. Only the drawing: metrics compare wrapped
    differences (fwa_mj/metrics.py)."""
    yaw = np.asarray(yaw, dtype=float)
    out = np.array(yaw_ref, dtype=float)
    ok = np.isfinite(out)
    if not ok.any():
        return out
    idx = np.flatnonzero(ok)
    unwrapped = np.unwrap(out[idx])
    j = idx[0]
    if math.isfinite(yaw[j]):
        unwrapped += 2.0 * math.pi * round((yaw[j] - unwrapped[0]) / (2.0 * math.pi))
    out[idx] = unwrapped
    return out

class Writer:
    """Holds the stream and the run; one method per group of entities."""

    def __init__(self, rec: rr.RecordingStream, res: RunResult, pose_rate_hz: float):
        self.rec, self.res, self.sc = rec, res, res.scenario
        self.time = _time_column(res.t)
        self.pose_rows = _pose_rows(res.t, pose_rate_hz, self.sc.control_period_s)
        self.pose_time = _time_column(res.t[self.pose_rows])

    def series(self, path: str, values: Array, names: Sequence[str],
               colors: Sequence[Sequence[int]], widths: Sequence[float] | None = None,
               aggregation: rr.components.AggregationPolicy | None = None) -> bool:
        """(n, k) values as k named lines at the control rate; rows with a non-finite value are
        left out; nothing is logged when no row is finite. aggregation: how the viewer merges
        samples when zoomed out ("max" keeps spikes and counts visible)."""
        if self.res.n == 0:  # stopped before its first period: nothing to plot
            return False
        values = np.asarray(values, float).reshape(self.res.n, -1)
        ok = np.all(np.isfinite(values), axis=1)
        if not ok.any():
            return False
        self.rec.log(path, rr.SeriesLines(names=list(names), colors=[list(c) for c in colors],
                                          widths=list(widths) if widths else None,
                                          aggregation_policy=aggregation),
                     static=True)
        time = self.time if ok.all() else _time_column(self.res.t[ok])
        self.rec.send_columns(path, indexes=[time],
                              columns=rr.Scalars.columns(scalars=values[ok]))
        return True

    # ---- static scene
    def scene(self, model: AircraftModel) -> None:
        rec, res = self.rec, self.res
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        dashes = reference_dashes(reference_path(res))
        rec.log("world/reference_path", rr.LineStrips3D(
            dashes, colors=[_GREY], radii=[-REFERENCE_PATH_RADIUS_PX],
            labels=["reference"], show_labels=False), static=True)
        flown = res.p_W[np.all(np.isfinite(res.p_W), axis=1)]
        if flown.shape[0]:
            rec.log("world/flown_path", rr.LineStrips3D(
                [flown], colors=[_BLUE], radii=[-FLOWN_PATH_RADIUS_PX], labels=["flown"],
                show_labels=False), static=True)
        # no body axes: their green y axis read as the wind arrow; the geometry shows attitude
        for name, gs in model.geoms.items():
            self._geometry(f"world/aircraft/{name}", gs)

    def _geometry(self, base: str, gs: GeomSet) -> None:
        log = self.rec.log
        xyzw = quat_wxyz_to_xyzw
        if gs.boxes:
            c, q, h, col = zip(*gs.boxes, strict=True)
            log(f"{base}/boxes", rr.Boxes3D(centers=np.array(c), half_sizes=np.array(h),
                                            quaternions=xyzw(np.array(q)),
                                            colors=[_rgba8(x) for x in col],
                                            fill_mode="solid"), static=True)
        if gs.ellipsoids:
            c, q, h, col = zip(*gs.ellipsoids, strict=True)
            log(f"{base}/ellipsoids", rr.Ellipsoids3D(
                centers=np.array(c), half_sizes=np.array(h), quaternions=xyzw(np.array(q)),
                colors=[_rgba8(x) for x in col], fill_mode="solid"), static=True)
        if gs.capsules:
            c, q, L, r, col = zip(*gs.capsules, strict=True)
            log(f"{base}/capsules", rr.Capsules3D(
                translations=np.array(c), quaternions=xyzw(np.array(q)), lengths=list(L),
                radii=list(r), colors=[_rgba8(x) for x in col], fill_mode="solid"),
                static=True)
        if gs.cylinders:
            c, q, L, r, col = zip(*gs.cylinders, strict=True)
            log(f"{base}/cylinders", rr.Cylinders3D(
                centers=np.array(c), quaternions=xyzw(np.array(q)), lengths=list(L),
                radii=list(r), colors=[_rgba8(x) for x in col], fill_mode="solid"),
                static=True)
        for i, (verts, faces, rgba) in enumerate(gs.meshes):
            log(f"{base}/mesh{i}", rr.Mesh3D(vertex_positions=verts, triangle_indices=faces,
                                             albedo_factor=_rgba8(rgba)), static=True)

    # ---- poses and arrows at the pose rate
    def poses(self, model: AircraftModel) -> None:
        res, rows = self.res, self.pose_rows
        if rows.size == 0:
            return
        t = res.t[rows]
        stroke = res.extra.get("stroke_angle_rad")  # the wing schedule, if the plant drew one
        pos, quat = aircraft_poses(model, res.p_W[rows], res.q_WB[rows],
                                   np.zeros(t.size) if stroke is None else stroke[rows])
        given: Mapping[str, Any] = {**(res.extra.get("body_poses") or {}),
                                    **_filled(res.extra.get("surface_poses") or {})}
        for k, name in enumerate(model.bodies):
            if name in given:  # the MuJoCo plant's own body poses [x y z qw qx qy qz]
                pose = np.asarray(given[name], float)[rows]
                p, q = pose[:, :3], pose[:, 3:7]
            else:
                p, q = pos[:, k], quat[:, k]
            self.rec.send_columns(f"world/aircraft/{name}", indexes=[self.pose_time],
                                  columns=rr.Transform3D.columns(
                                      translation=p, quaternion=quat_wxyz_to_xyzw(q)))
        self._chase_camera(res.p_W[rows])
        self.rec.send_columns("world/reference_point", indexes=[self.pose_time],
                              columns=rr.Points3D.columns(positions=res.p_ref[rows]))
        self.rec.send_columns(MARKER, indexes=[self.pose_time],
                              columns=rr.Points3D.columns(positions=res.p_W[rows]))
        # negative radii are screen-space points: visible at any zoom
        for path, col, label in (("world/reference_point", _GREY, "reference now"),
                                 (MARKER, _BLUE, "aircraft now")):
            self.rec.log(path, rr.Points3D.from_fields(colors=[col], radii=[-5.0],
                                                       labels=[label], show_labels=False),
                         static=True)
        vecs = arrow_vectors(res, rows)
        style = {"force": (FORCE_ARROW_M_PER_N, _RED,
                           f"commanded force ({FORCE_ARROW_M_PER_N:g} m per N)"),
                 "disturbance": (DISTURBANCE_ARROW_M_PER_MPS2, _ORANGE,
                                 f"disturbance o1 ({DISTURBANCE_ARROW_M_PER_MPS2:g} m per "
                                 f"m/s^2)"),
                 "wind": (WIND_ARROW_M_PER_MPS, _GREEN,
                          f"wind ({WIND_ARROW_M_PER_MPS:g} m per m/s)")}
        for arrow in arrows_drawn(res):  # only what the run has (the view's title says so)
            path = arrow.name
            scale, col, label = style[path]
            vec = vecs[path] * scale
            ok = np.all(np.isfinite(vec), axis=1)
            vec = np.where(ok[:, None], vec, 0.0)
            self.rec.log(f"world/arrows/{path}", rr.Arrows3D.from_fields(
                colors=[col], radii=[0.008], labels=[label], show_labels=False), static=True)
            self.rec.send_columns(f"world/arrows/{path}", indexes=[self.pose_time],
                                  columns=rr.Arrows3D.columns(vectors=vec,
                                                              origins=res.p_W[rows]))

    def _chase_camera(self, p_W: Array) -> None:
        """A pinhole camera at a fixed W offset from the aircraft, looking at it: the close-up
        view tracks it (the viewer tracks a camera's pose exactly; other entities it frames by
        their own bounds, which for the fuselage is far too close)."""
        eye = p_W + CHASE_CAMERA_OFFSET_M
        f = -CHASE_CAMERA_OFFSET_M / np.linalg.norm(CHASE_CAMERA_OFFSET_M)
        right = np.cross(f, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        R_W_cam = np.column_stack([right, np.cross(f, right), f])  # camera axes RDF in W
        self.rec.log(CHASE_CAMERA, rr.Pinhole(fov_y=CHASE_CAMERA_FOV_Y_RAD, aspect_ratio=1.6,
                                              camera_xyz=rr.ViewCoordinates.RDF,
                                              image_plane_distance=0.05,
                                              color=[0, 0, 0, 0], line_width=0.0),
                     static=True)  # no frustum lines: the view looks through it
        self.rec.send_columns(CHASE_CAMERA, indexes=[self.pose_time],
                              columns=rr.Transform3D.columns(
                                  translation=eye,
                                  mat3x3=np.broadcast_to(R_W_cam, (eye.shape[0], 3, 3))))

    # ---- time series at the control rate
    def plots(self) -> None:
        res, sc = self.res, self.sc
        for i, a in enumerate(AXES):
            self.series(f"plots/position/{a}", np.c_[res.p_W[:, i], res.p_ref[:, i]],
                        [f"{a}", f"{a} reference"], [_BLUE, _GREY], [2.0, 1.5])
        err = res.p_W - res.p_ref
        self.series("plots/position_error", np.c_[err, np.linalg.norm(err, axis=1)],
                    ["x", "y", "z", "norm"], [*_AXIS_COLORS, (0, 0, 0)], [1.5, 1.5, 1.5, 2.5])
        ref = res.euler_ref.copy()
        ref[:, 2] = yaw_reference_unwrapped(res.euler[:, 2], ref[:, 2])
        deg_e, deg_r = np.degrees(res.euler), np.degrees(ref)
        for i, a in enumerate(ANGLES):
            self.series(f"plots/attitude/{a}", np.c_[deg_e[:, i], deg_r[:, i]],
                        [a, f"{a} reference"], [_BLUE, _GREY], [2.0, 1.5])
        lim = sc.plant.limits
        for what, cmd, limit in (("force", res.F_cmd, lim.force_N),
                                 ("moment", res.M_cmd, lim.moment_Nm)):
            self.series(f"plots/{what}/commanded", cmd, [f"{a} commanded" for a in AXES],
                        _AXIS_COLORS, [1.5] * 3)
            self._limits(f"plots/{what}/limit", np.asarray(limit, float))
        F_sat, M_sat = saturation_axes(res)
        sat = np.c_[F_sat.sum(axis=1), M_sat.sum(axis=1)]
        self.series("plots/saturation", sat, ["force axes at the limit",
                                              "moment axes at the limit"], [_RED, _BLUE],
                    aggregation=_MAX)
        eso_z = res.telemetry.get("eso_z")  # the LADRC's LESO states, when it flew
        if eso_z is not None:
            for i, a in enumerate(AXES):
                self.series(f"plots/eso/{a}", np.c_[eso_z[:, i, 2], res.disturbance_true[:, i]],
                            [f"{a} LESO z3", f"{a} true"], [_ORANGE, _GREY], [2.0, 1.5])
        solve_s = res.telemetry.get("mpc_solve_s")
        if solve_s is not None and np.isfinite(solve_s).any():
            has = np.isfinite(solve_s)
            self.series("plots/mpc/solve_time_us", solve_s * 1e6, ["solve time (µs)"],
                        [_BLUE], aggregation=_MAX)
            iters = res.telemetry["mpc_iterations"]
            self.series("plots/mpc/iterations", np.where(has, iters, np.nan),
                        ["iterations"], [_GREEN], aggregation=_MAX)
            self.series("plots/mpc/fallbacks", np.cumsum(res.telemetry["mpc_fallback"]),
                        ["fallbacks so far"], [_RED], aggregation=_MAX)

        self.estimation()
        self.actuators()

    def actuators(self) -> None:
        """Each actuator's command against what it achieved, with its range (the actuation
        mode's ``actuators`` history; angles in degrees), the residual wrench the actuators
        could not give, and the wings' mechanical power averaged over a beat of the nominal
        frequency (a period's power swings with the wing's phase; docs/design.md §12)."""
        act = self.res.extra.get("actuators")
        if act is None or self.res.n == 0:
            return
        t = np.array([self.res.t[0], self.res.t[-1]])
        for i, name in enumerate(act["names"]):
            scale = 180.0 / np.pi if act["units"][i] == "rad" else 1.0
            self.series(f"plots/actuators/{name}",
                        np.c_[act["command"][:, i], act["achieved"][:, i]] * scale,
                        ["commanded", "achieved"], [_GREY, _BLUE], [1.5, 2.0])
            bounds = np.array([act["lower"][i], act["upper"][i]]) * scale
            path = f"plots/actuators/{name}/range"
            self.rec.log(path, rr.SeriesLines(names=["lower", "upper"], colors=[_RED, _RED],
                                              widths=[1.0, 1.0]), static=True)
            self.rec.send_columns(path, indexes=[_time_column(t)],
                                  columns=rr.Scalars.columns(scalars=np.tile(bounds, (2, 1))))
        resid = np.asarray(act["residual"], float)
        self.series("plots/residual/force", resid[:, 0:3], [f"F{a}" for a in AXES],
                    _AXIS_COLORS)
        self.series("plots/residual/moment", resid[:, 3:6], [f"M{a}" for a in AXES],
                    _AXIS_COLORS)
        beat = max(1, int(round(1.0 / (self.sc.aircraft.flap_frequency_hz
                                       * self.sc.control_period_s))))
        self.series("plots/wing_power", _running_mean(np.asarray(act["wing_power_W"], float),
                                                      beat),
                    ["left wing", "right wing"], [_RED, _GREEN])

    def estimation(self) -> None:
        """The estimate the controller flew on against the truth (only when an estimator
        other than the chain's truth flew: the run has IMU readings), and the IMU's raw
        readings decimated to the control rate (every reading of period k's first sample;
        docs/design.md §13)."""
        res = self.res
        imu_t = res.extra.get("imu_t")
        if imu_t is None or res.n == 0:
            return
        v_hat = res.extra.get("meas_v_W")
        pairs = [("position", res.meas_p, res.p_W, 1.0), ("attitude", res.meas_euler,
                                                          res.euler, 180.0 / np.pi)]
        if v_hat is not None:
            pairs.insert(1, ("velocity", v_hat, res.v_W, 1.0))
        for what, est, true, scale in pairs:
            err = (est - true) * scale
            if what == "attitude":
                err = (err + 180.0) % 360.0 - 180.0
            self.series(f"plots/estimation/{what}_error", err,
                        [f"{a} estimate - truth" for a in (ANGLES if what == "attitude"
                                                          else AXES)], _AXIS_COLORS)
        # one raw IMU reading per control period (the first of each period), on its own time
        k = np.clip(np.searchsorted(imu_t, res.t), 0, imu_t.size - 1)
        for name, key in (("gyro", "imu_gyro_B"), ("accel", "imu_accel_B")):
            vals = np.asarray(res.extra[key], float)[k]
            self.series(f"plots/imu/{name}", vals, [f"{name} {a}" for a in AXES],
                        _AXIS_COLORS)

    def _limits(self, path: str, limit: Array) -> None:
        """+/- limit lines over the run (two rows: start and end); one pair when the axes share
        a limit."""
        res = self.res
        if res.n == 0:
            return
        same = bool(np.all(limit == limit[0]))
        vals = np.array([limit[0], -limit[0]]) if same else np.ravel(np.c_[limit, -limit])
        names = (["limit", "-limit"] if same else
                 [f"{s}{a} limit" for a in AXES for s in ("+", "-")])
        colors = [_GREY] * 2 if same else [c for c in _AXIS_COLORS for _ in range(2)]
        t = np.array([res.t[0], res.t[-1]])
        self.rec.log(path, rr.SeriesLines(names=names, colors=[list(c) for c in colors],
                                          widths=[1.0] * len(names)), static=True)
        self.rec.send_columns(path, indexes=[_time_column(t)],
                              columns=rr.Scalars.columns(scalars=np.tile(vals, (2, 1))))

    # ---- documents
    def scenario_doc(self, model: AircraftModel) -> None:
        sc = self.sc
        dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml when present: 10x
        text = yaml.dump(scenario_to_dict(sc), Dumper=dumper, sort_keys=False,
                         allow_unicode=True)
        head = (f"# {sc.name}\n\n{sc.description}\n\nplant **{sc.plant.kind}**, controller "
                f"**{sc.controller.kind}**, seed {sc.seed}; geometry: {model.source}")
        if "body_poses" not in self.res.extra:
            head += ("; the wings are posed from the flapping schedule (on the reduced plant "
                     "the flapping is drawn, not simulated)")
        self.rec.log("scenario", rr.TextDocument(f"{head}\n\n```yaml\n{text}```\n",
                                                 media_type="text/markdown"), static=True)


def _log_metrics(rec: rr.RecordingStream, metrics: Mapping[str, Any], note: str = "") -> None:
    """metrics.json under two short tables of the numbers read first: per axis (x / roll, ...)
    and overall. Narrow on purpose: the panel is a fifth of the screen wide, and a row too
    wide for it is cut off."""
    m = metrics

    def num(v: Any, unit: str = "", fmt: str = ".3g") -> str:
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            return "n/a"
        return f"{v:{fmt}}{unit}"

    def deg(v: Any) -> Any:
        return math.degrees(v) if isinstance(v, float) else None

    win = m.get("evaluation_start_s")
    rmse, peak = m.get("position_rmse_m") or {}, m.get("position_max_error_m") or {}
    att = m.get("attitude_rmse_rad") or {}
    ctl, mpc = m.get("control") or {}, m.get("mpc") or {}
    per_axis = [("position RMSE (m)", [num(rmse.get(a)) for a in AXES]),
                ("attitude RMSE (°)", [num(deg(att.get(a)), fmt=".2g") for a in ANGLES])]
    eso = (m.get("eso") or {}).get("z3_rmse_mps2")
    if eso:
        per_axis.append(("LESO z3 RMSE (m/s²)", [num(eso.get(a), fmt=".2g") for a in AXES]))
    rows = [("position RMSE", num(rmse.get("norm"), " m")),
            ("max error", num(peak.get("norm"), " m")),
            ("saturated", num(ctl.get("saturation_fraction"), " of steps", ".1%")),
            ("force RMS", num(ctl.get("force_rms_N"), " N")),
            ("torque RMS", num(ctl.get("torque_rms_Nm"), " N m"))]
    if mpc:
        rows += [("MPC solve median / p99", f"{num(mpc.get('median_solve_us'), '', '.0f')} / "
                                            f"{num(mpc.get('p99_solve_us'), ' µs', '.0f')}"),
                 ("MPC fallbacks", num(mpc.get("fallbacks"), "", "d"))]
    rows.append(("wall time", f"{num(m.get('wall_s'), ' s')} ({num(m.get('realtime_factor'))}"
                              f"× real time)"))
    title = f"# {m.get('status', '?')}" + (f": {m['reason']}" if m.get("reason") else "")
    axis_table = "\n".join(["| | x / roll | y / pitch | z / yaw |", "|---|---|---|---|",
                            *(f"| {k} | {' | '.join(v)} |" for k, v in per_axis)])
    table = "\n".join(["| | |", "|---|---|", *(f"| {k} | {v} |" for k, v in rows)])
    head = (f"{title}\n\nt_end {num(m.get('t_end_s'), ' s')}; errors over t ≥ "
            f"{num(win, ' s')}\n\n{table}\n\n{axis_table}")
    if note:
        head = f"**{note}**\n\n{head}"
    body = json.dumps(m, indent=2, allow_nan=False)
    rec.log("metrics", rr.TextDocument(f"{head}\n\n```json\n{body}\n```\n",
                                       media_type="text/markdown"), static=True)


class _HeldSigint:
    """Holds a Ctrl-C back from hold() until release(), which raises it then (main thread
    only: elsewhere Python delivers no signals anyway). Used where an interrupt would leave a
    file without its footer, or no file at all."""

    def __init__(self) -> None:
        self.caught = False
        self._old: Any = None
        self._active = False

    def hold(self) -> _HeldSigint:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._catch)
            self._active = True
        return self

    def _catch(self, signum: int, frame: FrameType | None) -> None:
        self.caught = True

    def release(self, raise_held: bool = True) -> None:
        if self._active:
            signal.signal(signal.SIGINT, self._old if self._old is not None
                          else signal.default_int_handler)
            self._active = False
        if self.caught and raise_held:
            self.caught = False
            raise KeyboardInterrupt

    def __enter__(self) -> _HeldSigint:
        return self.hold()

    def __exit__(self, exc_type: type[BaseException] | None, *rest: object) -> None:
        self.release(raise_held=exc_type is None)


def _sink_error(exc: BaseException, partial: Path) -> OSError:
    """The file sink's failure as an OSError with its errno where Rerun names one (it reports
    a full disk as 'No space left on device (os error 28)')."""
    found = re.search(r"os error (\d+)", str(exc))
    code = int(found.group(1)) if found else errno.EIO
    if not found:  # the sink's thread logs the OS error and the binding says only "shut down"
        try:
            if os.statvfs(partial.parent).f_bavail == 0:
                code = errno.ENOSPC
        except OSError:
            pass
    detail = "" if code == errno.ENOSPC else f" (the Rerun file sink: {exc})"
    return OSError(code, f"{os.strerror(code)}{detail}", str(partial))


def _close(rec: rr.RecordingStream, partial: Path) -> None:
    """Flush and close the file sink (which writes the footer, docs/design.md §11) within
    FLUSH_TIMEOUT_S: the sink's thread can block on a full or stalled disk, and the run must
    end with a message then, not hang. Raises OSError (errno of the sink's error, or
    ETIMEDOUT)."""
    try:
        rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
    except Exception as exc:  # the binding raises RuntimeError with the sink's message
        raise _sink_error(exc, partial) from exc
    failure: list[BaseException] = []

    def disconnect() -> None:
        try:
            rec.disconnect()
        except BaseException as exc:  # reported by the caller's thread
            failure.append(exc)

    closer = threading.Thread(target=disconnect, name="fwa-mj-rrd-close", daemon=True)
    closer.start()
    closer.join(FLUSH_TIMEOUT_S)
    if closer.is_alive():
        rr.unregister_shutdown()  # its at-exit flush would block on the same sink: skip it
        raise OSError(errno.ETIMEDOUT, f"the recording was not closed within "
                                       f"{FLUSH_TIMEOUT_S:g} s (a full or stalled disk?)",
                      str(partial))
    if failure:
        raise _sink_error(failure[0], partial) from failure[0]


def write_recording(res: RunResult, metrics: Mapping[str, Any], path: str | Path, *,
                    pose_rate_hz: float = DEFAULT_POSE_RATE_HZ,
                    model_path: Path | None = None, active_tab: str = "Position") -> Path:
    """Write the run's recording to `path` (an .rrd) atomically, headless; returns the path.

    pose_rate_hz: aircraft poses and arrows per simulated second (series are at the control
    rate). model_path: the MJCF whose geoms are drawn (default: the scenario's
    plant.mujoco.model; built-in shapes if it is missing). active_tab: the tab of plots the
    viewer opens on (:func:`fwa_mj.record.blueprint.build_blueprint`).

    The file is written as `<path>.partial` and renamed once closed. A Ctrl-C is held back
    until the file is open (a fraction of a second); after that it cuts the writing short:
    what was written (always including the metrics document, marked truncated) is closed,
    kept under `path`, and the interrupt re-raised. Any other error removes the partial file;
    a file sink that fails or stalls (full disk) raises OSError within FLUSH_TIMEOUT_S.
    """
    if not pose_rate_hz > 0 or not math.isfinite(pose_rate_hz):
        raise ValueError(f"pose_rate_hz: expected a finite number > 0, got {pose_rate_hz!r}")
    path = Path(path)
    partial = path.with_name(path.name + ".partial")
    sc = res.scenario
    guard = _HeldSigint().hold()
    try:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id(res))
        if not rr.is_enabled(rec):
            raise OutputError(f"{path}: Rerun logging is disabled (RERUN environment "
                              f"variable); unset it or pass --no-record")
        partial.unlink(missing_ok=True)
        try:
            rec.save(partial, default_blueprint=build_blueprint(res, active_tab))
        except RuntimeError as exc:  # the binding's error for a file it cannot create
            raise _sink_error(exc, partial) from exc
    except BaseException:
        guard.release(raise_held=False)
        partial.unlink(missing_ok=True)
        raise
    keep = False
    try:
        guard.release()  # a Ctrl-C held until now is raised here, with the file open
        _log_metrics(rec, metrics)  # first: every recording, even a truncated one, has them
        rec.send_recording_name(f"{sc.name}-{sc.plant.kind}-{sc.controller.kind}")
        model = _drawn_model(res, model_path)
        w = Writer(rec, res, pose_rate_hz)
        w.scene(model)
        w.scenario_doc(model)
        w.plots()
        w.poses(model)
        keep = True
    except KeyboardInterrupt:
        keep = True  # what was written is a valid, shorter recording: close it and keep it
        with _HeldSigint():
            _log_metrics(rec, metrics, note="recording truncated: interrupted while it was "
                                            "written")
        raise
    finally:
        with _HeldSigint():
            try:
                _close(rec, partial)
            except BaseException:
                partial.unlink(missing_ok=True)
                raise
            if keep:
                os.replace(partial, path)
            else:
                partial.unlink(missing_ok=True)
    return path

