"""Rerun recordings of a run: the one module that imports rerun (issue #4; SPEC §1, §11).

A passive sink, like ``mujoco.viewer.launch_passive`` where the caller owns the loop: the run is
over when :func:`write_recording` sees it, and the recording is built from the
:class:`~fwa_mj.sim.RunResult` histories alone. Every time series goes in one
``send_columns`` call per entity (SPEC §11: ~10 µs per frame against 270-720 µs for ``log``
per frame); the aircraft geometry, the reference path and the flown path are logged once as
static; the aircraft is posed at ``pose_rate_hz`` per simulated second.

Entity paths (timeline ``sim_time``, a duration from the start of the run):

    world                          ViewCoordinates RIGHT_HAND_Z_UP (static; SPEC §1: W is z up)
    world/reference_path           LineStrips3D, the whole reference over the scenario (static)
    world/flown_path               LineStrips3D, the true position over the run (static)
    world/reference_point          Points3D, the reference now (pose rate)
    world/aircraft_now             Points3D, the aircraft's position now (pose rate)
    world/aircraft/<body>          Transform3D of each MJCF body in W (pose rate): the MuJoCo
                                   plant's own body poses when it keeps them, else the
                                   fuselage at (p_W, q_WB) and the wings on the stroke schedule;
                                   the root body also carries TransformAxes3D (static)
    world/aircraft/<body>/<kind>   its geoms: boxes, ellipsoids, capsules, cylinders, mesh<i>
                                   (static, in the body frame)
    world/chase_camera             Pinhole + Transform3D (pose rate): the close-up view's eye
    world/arrows/force             commanded force R_WB F_cmd at the aircraft (pose rate)
    world/arrows/disturbance       o1 at the aircraft (pose rate)
    world/arrows/wind              wind velocity at the aircraft (pose rate)
    plots/position/{x,y,z}         [actual, reference], m
    plots/position_error           [x, y, z, norm] of p_W - p_ref, m
    plots/attitude/{roll,pitch,yaw} [actual, reference], deg
    plots/force/{commanded,limit}  F_B commanded, and +/- its limit, N
    plots/moment/{commanded,limit} M_B commanded, and +/- its limit, N m
    plots/saturation               [force axes at the limit, moment axes at the limit]
    plots/eso/{x,y,z}              [LESO z3, true total disturbance], m/s^2 (when present)
    plots/mpc/{solve_time_us,iterations,fallbacks}   (when the controller has an MPC;
                                   fallbacks is the running count)
    scenario                       TextDocument: the resolved scenario as YAML (static)
    metrics                        TextDocument: a summary and metrics.json (static)

The file is written to ``<file>.partial`` and renamed into place once the writer is closed
(an ``.rrd`` whose writer was killed has no footer, SPEC §11), so the final name only ever
holds a recording that ``rerun rrd verify`` accepts. A Ctrl-C while writing closes the stream
and keeps what was written (the metrics document, logged first, marked truncated) before the
interrupt propagates.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

import mujoco  # at import time: a Ctrl-C while writing must not land in a lazy import
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import yaml
from numpy.typing import NDArray

from fwa_mj.config import AircraftConfig, Scenario
from fwa_mj.disturbances import Signal
from fwa_mj.metrics import saturation_axes
from fwa_mj.outputs import OutputError
from fwa_mj.references import make_reference
from fwa_mj.rotations import quat_wxyz_to_xyzw
from fwa_mj.scenario import resolve_model_path, scenario_hash, scenario_to_dict
from fwa_mj.sim import RunResult

Array = NDArray[np.float64]

__all__ = ["APPLICATION_ID", "TIMELINE", "DEFAULT_POSE_RATE_HZ", "AircraftModel",
           "GeomSet", "load_aircraft_model", "builtin_mjcf", "aircraft_poses", "stroke_angle",
           "write_recording", "build_blueprint", "recording_id", "rerun_command",
           "view_recording"]

APPLICATION_ID = "fwa-mj"
TIMELINE = "sim_time"
DEFAULT_POSE_RATE_HZ = 60.0
#: arrow lengths in the 3-D view: metres per newton, per m/s^2 and per m/s
FORCE_ARROW_M_PER_N = 0.05
DISTURBANCE_ARROW_M_PER_MPS2 = 1.0
WIND_ARROW_M_PER_MPS = 0.1
#: the chase camera of the close-up view: its offset from the aircraft in W (fixed in W, so
#: the view turns with the path, not with the aircraft's yaw), m, and its vertical field of view
CHASE_CAMERA_OFFSET_M = np.array([-1.2, -1.5, 0.7])
CHASE_CAMERA_FOV_Y_RAD = math.radians(50.0)
CHASE_CAMERA = "world/chase_camera"
#: the aircraft's position as a dot of fixed screen size, for the whole-flight view
MARKER = "world/aircraft_now"
#: the whole-flight camera: looking from this W direction, at this many scene sizes away
OVERVIEW_EYE_DIRECTION = np.array([-1.0, -1.3, 0.45])
OVERVIEW_EYE_DISTANCE = 1.3
#: at most this many points on the static reference line
REFERENCE_PATH_POINTS = 600
#: a hinge whose axis lies within this angle of the body x axis is a flapping hinge
FLAP_AXIS_TOLERANCE_RAD = math.radians(30.0)
#: MuJoCo's default geom grey: a material colour replaces it
_MJ_DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)
#: MuJoCo's viewer hides geom groups above 2 by default (collision geoms by convention)
_MAX_VISIBLE_GEOM_GROUP = 2
_NS_PER_S = 1e9
_MAX = rr.components.AggregationPolicy.Max

_AXES = ("x", "y", "z")
_ANGLES = ("roll", "pitch", "yaw")
_BLUE, _ORANGE, _GREEN, _GREY, _RED = ((31, 119, 180), (255, 127, 14), (44, 160, 44),
                                       (150, 150, 150), (214, 39, 40))
_AXIS_COLORS = ((214, 39, 40), (44, 160, 44), (31, 119, 180))  # x red, y green, z blue


# ----------------------------------------------------------------------------- quaternions
# Vectorised Hamilton products on (..., 4) wxyz arrays (rotations.py works on single
# quaternions); the order is converted for Rerun only by rotations.quat_wxyz_to_xyzw.


def _qmul(a: Array, b: Array) -> Array:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def _qrot(q: Array, v: Array) -> Array:
    """Rotate (..., 3) vectors v by (..., 4) unit quaternions q (wxyz)."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _qconj(q: Array) -> Array:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


