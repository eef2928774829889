"""The viewing scene models/scene.xml (models/README.md): it loads, holds the aircraft of
ornithopter.xml unchanged, its keyframe is the plant's mid-stroke pose at rest above the floor,
and it renders offscreen to a picture with the aircraft in it."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from fwa_mj.plants.mujoco.config import DEFAULT_MODEL, FlappingConfig

MODELS = Path(__file__).resolve().parent.parent / "models"
SCENE = MODELS / "scene.xml"
AIRCRAFT = MODELS / "ornithopter.xml"


def _names(m: mujoco.MjModel, obj: mujoco.mjtObj, n: int) -> list[str]:
    return [mujoco.mj_id2name(m, obj, i) or "" for i in range(n)]


def _keyframe_data(m: mujoco.MjModel) -> mujoco.MjData:
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("mid_stroke").id)
    mujoco.mj_forward(m, d)
    return d


def _lowest_point_z(m: mujoco.MjModel, d: mujoco.MjData, geoms: list[int]) -> float:
    """Lowest world z of the geoms' bounding boxes (oriented: 8 corners each)."""
    low = math.inf
    for g in geoms:
        half = m.geom_aabb[g, 3:]
        centre = m.geom_aabb[g, :3]
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        corners = d.geom_xpos[g] + (centre + signs * half) @ d.geom_xmat[g].reshape(3, 3).T
        low = min(low, float(corners[:, 2].min()))
    return low


def test_the_plant_flies_ornithopter_xml_not_the_scene() -> None:
    assert DEFAULT_MODEL == "models/ornithopter.xml"
    assert 'file="ornithopter.xml"' in SCENE.read_text()


def test_scene_holds_the_aircraft_unchanged() -> None:
    """Same bodies, joints (so the same qpos layout), actuators, sensors, sites and options."""
    a = mujoco.MjModel.from_xml_path(str(AIRCRAFT))
    s = mujoco.MjModel.from_xml_path(str(SCENE))
    for obj, n_attr in ((mujoco.mjtObj.mjOBJ_BODY, "nbody"), (mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
                        (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu"), (mujoco.mjtObj.mjOBJ_SENSOR,
                                                               "nsensor"),
                        (mujoco.mjtObj.mjOBJ_SITE, "nsite")):
        assert _names(s, obj, getattr(s, n_attr)) == _names(a, obj, getattr(a, n_attr))
    assert (s.nq, s.nv) == (a.nq, a.nv)
    np.testing.assert_array_equal(s.body_mass, a.body_mass)
    np.testing.assert_array_equal(s.actuator_gainprm, a.actuator_gainprm)
    assert s.opt.timestep == a.opt.timestep and s.opt.density == 0 and s.opt.viscosity == 0
    assert s.ncam >= 1 and s.nkey == 1 and s.nlight > a.nlight


def test_keyframe_is_mid_stroke_at_rest_above_the_floor() -> None:
    m = mujoco.MjModel.from_xml_path(str(SCENE))
    d = _keyframe_data(m)
    bias = math.radians(FlappingConfig().bias_deg)
    for name in ("flap_left", "flap_right"):
        assert d.qpos[m.jnt_qposadr[m.joint(name).id]] == pytest.approx(bias, abs=1e-6)
        assert d.ctrl[m.actuator(f"{name}_servo").id] == pytest.approx(bias, abs=1e-6)
    for name in ("pitch_left", "pitch_right"):
        assert d.qpos[m.jnt_qposadr[m.joint(name).id]] == 0.0
    np.testing.assert_array_equal(d.qvel, 0.0)
    np.testing.assert_allclose(d.qpos[3:7], [1, 0, 0, 0])  # level, unit quaternion
    floor = m.geom("floor").id
    floor_z = float(d.geom_xpos[floor, 2])
    aircraft = [g for g in range(m.ngeom) if m.geom_bodyid[g] != 0]
    assert len(aircraft) >= 8
    clearance = _lowest_point_z(m, d, aircraft) - floor_z
    assert clearance > 0.1, f"lowest aircraft point only {clearance:.3f} m above the floor"
    # the wings' tips are up at mid-stroke (tip up positive, both wings)
    tip_l = d.geom_xpos[m.geom("wing_left_membrane").id]
    tip_r = d.geom_xpos[m.geom("wing_right_membrane").id]
    assert tip_l[2] > 0 and tip_r[2] > 0 and tip_l[1] > 0 > tip_r[1]


def test_the_aircraft_lands_on_the_floor_and_rests() -> None:
    """MuJoCo alone (no aerodynamics): the aircraft drops, the contact pairs catch it."""
    m = mujoco.MjModel.from_xml_path(str(SCENE))
    d = _keyframe_data(m)
    floor_z = float(d.geom_xpos[m.geom("floor").id, 2])
    for _ in range(int(2.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    aircraft = [g for g in range(m.ngeom) if m.geom_bodyid[g] != 0]
    assert d.ncon > 0
    assert np.abs(d.qvel[:6]).max() < 1e-3
    assert _lowest_point_z(m, d, aircraft) - floor_z > -0.01  # resting on it, not through it


_RENDER = r"""
import json, sys
import mujoco, numpy as np
m = mujoco.MjModel.from_xml_path(sys.argv[1])
d = mujoco.MjData(m)
mujoco.mj_resetDataKeyframe(m, d, m.key("mid_stroke").id)
mujoco.mj_forward(m, d)
out = {}
with mujoco.Renderer(m, 240, 320) as r:
    for cam in ("track", -1):
        r.update_scene(d, camera=cam)
        rgb = r.render().astype(float)
        opt = mujoco.MjvOption()
        opt.geomgroup[:] = 0          # the floor is group 0, the aircraft group 1
        opt.geomgroup[1] = 1
        r.enable_segmentation_rendering()
        r.update_scene(d, camera=cam, scene_option=opt)
        seg = r.render()[..., 0]
        r.disable_segmentation_rendering()
        aircraft = seg >= 0
        out[str(cam)] = {"std": float(rgb.std()), "aircraft_px": int(aircraft.sum()),
                         "contrast": float(np.abs(rgb[aircraft].mean(0)
                                                  - rgb[~aircraft].mean(0)).max())}
print(json.dumps(out))
"""


def _render_backend() -> str | None:
    """The first of MuJoCo's offscreen GL backends that opens a context here."""
    probe = "import mujoco; mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8)"
    for backend in ("egl", "osmesa"):
        env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
        ok = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True,
                            timeout=120).returncode == 0
        if ok:
            return backend
    return None


def test_scene_renders_offscreen_with_the_aircraft_in_view() -> None:
    backend = _render_backend()
    if backend is None:
        pytest.skip("no offscreen GL backend: MUJOCO_GL=egl needs libegl1 + libegl-mesa0, "
                    "osmesa needs libosmesa6")
    env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
    proc = subprocess.run([sys.executable, "-c", _RENDER, str(SCENE)], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    views = json.loads(proc.stdout)
    for cam, v in views.items():
        assert v["std"] > 10.0, f"camera {cam}: a near-uniform image"
        # the aircraft covers a visible share of a 320 x 240 frame, and stands out
        assert v["aircraft_px"] > 0.02 * 320 * 240, f"camera {cam}: aircraft not in view"
        assert v["contrast"] > 10.0, f"camera {cam}: the aircraft does not stand out"
