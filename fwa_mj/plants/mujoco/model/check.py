"""What the MuJoCo plant needs of an MJCF model, checked at load (docs/design.md, "Hostile
input").

Two checks, both returning problems as :class:`~fwa_mj.schema.Issue` and never raising:

* :func:`check_files`, before MuJoCo opens anything: the model, every ``<include>`` and every
  asset file (meshes, textures, height fields, skins), found as MuJoCo finds them (``<compiler
  meshdir / texturedir / assetdir>``), must be regular files (a FIFO would hang the loader, a
  device would be read forever) within the size limits below, and height fields and textures
  must not ask for more cells than the limits (a 10^5 x 10^5 ``<hfield nrow ncol>`` is 40 GB).
* :func:`check_names`, on the compiled model: the bodies, joints, actuators, sensors, sites and
  geoms the plant looks up by name (the constants below; :mod:`fwa_mj.plants.mujoco.plant`
  uses the same ones) exist, with the missing names listed. The IMU's site and sensors
  (docs/design.md §13) are optional: required only when ``sensors.imu`` is on (the plant
  deletes the sensors when it is off, and a model without them flies without an IMU).

No MuJoCo import at module level: reading a scenario stays cheap.
"""

from __future__ import annotations

import math
import os
import stat
import struct
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from fwa_mj.schema import Issue

__all__ = ["BODIES", "SERVO_JOINTS", "MOTORS", "SENSORS", "ROOT_JOINT", "COM_SITE", "IMU_SITE",
           "IMU_SENSORS",
           "required_names", "check_files", "check_names", "model_files", "MAX_MODEL_BYTES",
           "MAX_ASSET_BYTES", "MAX_GRID_CELLS"]

#: the aircraft's bodies, posed in the recordings
BODIES = ("fuselage", "wing_left", "wing_right", "tail")
#: the wing hinges, each driven by a position servo named ``<joint>_servo``
SERVO_JOINTS = ("flap_left", "flap_right", "pitch_left", "pitch_right")
#: the six motors at the centre of mass that deliver the controller's F_B and M_B
MOTORS = ("force_x", "force_y", "force_z", "moment_x", "moment_y", "moment_z")
#: the flapping mode's tail surfaces, bodies its actuation adds (docs/design.md §12; its
#: settings' names are fwa_mj.plants.flapping.settings.SETTINGS)
TAIL_SURFACES = ("elevator", "rudder")
#: MJCF sensors at the com site that the measurements come from, with their dimensions
SENSORS = {"com_pos": 3, "com_linvel": 3, "com_quat": 4, "com_gyro": 3}
ROOT_JOINT = "root"
COM_SITE = "com"
#: the IMU's site and its MJCF sensors with their dimensions (docs/design.md §13); optional:
#: needed only when sensors.imu is on
IMU_SITE = "imu"
IMU_SENSORS = {"imu_gyro": 3, "imu_accel": 3}

#: the model and its includes, together
MAX_MODEL_BYTES = 10_000_000
#: one mesh, texture, height field or skin file
MAX_ASSET_BYTES = 200_000_000
#: cells of one height field (nrow x ncol, or a PNG's pixels) or texture (width x height)
MAX_GRID_CELLS = 4096 * 4096
_MAX_INCLUDE_DEPTH = 16
_KEY = "plant.mujoco.model"
#: set (to anything but "" or "0") to lift the size and cell limits above: what the CLI's
#: --no-limits does; the regular-file rule (no FIFOs or devices) always holds
NO_LIMITS_ENV = "FWA_MJ_NO_LIMITS"


def _limit(value: int) -> int | float:
    """A size or cell limit, or no limit when the user lifted them (NO_LIMITS_ENV)."""
    return math.inf if os.environ.get(NO_LIMITS_ENV, "") not in ("", "0") else value
# which <compiler> folder an asset element's files are found in (MuJoCo's rule)
_MESH_DIR = ("mesh", "hfield", "skin")
_TEXTURE_DIR = ("texture",)


def required_names(aero: Any, imu: bool = False) -> dict[str, tuple[str, ...]]:
    """Names per MJCF element type that the plant looks up, for aerodynamics settings `aero`
    (plant.mujoco.aero: the fuselage and tail parts need their centre-of-pressure sites) and
    an IMU that is on (`imu`: its site and sensors) or off (not needed)."""
    sites = [COM_SITE]
    sensors = list(SENSORS)
    if imu:
        sites.append(IMU_SITE)
        sensors += list(IMU_SENSORS)
    geoms = ["wing_left_membrane"]
    if aero.fuselage:
        sites.append("fuselage_cp")
    if aero.tail:
        sites += ["tail_h_cp", "tail_v_cp"]
        geoms += ["tail_horizontal", "tail_vertical"]
    return {"body": BODIES, "joint": (ROOT_JOINT, *SERVO_JOINTS),
            "actuator": (*MOTORS, *(f"{j}_servo" for j in SERVO_JOINTS)),
            "sensor": tuple(sensors), "site": tuple(sites), "geom": tuple(geoms)}


