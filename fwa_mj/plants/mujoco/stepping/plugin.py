"""The MuJoCo plant's engine plugin: its per-step kernel inside ``mj_step`` (docs/performance.md,
"One supported way to be fast").

MuJoCo's engine plugins are its documented way to run compiled code inside ``mj_step``
(``mjplugin.h``; its own ``plugin/elasticity`` and ``plugin/actuator`` are built so). A
passive-force plugin's ``compute`` runs at every evaluation of the forward dynamics, after the
evaluation's kinematics and velocities and before the actuators and ``mj_fwdAcceleration``
read ``ctrl`` and ``xfrc_applied``; its ``advance`` after every step's integration. The rig's
plugin (fwa_mj/plants/mujoco/stepping/shim.c, a few lines of C) calls the plant's compiled
kernel (a numba ``cfunc``, :mod:`.compiled`) with the arrays of the mjData it is given, so a
control period is one ``mujoco.mj_step(model, data, nstep)`` from Python and no Python runs
per step or stage. The plugin is per model (an instance in the plant's MjSpec) and per data
(the plant's context in ``mjData.plugin_data``): MuJoCo's process-wide callbacks
(``mjcb_control``, ``mjcb_passive``) stay the user's, and plants may step in several threads.

The C file is compiled at first use, against the installed MuJoCo's own headers (so mjData's
layout is exactly that version's) and linked to its library, by the C compiler Python was
built with (``sysconfig``'s ``CC``, else ``cc``), into :func:`fwa_mj._jit.cache_dir`
``("mujoco-plugin-<key>")``, the key hashing the source, the layout it is compiled for, the
MuJoCo version and the compiler; a library whose recorded SHA-256 does not match is rebuilt,
never loaded. Without a compiler, without numba, or with ``FWA_MJ_NO_PLUGIN=1``,
:func:`library` returns None with the reason and the plant steps from Python
(:mod:`.stepper`).
"""

from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

import mujoco

from fwa_mj import _jit, compile_progress
from fwa_mj.plants.mujoco.stepping import layout

__all__ = ["Library", "library", "NO_PLUGIN_ENV", "add_to_spec", "INSTANCE", "fallback_notice"]

#: set to 1 to step the MuJoCo plant from Python (the plugin's fallback, slower)
NO_PLUGIN_ENV = "FWA_MJ_NO_PLUGIN"
#: the plugin instance's name in the plant's model
INSTANCE = "fwa_mj_stepping"
_SOURCE = Path(__file__).with_name("shim.c")
_BUILD_TIMEOUT_S = 120.0


@dataclass(frozen=True)
class Library:
    """The loaded plugin library: the plugin's registered name and the file."""

    plugin_name: str
    path: Path


_lock = threading.Lock()
_result: tuple[Library | None, str] | None = None


def _mujoco_dir() -> Path:
    return Path(mujoco.__file__).resolve().parent


def _libmujoco() -> Path | None:
    """The libmujoco shared library the ``mujoco`` package loads (the one inside it)."""
    for pattern in ("libmujoco.so*", "libmujoco*.dylib"):
        found = sorted(_mujoco_dir().glob(pattern))
        if found:
            return found[-1]
    return None


def _compiler() -> list[str] | None:
    """The C compiler command: Python's own (``sysconfig`` CC) when it is on PATH, else cc."""
    for cmd in (sysconfig.get_config_var("CC") or "", "cc"):
        parts = shlex.split(cmd)
        if parts and shutil.which(parts[0]):
            return parts
    return None


def _defines(name: str) -> list[str]:
    return [f'-DFWA_PLUGIN_NAME="{name}"', f"-DFWA_CI_ARMED={layout.CI_ARMED}",
            f"-DFWA_CI_KERNEL={layout.CI_KERNEL}", f"-DFWA_CI_P0={layout.CI_P0}",
            f"-DFWA_EVALUATE={layout.EVALUATE}", f"-DFWA_ADVANCE={layout.ADVANCE}",
            "-DFWA_ABI=1"]


