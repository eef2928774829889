"""The kernel cache keyed by source content (fwa_mj/_jit.py, docs/performance.md "Start-up").

A fresh clone gives every file a new modification time; numba's own cache would compile every
kernel again. These tests check that the package's kernels are cached under the digest of the
kernel modules' source, and that a kernel cached by one process is loaded, not compiled, by the
next one even after its file's modification time changed.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fwa_mj import _jit

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.skipif(not _jit.CONTENT_CACHE,
                                reason="numba missing, NUMBA_CACHE_DIR set or locator absent")


def test_digest_covers_every_kernel_module_and_changes_with_content() -> None:
    h = hashlib.sha256()
    for rel in _jit.KERNEL_MODULES:
        h.update(rel.encode() + b"\0" + (ROOT / "fwa_mj" / rel).read_bytes() + b"\0")
    assert _jit.kernel_sources_digest() == h.hexdigest()
    # every module that defines kernels is listed (an unlisted one would not invalidate the
    # kernels that inline it)
    users = {str(p.relative_to(ROOT / "fwa_mj")) for p in (ROOT / "fwa_mj").rglob("*.py")
             if ("jit(" in p.read_text() or "@jit" in p.read_text()) and "_jit" in p.read_text()}
    assert users <= set(_jit.KERNEL_MODULES), users - set(_jit.KERNEL_MODULES)


def test_the_package_kernels_live_under_the_digest_folder() -> None:
    from fwa_mj.plants.reduced.plant import rk4_substeps

    path = Path(rk4_substeps._cache._cache_path)  # type: ignore[attr-defined]
    assert path == _jit.cache_root() / _jit.kernel_sources_digest()[:20] / "plants/reduced/plant"


_CHILD = """
from fwa_mj.plants.reduced.plant import rk4_substeps
import numpy as np
x = np.zeros(13); x[6] = 1.0
z = np.zeros((3, 3))
rk4_substeps(x, np.zeros(3), np.zeros(3), z, z, False, 1.0, 9.81, 1.0, 1.0, 1.0, 1e-3, 1)
print("x2", x[2])
"""


def test_a_new_modification_time_loads_the_cache_instead_of_compiling(tmp_path: Path) -> None:
    env = {**os.environ, _jit.CACHE_DIR_ENV: str(tmp_path), "NUMBA_DEBUG_CACHE": "1"}
    env.pop("NUMBA_CACHE_DIR", None)
    env.pop("FWA_MJ_NO_NUMBA", None)

    def run() -> str:
        out = subprocess.run([sys.executable, "-c", _CHILD], cwd=ROOT, env=env, check=True,
                             capture_output=True, text=True)
        return out.stdout

    def x2(out: str) -> float:  # one RK4 step from rest under gravity: -g h^2 / 2
        return float(out.split("x2 ")[1].split()[0])

    first = run()
    assert "data saved" in first and abs(x2(first) + 0.5 * 9.81 * 1e-6) < 1e-18
    src = ROOT / "fwa_mj" / "plants" / "reduced" / "plant.py"
    st = src.stat()
    try:
        os.utime(src, (st.st_atime, st.st_mtime + 3600.0))  # as a fresh clone would
        second = run()
    finally:
        os.utime(src, (st.st_atime, st.st_mtime))
    assert "data loaded" in second and "data saved" not in second, second
    assert x2(second) == x2(first)


def test_a_cold_cache_is_announced_once_per_plant(tmp_path: Path, monkeypatch, capsys) -> None:
    """Before a plant's kernels are compiled for this version the first flight compiles them
    (10-20 s), so run, compare and sweep say so on stderr first (fwa_mj.cli.common
    .notice_cold_kernels); once the plant's cache folder exists they say nothing; a plant
    without kernels, and --quiet, never."""
    from types import SimpleNamespace

    from fwa_mj.cli.common import notice_cold_kernels

    monkeypatch.setenv(_jit.CACHE_DIR_ENV, str(tmp_path))
    loud, quiet = SimpleNamespace(quiet=False), SimpleNamespace(quiet=True)
    assert not _jit.cache_is_warm("reduced") and not _jit.cache_is_warm("mujoco")
    assert _jit.cache_is_warm("my_own_plant")  # no kernels to compile
    notice_cold_kernels(quiet, ["reduced"])
    assert capsys.readouterr().err == ""
    notice_cold_kernels(loud, ["mujoco", "reduced", "reduced"])
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "mujoco and reduced plant" in err
    (tmp_path / _jit.kernel_sources_digest()[:20] / "plants" / "reduced").mkdir(parents=True)
    notice_cold_kernels(loud, ["reduced", "my_own_plant"])
    assert capsys.readouterr().err == ""
    notice_cold_kernels(loud, ["mujoco"])
    assert "mujoco plant" in capsys.readouterr().err