# ------------------------------------------------------------------------------ files


def _regular(path: Path, what: str, limit: int) -> str | None:
    """Why `path` may not be opened (None: it may)."""
    cap = _limit(limit)
    try:
        st = path.stat()
    except OSError as exc:
        return f"{what} {str(path)!r} cannot be read: {exc.strerror or exc}"
    if not stat.S_ISREG(st.st_mode):
        return f"{what} {str(path)!r} is not a regular file (a FIFO, device or folder)"
    if st.st_size > cap:
        return (f"{what} {str(path)!r} is {st.st_size} bytes; at most {limit} are allowed "
                f"(--no-limits lifts this)")
    return None


def _png_cells(path: Path) -> int | None:
    """width x height from a PNG header (None: not a PNG)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(24)
    except OSError:
        return None
    if len(head) < 24 or head[:8] != b"\x89PNG\r\n\x1a\n":
        return None
    width, height = struct.unpack(">II", head[16:24])
    return int(width) * int(height)


def _int(text: str | None) -> int:
    try:
        return max(0, int(float(text))) if text is not None else 0
    except ValueError:
        return 0


def _parse(path: Path) -> tuple[ET.Element | None, str | None]:
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        return None, f"{str(path)!r} cannot be read: {exc.strerror or exc}"
    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        return None, f"{str(path)!r} declares a DOCTYPE or entities, which MJCF does not use"
    try:
        return ET.fromstring(text), None
    except ET.ParseError as exc:
        return None, f"{str(path)!r} is not valid XML, so MuJoCo cannot load it: {exc}"


def _candidates(name: str, folder: str, here: Path, root_dir: Path) -> list[Path]:
    """Where MuJoCo may look for a file named in an MJCF file in folder `here`: relative to
    that file's folder, then to the main model's, each under the <compiler> `folder` (MuJoCo
    3.x tries both for includes and for assets named in included files)."""
    if Path(name).is_absolute():
        return [Path(name)]
    sub = Path(folder) / name if folder else Path(name)
    if sub.is_absolute():
        return [sub]
    out = [here / sub, root_dir / sub]
    return list(dict.fromkeys(out))


def _walk(path: Path, root_dir: Path, depth: int, seen: set[Path]) -> Iterator[
        tuple[str, Path, ET.Element | None, str | None]]:
    """(element tag, the MJCF file it is in, element, problem) for the model file, its
    includes and every element in them, depth first."""
    problem = _regular(path, "model file" if depth == 0 else "included file", MAX_MODEL_BYTES)
    if problem:
        yield "include", path, None, problem
        return
    real = path.resolve()
    if real in seen:
        yield "include", path, None, f"{str(path)!r} is included twice (an include loop?)"
        return
    seen.add(real)
    tree, problem = _parse(path)
    if tree is None:
        yield "include", path, None, problem
        return
    yield "model", path, tree, None
    for el in tree.iter():
        if el.tag == "include":
            if depth >= _MAX_INCLUDE_DEPTH:
                yield "include", path, el, f"includes nested deeper than {_MAX_INCLUDE_DEPTH}"
                continue
            file = el.get("file")
            found = [c for c in _candidates(file, "", path.parent, root_dir) if c.exists()] \
                if file else []
            if found:  # none: MuJoCo says which include it cannot find
                yield from _walk(found[0], root_dir, depth + 1, seen)
        else:
            yield el.tag, path, el, None


def _folders(elements: list[tuple[Path, ET.Element]]) -> dict[str, str]:
    """meshdir / texturedir of the model's <compiler> elements (assetdir sets both)."""
    mesh = tex = ""
    for _, el in elements:
        if el.tag != "compiler":
            continue
        if el.get("assetdir") is not None:
            mesh = tex = str(el.get("assetdir"))
        if el.get("meshdir") is not None:
            mesh = str(el.get("meshdir"))
        if el.get("texturedir") is not None:
            tex = str(el.get("texturedir"))
    return {"mesh": mesh, "texture": tex}


def _grid_problem(el: ET.Element, has_file: bool) -> str | None:
    """A height field or built-in texture asking for more cells than MAX_GRID_CELLS."""
    if el.tag == "hfield" and not has_file:
        cells = _int(el.get("nrow")) * _int(el.get("ncol"))
        if cells > _limit(MAX_GRID_CELLS):
            return (f"<hfield name={el.get('name')!r}> asks for {cells} cells (nrow x ncol); "
                    f"at most {MAX_GRID_CELLS} are allowed (--no-limits lifts this)")
    if el.tag == "texture" and el.get("builtin") not in (None, "none"):
        cells = _int(el.get("width")) * _int(el.get("height"))
        if cells > _limit(MAX_GRID_CELLS):
            return (f"<texture name={el.get('name')!r}> asks for {cells} pixels (width x "
                    f"height); at most {MAX_GRID_CELLS} are allowed (--no-limits lifts this)")
    return None