def _key(cc: list[str], lib: Path) -> str:
    h = hashlib.sha256()
    for part in (_SOURCE.read_bytes(), " ".join(_defines("")).encode(), mujoco.__version__.encode(),
                 (_mujoco_dir() / "include" / "mujoco" / "mujoco.h").read_bytes(),
                 " ".join(cc).encode(), lib.name.encode()):
        h.update(part + b"\0")
    return h.hexdigest()


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _build(cc: list[str], lib: Path, name: str, dest: Path) -> None:
    """Compile the shim into dest (built in a private folder and renamed into place, so
    processes building at once never load half a file), with its SHA-256 beside it."""
    folder = dest.parent
    with tempfile.TemporaryDirectory(prefix=".build-", dir=folder) as tmp:
        out = Path(tmp) / dest.name
        cmd = [*cc, "-O2", "-shared", "-fPIC", "-std=c11",
               f"-I{_mujoco_dir() / 'include'}", *_defines(name), str(_SOURCE), "-o", str(out),
               str(lib), f"-Wl,-rpath,{lib.parent}"]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=_BUILD_TIMEOUT_S)
        if done.returncode != 0:
            raise OSError(f"{' '.join(cmd[:1])} failed: {done.stderr.strip()[:400]}")
        (Path(tmp) / "sha256").write_text(_sha256(out))
        os.replace(out, dest)
        os.replace(Path(tmp) / "sha256", dest.with_suffix(".sha256"))


def _load() -> tuple[Library | None, str]:
    if os.environ.get(NO_PLUGIN_ENV):
        return None, f"disabled by {NO_PLUGIN_ENV}"
    if not _jit.HAVE_NUMBA:
        return None, "numba is not importable (or FWA_MJ_NO_NUMBA is set)"
    cc, lib = _compiler(), _libmujoco()
    if cc is None:
        return None, "no C compiler (cc) to build its plugin"
    if lib is None or not (_mujoco_dir() / "include" / "mujoco" / "mujoco.h").is_file():
        return None, f"no MuJoCo library and headers in {_mujoco_dir()}"
    try:
        key = _key(cc, lib)  # reads the shim's source: an install without it has no plugin
        name = f"fwa_mj.stepping.{key[:12]}"
        dest = _jit.cache_dir(f"mujoco-plugin-{key[:20]}") / "libfwa_mj_stepping.so"
        digest = dest.with_suffix(".sha256")
        if not (dest.is_file() and digest.is_file() and digest.read_text() == _sha256(dest)):
            with compile_progress.step("fwa_mj.plants.mujoco.stepping.plugin (C)"):
                _build(cc, lib, name, dest)
        mujoco.mj_loadPluginLibrary(str(dest))
    except (OSError, subprocess.SubprocessError, ValueError) as exc:
        return None, f"its plugin could not be built: {exc}"
    return Library(name, dest), ""


def library() -> tuple[Library | None, str]:
    """The plugin library, built at the first call of the process (or found built), loaded
    and registered; or (None, why not)."""
    global _result
    with _lock:
        if _result is None:
            _result = _load()
        return _result


def add_to_spec(spec: mujoco.MjSpec, lib: Library) -> None:
    """Give the model an instance of the plugin (the plant's, :data:`INSTANCE`)."""
    spec.activate_plugin(lib.plugin_name)
    spec.add_plugin(name=INSTANCE, plugin_name=lib.plugin_name, active=True)


_said: set[str] = set()


def fallback_notice(why: str) -> None:
    """Say on stderr, once a process for each reason, that a plant steps from Python (unless
    the user chose so with :data:`NO_PLUGIN_ENV`)."""
    message = (f"fwa-mj: the MuJoCo plant steps from Python, one call per physics step and RK4 "
               f"stage (slower; the same numbers): {why}. A C compiler and numba make it fast "
               f"(README, \"Speed\").")
    if message not in _said and not os.environ.get(NO_PLUGIN_ENV):
        _said.add(message)
        print(message, file=sys.stderr)