# ------------------------------------------------------------------------------- geometry


@dataclass
class GeomSet:
    """The visual geoms of one body, in the body frame, grouped by Rerun archetype.

    Each list holds one tuple per geom: boxes/ellipsoids (centre (3,), quat wxyz (4,),
    half sizes (3,), rgba (4,)); capsules (base (3,), quat, length, radius, rgba) with the
    capsule along its local +z from the base, as Rerun draws it; cylinders (centre, quat,
    length, radius, rgba); meshes (vertices (k, 3) in the body frame, faces (m, 3), rgba).
    """

    boxes: list[tuple[Array, Array, Array, Array]] = field(default_factory=list)
    ellipsoids: list[tuple[Array, Array, Array, Array]] = field(default_factory=list)
    capsules: list[tuple[Array, Array, float, float, Array]] = field(default_factory=list)
    cylinders: list[tuple[Array, Array, float, float, Array]] = field(default_factory=list)
    meshes: list[tuple[Array, NDArray[np.int32], Array]] = field(default_factory=list)


@dataclass(frozen=True)
class FlapHinge:
    """A flapping hinge in the root body's frame at the model's reference pose.

    qpos = stroke / gear (a position actuator drives gear * qpos to its control); the joint
    turns the bodies in `moves` (its body and every descendant) about `axis` through `anchor`.
    """

    joint: str
    anchor: Array
    axis: Array
    qpos0: float
    gear: float
    depth: int
    moves: NDArray[np.bool_]