def _scan(model: Path) -> tuple[list[Path], list[str]]:
    """(every file the model reads, problems). A named file that exists nowhere is left to
    MuJoCo, which names it; one that exists must be a regular file within the limits."""
    root_dir = model.parent
    files: list[Path] = []
    problems: list[str] = []
    elements: list[tuple[Path, ET.Element]] = []
    total = 0
    for tag, path, el, problem in _walk(model, root_dir, 0, set()):
        if problem:
            problems.append(problem)
        elif tag == "model":
            files.append(path)
            total += path.stat().st_size
        elif el is not None:
            elements.append((path, el))
    if total > MAX_MODEL_BYTES:
        problems.append(f"the model and its includes are {total} bytes; at most "
                        f"{MAX_MODEL_BYTES} are allowed")
    folders = _folders(elements)
    for where, el in elements:
        names = [v for k, v in el.attrib.items() if k.startswith("file")]
        grid = _grid_problem(el, bool(names))
        if grid:
            problems.append(grid)
        folder = (folders["mesh"] if el.tag in _MESH_DIR else
                  folders["texture"] if el.tag in _TEXTURE_DIR else "")
        for name in names:
            for path in _candidates(name, folder, where.parent, root_dir):
                if not os.path.lexists(path):
                    continue
                problem = _regular(path, f"<{el.tag}> file", MAX_ASSET_BYTES)
                if problem:
                    problems.append(problem)
                    continue
                files.append(path)
                png = _png_cells(path) if el.tag in ("hfield", "texture") else None
                if png is not None and png > _limit(MAX_GRID_CELLS):
                    problems.append(f"<{el.tag}> file {str(path)!r} is a PNG of {png} "
                                    f"pixels; at most {MAX_GRID_CELLS} are allowed")
    return list(dict.fromkeys(files)), problems


def check_files(model: Path) -> list[Issue]:
    """Problems with the model file and every file it reads, found without MuJoCo."""
    return [Issue(_KEY, f"expected a model MuJoCo can safely open: {p}")
            for p in _scan(model)[1]]


def model_files(model: Path) -> list[Path]:
    """The model file, its includes and its asset files (the files a run reads, hashed into
    the manifest); the ones that cannot be read are left out."""
    return _scan(model)[0]


# ------------------------------------------------------------------------------ names


def check_names(model: Any, path: Path, aero: Any, imu: bool = False) -> list[Issue]:
    """The names the plant needs, missing from the compiled MjModel `model`, listed per type;
    and the root joint free, the sensors of the right dimension, the com site (and with `imu`
    the imu site) at the fuselage frame's origin."""
    import mujoco

    types = {"body": mujoco.mjtObj.mjOBJ_BODY, "joint": mujoco.mjtObj.mjOBJ_JOINT,
             "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR, "sensor": mujoco.mjtObj.mjOBJ_SENSOR,
             "site": mujoco.mjtObj.mjOBJ_SITE, "geom": mujoco.mjtObj.mjOBJ_GEOM}
    missing: list[str] = []
    for kind, names in required_names(aero, imu).items():
        gone = [n for n in names if mujoco.mj_name2id(model, types[kind], n) < 0]
        if gone:
            missing.append(f"{kind} {', '.join(gone)}")
    if missing:
        return [Issue(_KEY, f"expected a model with the rig's ornithopter elements, got "
                            f"{str(path)!r}, which lacks: {'; '.join(missing)}")]
    issues: list[str] = []
    root = model.joint(ROOT_JOINT)
    if int(root.type[0]) != int(mujoco.mjtJoint.mjJNT_FREE):
        issues.append(f"joint {ROOT_JOINT!r} must be a free joint")
    for name, dim in {**SENSORS, **(IMU_SENSORS if imu else {})}.items():
        got = int(model.sensor(name).dim[0])
        if got != dim:
            issues.append(f"sensor {name!r} must have dimension {dim}, has {got}")
    for name in (COM_SITE, IMU_SITE) if imu else (COM_SITE,):
        site = model.site(name)
        if int(site.bodyid[0]) != model.body("fuselage").id or any(site.pos) or \
                list(site.quat) != [1, 0, 0, 0]:
            issues.append(f"site {name!r} must sit at the fuselage frame's origin, unrotated")
    return [Issue(_KEY, f"{str(path)!r}: {p}") for p in issues]
