#!/usr/bin/env python3
"""Render models/ornithopter.png, the model folder's thumbnail, from models/scene.xml.

    MUJOCO_GL=egl python tools/model_thumbnail.py          # headless (EGL); writes the PNG
    python tools/model_thumbnail.py --out /tmp/thumb.png   # elsewhere

The scene's `mid_stroke` keyframe poses the aircraft (wings at mid-stroke, 0.3 m above the
floor), a free camera looks at it from ahead, above and to its left, and MuJoCo's own
renderer draws it offscreen (mujoco.Renderer). Needs an OpenGL context: a display, or EGL
(MUJOCO_GL=egl) or OSMesa (MUJOCO_GL=osmesa) without one.
"""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "models" / "scene.xml"
OUT = ROOT / "models" / "ornithopter.png"
WIDTH, HEIGHT = 640, 400
#: the free camera: looking at the fuselage's centre of mass from ahead-left and above
DISTANCE_M, AZIMUTH_DEG, ELEVATION_DEG = 1.1, 210.0, -22.0


def render() -> np.ndarray:
    model = mujoco.MjModel.from_xml_path(str(SCENE))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("mid_stroke").id)
    mujoco.mj_forward(model, data)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = data.subtree_com[model.body("fuselage").id]
    cam.distance, cam.azimuth, cam.elevation = DISTANCE_M, AZIMUTH_DEG, ELEVATION_DEG
    with mujoco.Renderer(model, HEIGHT, WIDTH) as renderer:
        renderer.update_scene(data, camera=cam)
        return renderer.render()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    from PIL import Image  # rerun-sdk's dependency; PNG without another package

    buf = io.BytesIO()
    Image.fromarray(render()).save(buf, format="PNG", optimize=True)
    args.out.write_bytes(buf.getvalue())
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