@dataclass(frozen=True)
class AircraftModel:
    """What the recording needs from the MJCF: bodies, their reference poses relative to the
    root body, the flapping hinges and the visual geoms.

    bodies[0] is the root (the fuselage); rel_p (nb, 3) m and rel_q (nb, 4) wxyz are each
    body's pose in the root frame at qpos0.
    """

    source: str
    bodies: tuple[str, ...]
    rel_p: Array
    rel_q: Array
    hinges: tuple[FlapHinge, ...]
    geoms: dict[str, GeomSet]

    @property
    def root(self) -> str:
        return self.bodies[0]


def builtin_mjcf(aircraft: AircraftConfig) -> str:
    """A minimal MJCF ornithopter sized from Table 1, used when models/ornithopter.xml is
    missing: a fuselage box, two wing plates of span b and chord S / (2 b) on flapping hinges
    about the body x axis (the right one mirrored so one stroke angle moves both wings up),
    and a tail with horizontal and vertical plates."""
    b = aircraft.half_span_m
    c = aircraft.wing_area_m2 / (2.0 * b)
    fuse = (0.18, 0.03, 0.03)  # half sizes, m
    root_y = fuse[1]
    t = 0.003  # plate half thickness, m
    return f"""<mujoco model="fwa-mj built-in ornithopter">
  <worldbody>
    <body name="fuselage">
      <freejoint/>
      <geom type="box" size="{fuse[0]} {fuse[1]} {fuse[2]}" rgba="0.45 0.45 0.5 1"/>
      <body name="left_wing" pos="0.04 {root_y} {fuse[2]}">
        <joint name="left_flap" type="hinge" axis="1 0 0"/>
        <geom type="box" size="{c / 2} {b / 2} {t}" pos="-{c / 4} {b / 2} 0"
              rgba="0.85 0.65 0.35 0.9"/>
      </body>
      <body name="right_wing" pos="0.04 -{root_y} {fuse[2]}">
        <joint name="right_flap" type="hinge" axis="-1 0 0"/>
        <geom type="box" size="{c / 2} {b / 2} {t}" pos="-{c / 4} -{b / 2} 0"
              rgba="0.85 0.65 0.35 0.9"/>
      </body>
      <body name="tail" pos="-{fuse[0] + 0.08} 0 0">
        <geom type="box" size="0.07 0.14 {t}" rgba="0.55 0.6 0.75 1"/>
        <geom type="box" size="0.07 {t} 0.06" pos="0 0 0.06" rgba="0.55 0.6 0.75 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _model_path(sc: Scenario) -> Path:
    return resolve_model_path(sc.plant.mujoco.model, None)


def load_aircraft_model(path: Path | None, aircraft: AircraftConfig) -> AircraftModel:
    """Bodies, flapping hinges and geoms of the MJCF at `path`; the built-in shapes of
    :func:`builtin_mjcf` when `path` is None, missing or not loadable (the reason is kept in
    `source`)."""
    source = "built-in shapes (no model file)"
    model = None
    if path is not None and Path(path).is_file():
        try:
            model = mujoco.MjModel.from_xml_path(str(path))
            source = str(path)
        except ValueError as exc:  # a model being edited: fall back, say why
            source = f"built-in shapes ({path} did not load: {str(exc).splitlines()[0]})"
    elif path is not None:
        source = f"built-in shapes ({path} does not exist)"
    if model is None:
        model = mujoco.MjModel.from_xml_string(builtin_mjcf(aircraft))
    return _aircraft_from_mjmodel(model, source)


def _aircraft_from_mjmodel(m: Any, source: str) -> AircraftModel:
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    tops = [i for i in range(1, m.nbody) if m.body_parentid[i] == 0]
    if not tops:
        raise ValueError(f"{source}: the model has no body below the world")
    free = [i for i in tops if any(m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE
                                   for j in range(m.body_jntadr[i],
                                                  m.body_jntadr[i] + m.body_jntnum[i]))]
    root = (free or tops)[0]
    # the root's subtree, in tree order (a parent before its children)
    in_tree = np.zeros(m.nbody, dtype=bool)
    in_tree[root] = True
    for i in range(root + 1, m.nbody):
        in_tree[i] = bool(in_tree[m.body_parentid[i]])
    ids = [i for i in range(m.nbody) if in_tree[i]]
    names = tuple(m.body(i).name or f"body{i}" for i in ids)
    q_root = d.xquat[root].copy()
    p_root = d.xpos[root].copy()
    q_inv = _qconj(q_root)
    rel_p = _qrot(q_inv, d.xpos[ids] - p_root)
    rel_q = _qmul(np.broadcast_to(q_inv, (len(ids), 4)), d.xquat[ids])
    depth = {root: 0}
    for i in ids[1:]:
        depth[i] = depth[int(m.body_parentid[i])] + 1
    gear = {int(m.actuator_trnid[a, 0]): float(m.actuator_gear[a, 0]) for a in range(m.nu)
            if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT}
    hinges = []
    for j in range(m.njnt):
        body = int(m.jnt_bodyid[j])
        if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or body == root or not in_tree[body]:
            continue
        axis = _qrot(q_inv, d.xaxis[j])
        if abs(axis[0]) < math.cos(FLAP_AXIS_TOLERANCE_RAD):
            continue  # a feathering or tail hinge, not a stroke hinge
        moves = np.zeros(len(ids), dtype=bool)
        for k, i in enumerate(ids):
            a = i
            while a != root and a != body:
                a = int(m.body_parentid[a])
            moves[k] = a == body
        g = gear.get(j, 1.0)
        hinges.append(FlapHinge(m.joint(j).name or f"joint{j}",
                                _qrot(q_inv, d.xanchor[j] - p_root), axis,
                                float(m.qpos0[m.jnt_qposadr[j]]), g if g != 0 else 1.0,
                                depth[body], moves))
    geoms = {n: GeomSet() for n in names}
    index = {i: k for k, i in enumerate(ids)}
    G = mujoco.mjtGeom
    for g_id in range(m.ngeom):
        body = int(m.geom_bodyid[g_id])
        if body not in index or m.geom_group[g_id] > _MAX_VISIBLE_GEOM_GROUP:
            continue
        rgba = m.geom_rgba[g_id].astype(float)
        if m.geom_matid[g_id] >= 0 and tuple(rgba) == _MJ_DEFAULT_RGBA:
            rgba = m.mat_rgba[m.geom_matid[g_id]].astype(float)
        if rgba[3] <= 0:
            continue
        gs = geoms[names[index[body]]]
        pos, quat, size = (m.geom_pos[g_id].copy(), m.geom_quat[g_id].copy(),
                           m.geom_size[g_id].copy())
        kind = m.geom_type[g_id]
        if kind == G.mjGEOM_BOX:
            gs.boxes.append((pos, quat, size, rgba))
        elif kind == G.mjGEOM_ELLIPSOID:
            gs.ellipsoids.append((pos, quat, size, rgba))
        elif kind == G.mjGEOM_SPHERE:
            gs.ellipsoids.append((pos, quat, np.full(3, size[0]), rgba))
        elif kind == G.mjGEOM_CAPSULE:
            half = float(size[1])  # MuJoCo: centred on pos along local z; Rerun: from base
            gs.capsules.append((pos - _qrot(quat, np.array([0.0, 0.0, half])), quat,
                                2.0 * half, float(size[0]), rgba))
        elif kind == G.mjGEOM_CYLINDER:
            gs.cylinders.append((pos, quat, 2.0 * float(size[1]), float(size[0]), rgba))
        elif kind == G.mjGEOM_MESH:
            mid = int(m.geom_dataid[g_id])
            v0, nv = int(m.mesh_vertadr[mid]), int(m.mesh_vertnum[mid])
            f0, nf = int(m.mesh_faceadr[mid]), int(m.mesh_facenum[mid])
            verts = pos + _qrot(np.broadcast_to(quat, (nv, 4)),
                                m.mesh_vert[v0:v0 + nv].astype(float))
            gs.meshes.append((verts, m.mesh_face[f0:f0 + nf].astype(np.int32), rgba))
    return AircraftModel(source, names, rel_p, rel_q,
                         tuple(sorted(hinges, key=lambda h: -h.depth)), geoms)


def stroke_angle(sc: Scenario, t: Array) -> Array:
    """(n,) scheduled stroke angle phi_w(t) = A sin(2 pi f t) + bias, rad (SPEC §9)."""
    fl = sc.plant.mujoco.flapping
    bias = math.radians(fl.bias_deg)
    if fl.hold:
        return np.full(np.shape(t), bias)
    w = 2.0 * math.pi * sc.aircraft.flap_frequency_hz
    return math.radians(fl.amplitude_deg) * np.sin(w * np.asarray(t, float)) + bias


def aircraft_poses(model: AircraftModel, p_W: Array, q_WB: Array,
                   stroke_rad: Array) -> tuple[Array, Array]:
    """World poses of every body, (n, nb, 3) m and (n, nb, 4) wxyz, with the root at
    (p_W, q_WB) and every flapping hinge at its stroke angle (other joints at qpos0).

    Inner hinges are applied first, each about its axis at the reference pose, so nested
    hinges compose as MuJoCo's kinematic chain does.
    """
    n, nb = p_W.shape[0], len(model.bodies)
    rel_p = np.broadcast_to(model.rel_p, (n, nb, 3)).copy()
    rel_q = np.broadcast_to(model.rel_q, (n, nb, 4)).copy()
    for h in model.hinges:
        angle = stroke_rad / h.gear - h.qpos0
        qh = np.zeros((n, 4))
        qh[:, 0] = np.cos(angle / 2)
        qh[:, 1:] = np.sin(angle / 2)[:, None] * h.axis
        sel = h.moves
        qh_b = np.broadcast_to(qh[:, None, :], (n, int(sel.sum()), 4))
        rel_p[:, sel] = h.anchor + _qrot(qh_b, rel_p[:, sel] - h.anchor)
        rel_q[:, sel] = _qmul(qh_b, rel_q[:, sel])
    q_b = np.broadcast_to(q_WB[:, None, :], (n, nb, 4))
    return p_W[:, None, :] + _qrot(q_b, rel_p), _qmul(q_b, rel_q)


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


class _Writer:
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
        rec, sc, res = self.rec, self.sc, self.res
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        ref = make_reference(sc.reference)
        n_ref = int(min(REFERENCE_PATH_POINTS, round(sc.duration_s / sc.control_period_s) + 1))
        t_ref = np.linspace(0.0, sc.duration_s, max(n_ref, 2))
        path = np.array([ref.sample(float(t)).p_W for t in t_ref])
        rec.log("world/reference_path", rr.LineStrips3D([path], colors=[_GREY], radii=[-1.5],
                                                        labels=["reference"],
                                                        show_labels=False), static=True)
        flown = res.p_W[np.all(np.isfinite(res.p_W), axis=1)]
        if flown.shape[0]:
            rec.log("world/flown_path", rr.LineStrips3D([flown], colors=[_BLUE],
                                                        radii=[-2.0], labels=["flown"],
                                                        show_labels=False),
                    static=True)
        for name, gs in model.geoms.items():
            self._geometry(f"world/aircraft/{name}", gs)
        rec.log(f"world/aircraft/{model.root}", rr.TransformAxes3D(0.15), static=True)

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
        pos, quat = aircraft_poses(model, res.p_W[rows], res.q_WB[rows],
                                   stroke_angle(self.sc, t))
        given: Mapping[str, Any] = res.extra.get("body_poses") or {}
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
        F_W = _qrot(res.q_WB[rows], res.F_cmd[rows])
        o1 = res.o1[rows]
        if self.sc.disturbance.force_frame == "body":  # o1 is stored in the frame it acts in
            o1 = _qrot(res.q_WB[rows], o1)
        wind = self._wind(rows)
        for path, vec, col, label in (
                ("force", F_W * FORCE_ARROW_M_PER_N, _RED,
                 f"commanded force ({FORCE_ARROW_M_PER_N:g} m per N)"),
                ("disturbance", o1 * DISTURBANCE_ARROW_M_PER_MPS2, _ORANGE,
                 f"disturbance o1 ({DISTURBANCE_ARROW_M_PER_MPS2:g} m per m/s^2)"),
                ("wind", wind * WIND_ARROW_M_PER_MPS, _GREEN,
                 f"wind ({WIND_ARROW_M_PER_MPS:g} m per m/s)")):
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

    def _wind(self, rows: NDArray[np.int64]) -> Array:
        """Wind at the pose rows, W frame, m/s: the plant's own history when it keeps one, the
        configured field on the MuJoCo plant, none on the reduced plant (it has no wind)."""
        given = self.res.extra.get("wind_W")
        if given is not None:
            return np.asarray(given, float)[rows]
        if self.sc.plant.kind == "mujoco":
            return Signal(self.sc.plant.mujoco.wind.terms).at(self.res.t[rows])
        return np.zeros((rows.size, 3))

    # ---- time series at the control rate
    def plots(self) -> None:
        res, sc = self.res, self.sc
        for i, a in enumerate(_AXES):
            self.series(f"plots/position/{a}", np.c_[res.p_W[:, i], res.p_ref[:, i]],
                        [f"{a}", f"{a} reference"], [_BLUE, _GREY], [2.0, 1.5])
        err = res.p_W - res.p_ref
        self.series("plots/position_error", np.c_[err, np.linalg.norm(err, axis=1)],
                    ["x", "y", "z", "norm"], [*_AXIS_COLORS, (0, 0, 0)], [1.5, 1.5, 1.5, 2.5])
        deg_e, deg_r = np.degrees(res.euler), np.degrees(res.euler_ref)
        for i, a in enumerate(_ANGLES):
            self.series(f"plots/attitude/{a}", np.c_[deg_e[:, i], deg_r[:, i]],
                        [a, f"{a} reference"], [_BLUE, _GREY], [2.0, 1.5])
        lim = sc.plant.limits
        for what, cmd, limit in (("force", res.F_cmd, lim.force_N),
                                 ("moment", res.M_cmd, lim.moment_Nm)):
            self.series(f"plots/{what}/commanded", cmd, [f"{a} commanded" for a in _AXES],
                        _AXIS_COLORS, [1.5] * 3)
            self._limits(f"plots/{what}/limit", np.asarray(limit, float))
        F_sat, M_sat = saturation_axes(res)
        sat = np.c_[F_sat.sum(axis=1), M_sat.sum(axis=1)]
        self.series("plots/saturation", sat, ["force axes at the limit",
                                              "moment axes at the limit"], [_RED, _BLUE],
                    aggregation=_MAX)
        for i, a in enumerate(_AXES):
            self.series(f"plots/eso/{a}", np.c_[res.eso_z[:, i, 2], res.disturbance_true[:, i]],
                        [f"{a} LESO z3", f"{a} true"], [_ORANGE, _GREY], [2.0, 1.5])
        if np.isfinite(res.mpc_solve_s).any():
            has = np.isfinite(res.mpc_solve_s)
            self.series("plots/mpc/solve_time_us", res.mpc_solve_s * 1e6, ["solve time (µs)"],
                        [_BLUE], aggregation=_MAX)
            self.series("plots/mpc/iterations", np.where(has, res.mpc_iter, np.nan),
                        ["iterations"], [_GREEN], aggregation=_MAX)
            self.series("plots/mpc/fallbacks", np.cumsum(res.mpc_fallback),
                        ["fallbacks so far"], [_RED], aggregation=_MAX)

    def _limits(self, path: str, limit: Array) -> None:
        """+/- limit lines over the run (two rows: start and end); one pair when the axes share
        a limit."""
        res = self.res
        if res.n == 0:
            return
        same = bool(np.all(limit == limit[0]))
        vals = np.array([limit[0], -limit[0]]) if same else np.ravel(np.c_[limit, -limit])
        names = (["limit", "-limit"] if same else
                 [f"{s}{a} limit" for a in _AXES for s in ("+", "-")])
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
        if sc.plant.kind == "reduced" or "body_poses" not in self.res.extra:
            head += ("; the wings are posed from the flapping schedule (on the reduced plant "
                     "the flapping is drawn, not simulated)")
        self.rec.log("scenario", rr.TextDocument(f"{head}\n\n```yaml\n{text}```\n",
                                                 media_type="text/markdown"), static=True)

def _log_metrics(rec: rr.RecordingStream, metrics: Mapping[str, Any], note: str = "") -> None:
    """metrics.json under a short summary table of the numbers read first."""
    m = metrics

    def num(v: Any, unit: str = "", fmt: str = ".3g") -> str:
        return f"{v:{fmt}}{unit}" if isinstance(v, (int, float)) else "n/a"

    win = m.get("evaluation_start_s")
    rmse, peak = m.get("position_rmse_m") or {}, m.get("position_max_error_m") or {}
    att = m.get("attitude_rmse_rad") or {}
    ctl, mpc = m.get("control") or {}, m.get("mpc") or {}
    rows = [("position RMSE (norm)", num(rmse.get("norm"), " m")),
            ("position max error (norm)", num(peak.get("norm"), " m")),
            ("attitude RMSE roll / pitch / yaw", " / ".join(
                num(math.degrees(v) if isinstance(v, float) else None, "°", ".2g")
                for v in (att.get(k) for k in _ANGLES))),
            ("saturated steps", num(ctl.get("saturation_fraction"), "", ".1%")),
            ("force / torque RMS", f"{num(ctl.get('force_rms_N'), ' N')} / "
                                   f"{num(ctl.get('torque_rms_Nm'), ' N m')}")]
    eso = (m.get("eso") or {}).get("z3_rmse_mps2")
    if eso:
        rows.append(("LESO z3 RMSE x / y / z", " / ".join(num(eso.get(a)) for a in _AXES)
                     + " m/s²"))
    if mpc:
        rows.append(("MPC median / p99 solve, fallbacks",
                     f"{num(mpc.get('median_solve_us'), ' µs', '.0f')} / "
                     f"{num(mpc.get('p99_solve_us'), ' µs', '.0f')}, "
                     f"{mpc.get('fallbacks')}"))
    rows.append(("wall time, real-time factor", f"{num(m.get('wall_s'), ' s')}, "
                                               f"{num(m.get('realtime_factor'), '×')}"))
    title = f"# {m.get('status', '?')}" + (f": {m['reason']}" if m.get("reason") else "")
    table = "\n".join(["| | |", "|---|---|", *(f"| {k} | {v} |" for k, v in rows)])
    head = (f"{title}\n\nt_end {num(m.get('t_end_s'), ' s')}; errors over t ≥ "
            f"{num(win, ' s')}\n\n{table}")
    if note:
        head = f"**{note}**\n\n{head}"
    body = json.dumps(m, indent=2, allow_nan=False)
    rec.log("metrics", rr.TextDocument(f"{head}\n\n```json\n{body}\n```\n",
                                            media_type="text/markdown"), static=True)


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
    sc = res.scenario
    ref = make_reference(sc.reference)
    on_ref = [ref.sample(float(t)).p_W for t in np.linspace(0.0, sc.duration_s, 50)]
    pts = np.vstack([np.array(on_ref), res.p_W[np.all(np.isfinite(res.p_W), axis=1)]])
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
    shown: Position, Attitude, Force & moment, LESO, MPC)."""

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
                   for a in _AXES),
                 ts("plots/position_error", "position error (m)" + (fitted if err_range else ""),
                    y_range=err_range),
                 grid_columns=4, name="Position"),
        rrb.Grid(*(ts(f"plots/attitude/{a}", f"{a} (deg): {pair}", legend=False)
                   for a in _ANGLES), grid_columns=3, name="Attitude"),
        rrb.Grid(ts("plots/force", "force F_B (N) commanded: x red, y green, z blue; "
                    "limits grey", legend=False),
                 ts("plots/moment", "moment M_B (N m) commanded: x red, y green, z blue; "
                    "limits grey", legend=False),
                 ts("plots/saturation", "axes at their limit (count)",
                    corner=rrb.Corner2D.RightTop),
                 grid_columns=3, name="Force & moment"),
    ]
    if np.isfinite(res.eso_z[:, :, 2]).any():
        views = []
        for i, a in enumerate(_AXES):
            rng = _fit_range(np.c_[res.eso_z[:, i, 2], res.disturbance_true[:, i]][win])
            views.append(ts(f"plots/eso/{a}", f"{a} (m/s²): LESO z3 orange, true total "
                            "disturbance grey" + (fitted if rng else ""), legend=False,
                            y_range=rng))
        tabs.append(rrb.Grid(*views, grid_columns=3, name="LESO"))
    if np.isfinite(res.mpc_solve_s).any():
        tabs.append(rrb.Grid(ts("plots/mpc/solve_time_us", "MPC solve time (µs)", False),
                             ts("plots/mpc/iterations", "MPC iterations", False),
                             ts("plots/mpc/fallbacks", "MPC fallbacks so far", False),
                             grid_columns=3, name="MPC"))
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


