"""The kernel cache keyed by source content (fwa_mj/_jit.py, docs/performance.md "The kernel
cache") and the first run's compile notice (fwa_mj/compile_progress.py).

numba keys a cached kernel by its own file only, so a kernel that calls a kernel of another
module would stay stale when only that module is edited. The package points numba's public
setting ``NUMBA_CACHE_DIR`` at a folder named by the digest of every kernel module's source:
these tests check the digest, that kernels are saved there and loaded by the next process,
that a user's own ``NUMBA_CACHE_DIR`` wins, and that a process which compiles says so once.
"""

from __future__ import annotations

import hashlib
import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fwa_mj import _jit, compile_progress

ROOT = Path(__file__).resolve().parent.parent
needs_numba = pytest.mark.skipif(not _jit.HAVE_NUMBA, reason="numba missing")


def test_digest_covers_every_kernel_module_and_changes_with_content() -> None:
    h = hashlib.sha256()
    for rel in _jit.KERNEL_MODULES:
        h.update(rel.encode() + b"\0" + (ROOT / "fwa_mj" / rel).read_bytes() + b"\0")
    assert _jit.kernel_sources_digest() == h.hexdigest()
    # every module that defines kernels is listed (an unlisted one would not invalidate the
    # kernels that call it)
    users = {str(p.relative_to(ROOT / "fwa_mj")) for p in (ROOT / "fwa_mj").rglob("*.py")
             if ("jit(" in p.read_text() or "@jit" in p.read_text()
                 or "@cfunc(" in p.read_text()) and "_jit" in p.read_text()
             or "@cfunc(" in p.read_text()}
    assert users <= set(_jit.KERNEL_MODULES), users - set(_jit.KERNEL_MODULES)


_CHILD = """
import os
from fwa_mj import _jit
from fwa_mj.plants.reduced.plant import rk4_substeps
import numpy as np
x = np.zeros(13); x[6] = 1.0
z = np.zeros((3, 3))
rk4_substeps(x, np.zeros(3), np.zeros(3), z, z, False, 1.0, 9.81, 1.0, 1.0, 1.0, 1e-3, 1)
print("x2", x[2], "digest_cache", _jit.DIGEST_CACHE, "dir", os.environ["NUMBA_CACHE_DIR"])
"""


def _run(env: dict[str, str]) -> str:
    out = subprocess.run([sys.executable, "-c", _CHILD], cwd=ROOT, env=env, check=True,
                         capture_output=True, text=True)
    return out.stdout


def _x2(out: str) -> float:  # one RK4 step from rest under gravity: -g h^2 / 2
    return float(out.split("x2 ")[1].split()[0])


@needs_numba
def test_kernels_are_saved_under_the_digest_folder_and_loaded_by_the_next_process(
        tmp_path: Path) -> None:
    env = {**os.environ, _jit.CACHE_DIR_ENV: str(tmp_path), "NUMBA_DEBUG_CACHE": "1"}
    env.pop("NUMBA_CACHE_DIR", None)
    env.pop("FWA_MJ_NO_NUMBA", None)
    first = _run(env)
    folder = tmp_path / f"numba-{_jit.kernel_sources_digest()[:20]}"
    assert "data saved" in first and "digest_cache True" in first
    assert f"dir {folder}" in first
    assert abs(_x2(first) + 0.5 * 9.81 * 1e-6) < 1e-18
    assert any(folder.rglob("*.nbi")), "no numba index in the digest folder"
    assert (folder.stat().st_mode & 0o777) == 0o700  # private to the user
    second = _run(env)
    assert "data loaded" in second and "data saved" not in second, second
    assert _x2(second) == _x2(first)


@needs_numba
def test_the_users_own_numba_cache_dir_wins(tmp_path: Path) -> None:
    own = tmp_path / "own"
    env = {**os.environ, _jit.CACHE_DIR_ENV: str(tmp_path / "rig"), "NUMBA_CACHE_DIR": str(own)}
    env.pop("FWA_MJ_NO_NUMBA", None)
    env.pop(_jit.RIG_SET_ENV, None)
    out = _run(env)
    assert "digest_cache False" in out and f"dir {own}" in out
    assert any(own.rglob("*.nbi")) and not (tmp_path / "rig").exists()


@needs_numba
def test_a_child_chooses_its_own_digest_folder_not_the_parents(tmp_path: Path) -> None:
    """A NUMBA_CACHE_DIR the rig set (another source version's folder, inherited from a
    parent process) is not the user's: the child points numba at its own digest's folder."""
    parents = str(tmp_path / "numba-of-another-version")
    env = {**os.environ, _jit.CACHE_DIR_ENV: str(tmp_path), "NUMBA_CACHE_DIR": parents,
           _jit.RIG_SET_ENV: parents}
    env.pop("FWA_MJ_NO_NUMBA", None)
    out = _run(env)
    folder = tmp_path / f"numba-{_jit.kernel_sources_digest()[:20]}"
    assert "digest_cache True" in out and f"dir {folder}" in out
    assert not Path(parents).exists()


@needs_numba
def test_a_compile_is_announced_once_and_counted() -> None:
    """A kernel numba has not compiled yet (defined here, so never cached) fires numba's
    compile event: the rig says so once, with the plants; a kernel already compiled does
    not, and --quiet says nothing but still counts the time."""
    import numba

    loud = io.StringIO()
    compile_progress.install(["reduced", "mujoco", "reduced"], stream=loud)
    before = compile_progress.compile_seconds()

    @numba.njit
    def twice(x: float) -> float:
        return 2.0 * x

    @numba.njit
    def thrice(x: float) -> float:
        return 3.0 * x

    assert twice(1.5) == 3.0 and thrice(1.0) == 3.0
    text = loud.getvalue()
    assert text.count("\n") == 1 and "mujoco and reduced plant" in text, text
    assert compile_progress.compile_seconds() > before

    quiet = io.StringIO()
    compile_progress.install(["reduced"], quiet=True, stream=quiet)
    assert twice(2.0) == 4.0  # compiled already: no event

    @numba.njit
    def four(x: float) -> float:
        return 4.0 * x

    spent = compile_progress.compile_seconds()
    assert four(1.0) == 4.0
    assert quiet.getvalue() == "" and compile_progress.compile_seconds() > spent


def test_the_live_line_counts_the_kernels_and_ends_its_line() -> None:
    out = io.StringIO()
    compile_progress.install(["mujoco"], live=True, stream=out)
    with compile_progress.step("fwa_mj.plants.mujoco.stepping.plugin (C)"):
        with compile_progress.step("fwa_mj.x.inner"):
            pass
    text = out.getvalue()
    assert text.startswith("fwa-mj: compiling the rig's kernels for the mujoco plant")
    assert "2 kernels compiled" in text and text.endswith("\n")
    compile_progress.install([], quiet=True)