def write_recording(res: RunResult, metrics: Mapping[str, Any], path: str | Path, *,
                    pose_rate_hz: float = DEFAULT_POSE_RATE_HZ,
                    model_path: Path | None = None) -> Path:
    """Write the run's recording to `path` (an .rrd) atomically, headless; returns the path.

    pose_rate_hz: aircraft poses and arrows per simulated second (series are at the control
    rate). model_path: the MJCF whose geoms are drawn (default: the scenario's
    plant.mujoco.model; built-in shapes if it is missing).

    The file is written as `<path>.partial` and renamed once closed. A Ctrl-C is held back
    until the file is open (a fraction of a second); after that it cuts the writing short:
    what was written (always including the metrics document, marked truncated) is closed,
    kept under `path`, and the interrupt re-raised. Any other error removes the partial file.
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
        rec.save(partial, default_blueprint=build_blueprint(res))
    except BaseException:
        guard.release(raise_held=False)
        raise
    keep = False
    try:
        guard.release()  # a Ctrl-C held until now is raised here, with the file open
        _log_metrics(rec, metrics)  # first: every recording, even a truncated one, has them
        rec.send_recording_name(f"{sc.name}-{sc.plant.kind}-{sc.controller.kind}")
        model = load_aircraft_model(model_path if model_path is not None
                                    else _model_path(sc), sc.aircraft)
        w = _Writer(rec, res, pose_rate_hz)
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
            rec.flush()
            rec.disconnect()  # closes the file sink: writes the footer (SPEC §11)
            if keep:
                os.replace(partial, path)
            else:
                partial.unlink(missing_ok=True)
    return path


# --------------------------------------------------------------------------------- viewer


def rerun_command() -> list[str]:
    """argv prefix that runs the `rerun` CLI shipped with the installed rerun-sdk.

    The bundled binary itself when found: `python -m rerun_cli` drops the binary's exit code.
    """
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return [override]
    try:
        import rerun_cli
    except ImportError:
        rerun_cli = None
    if rerun_cli is not None:
        exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform == "win32"
                                                 else "rerun")
        if exe.is_file():
            return [str(exe)]
    found = shutil.which("rerun")
    return [found] if found else [sys.executable, "-m", "rerun"]


def _how_to_open(path: Path, why: str) -> str:
    return (f"fwa-mj: {why}.\n"
            f"  Open the recording on a machine with a display:   rerun {path}\n"
            f"  or serve it to a web browser from here:           rerun --web-viewer {path}\n"
            f"  (then open the printed http://... address, e.g. through an SSH tunnel)")


def view_recording(path: Path) -> int:
    """Open `path` in the Rerun viewer and wait for it to close.

    Exit codes: 0 viewer closed normally, 2 no such file, 1 no viewer could be opened (no
    display, or the viewer failed to start: how to open the file is printed instead), 130
    interrupted.
    """
    path = Path(path)
    if not path.is_file():
        why = "is a folder, not a recording" if path.is_dir() else "no such file"
        print(f"fwa-mj: {path}: {why}", file=sys.stderr)
        return 2
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                  or os.environ.get("WAYLAND_DISPLAY")):
        print(_how_to_open(path, "no display here (DISPLAY and WAYLAND_DISPLAY are unset)"),
              file=sys.stderr)
        return 1
    cmd = [*rerun_command(), str(path)]
    try:
        rc = subprocess.call(cmd)
    except OSError as exc:
        print(_how_to_open(path, f"could not start the viewer {cmd[0]}: {exc}"),
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    if rc != 0:
        print(_how_to_open(path, f"the viewer exited with status {rc}"), file=sys.stderr)
        return 1
    return 0
