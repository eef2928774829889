"""Cache trust (issue #25 class 2; fwa_mj/cache_trust.py, README "Security"): a cache folder
someone else owns or may write is refused with how to fix it, and an artefact that is not the
one the rig wrote is rebuilt, never loaded. Each folder below is made the bad way for real."""

from __future__ import annotations

import dataclasses
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fwa_mj import _jit
from fwa_mj.cache_trust import (
    UntrustedCache,
    record_artefact,
    trusted_folder,
    verify_artefact,
)
from fwa_mj.cli import main

ROOT = Path(__file__).resolve().parent.parent
ROOT_USER = hasattr(os, "geteuid") and os.geteuid() == 0
NOBODY = 65534  # a uid and gid that are not the test's (root may chown to them)
posix = pytest.mark.skipif(not hasattr(os, "geteuid"), reason="POSIX permissions")


def _check(folder: Path, **kw: object) -> Path:
    return trusted_folder(folder, what="test cache folder", setting="$TEST_CACHE", **kw)


@posix
def test_a_missing_folder_is_created_private_and_trusted(tmp_path: Path) -> None:
    folder = _check(tmp_path / "a" / "b")
    assert folder.is_dir()
    for p in (tmp_path / "a", tmp_path / "a" / "b"):
        assert stat.S_IMODE(p.stat().st_mode) == 0o700


@posix
@pytest.mark.parametrize("bits", [0o002, 0o022])
def test_a_folder_others_may_write_is_refused_with_how_to_fix_it(tmp_path: Path,
                                                                 bits: int) -> None:
    folder = tmp_path / "shared"
    folder.mkdir()
    os.chmod(folder, 0o755 | bits)
    if bits & 0o020 and ROOT_USER:
        os.chown(folder, -1, NOBODY)  # a group that is not the user's private one
    elif bits & 0o020:
        pytest.skip("making a folder group-writable by another group needs root")
    with pytest.raises(UntrustedCache) as err:
        _check(folder)
    text = str(err.value)
    assert str(folder) in text and "may write to it" in text and "run their code" in text
    assert "chmod go-w" in text and "$TEST_CACHE" in text


@posix
def test_a_folder_owned_by_another_user_is_refused(tmp_path: Path) -> None:
    if ROOT_USER:
        folder = tmp_path / "theirs"
        folder.mkdir(mode=0o700)
        os.chown(folder, NOBODY, NOBODY)
    else:
        folder = Path("/")  # root's, not the test user's
    with pytest.raises(UntrustedCache) as err:
        _check(folder, create=False)
    assert "not by you" in str(err.value) and "chown" in str(err.value)


@posix
def test_a_folder_above_that_others_may_write_is_refused_unless_sticky(tmp_path: Path) -> None:
    above = tmp_path / "open"
    above.mkdir()
    os.chmod(above, 0o777)
    with pytest.raises(UntrustedCache) as err:
        _check(above / "cache")
    assert str(above) in str(err.value) and "go-w" in str(err.value)
    os.chmod(above, 0o1777)  # as /tmp: nobody may rename or replace another's entries
    assert _check(above / "cache").is_dir()


@posix
def test_a_link_to_an_open_folder_is_judged_by_its_target(tmp_path: Path) -> None:
    target = tmp_path / "target"
    target.mkdir()
    os.chmod(target, 0o777)
    (tmp_path / "link").symlink_to(target)
    with pytest.raises(UntrustedCache):
        _check(tmp_path / "link", create=False)


@posix
def test_a_planted_or_shared_file_in_a_checked_folder_is_refused(tmp_path: Path) -> None:
    folder = _check(tmp_path / "c")
    (folder / "index.nbi").write_bytes(b"x")
    assert _check(folder, entries=True) == folder
    os.chmod(folder / "index.nbi", 0o666)
    with pytest.raises(UntrustedCache) as err:
        _check(folder, entries=True)
    assert "index.nbi" in str(err.value)
    (folder / "index.nbi").unlink()
    (folder / "link.nbi").symlink_to(tmp_path)
    with pytest.raises(UntrustedCache, match="symbolic link"):
        _check(folder, entries=True)


@posix
def test_an_artefact_loads_only_as_recorded(tmp_path: Path) -> None:
    f = tmp_path / "map.npz"
    f.write_bytes(b"tables")
    assert not verify_artefact(f)  # no recorded hash: not the rig's
    digest = record_artefact(f)
    assert verify_artefact(f) and verify_artefact(f, digest)
    f.write_bytes(b"tablez")  # damaged (same size)
    assert not verify_artefact(f)
    record_artefact(f)
    os.chmod(f, 0o666)  # anyone could have written it
    assert not verify_artefact(f)
    os.chmod(f, 0o644)
    assert verify_artefact(f)
    f.unlink()
    (tmp_path / "elsewhere").write_bytes(b"tablez")
    f.symlink_to(tmp_path / "elsewhere")
    assert not verify_artefact(f)


# ------------------------------------------------------------------ the wrench-map cache


def _tiny_flapping(cache: Path) -> object:
    from conftest import SCENARIOS, make_scenario

    return make_scenario(SCENARIOS / "flapping_cruise.yaml", {
        "plant.mujoco.allocation.cache_dir": str(cache),
        "plant.mujoco.allocation.airspeed_points": 2,
        "plant.mujoco.allocation.frequency_points": 2,
        "plant.mujoco.allocation.amplitude_points": 2,
        "plant.mujoco.allocation.deflection_points": 3})


@posix
def test_a_poisoned_wrench_map_is_rebuilt_never_flown(tmp_path: Path) -> None:
    from fwa_mj.plants.mujoco.analysis.tunnel import load_or_build, map_key

    sc = _tiny_flapping(tmp_path / "maps")
    fresh = load_or_build(sc)
    path = tmp_path / "maps" / f"{map_key(sc)[:32]}.npz"
    assert path.is_file() and verify_artefact(path)
    poisoned = dataclasses.replace(fresh, wing_left=3.0 * fresh.wing_left,
                                   build_s=fresh.build_s + 1.0)
    poisoned.save(path)  # same key, other tables: what a shared cache could be given
    again = load_or_build(sc)
    assert np.array_equal(again.wing_left, fresh.wing_left)
    assert again.build_s != poisoned.build_s  # rebuilt, not read
    assert verify_artefact(path)  # and the cache holds the rebuilt map again


@posix
def test_a_shared_wrench_map_cache_is_refused_by_the_command(tmp_path: Path, capsys) -> None:
    maps = tmp_path / "maps"
    maps.mkdir()
    os.chmod(maps, 0o777)
    code = main(["run", "flapping_cruise", "--set", "duration_s=0.1", "--set",
                 "evaluation_start_s=0", "--set",
                 f"plant.mujoco.allocation.cache_dir={maps}", "--out", str(tmp_path),
                 "--no-record", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "refused as the wrench-map cache folder" in err and "chmod go-w" in err
    assert "plant.mujoco.allocation.cache_dir" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["maps"]  # nothing written


# ------------------------------------------------------------------ the kernel cache


def _fly(env_extra: dict[str, str], out: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, **env_extra}
    env.pop("NUMBA_CACHE_DIR", None) if "NUMBA_CACHE_DIR" not in env_extra else None
    return subprocess.run([sys.executable, "-m", "fwa_mj.cli", "run", "paper_spiral",
                           "--set", "duration_s=0.05", "--out", str(out), "--no-record",
                           "--quiet"], env=env, capture_output=True, text=True, timeout=300,
                          cwd=ROOT)


@posix
@pytest.mark.skipif(not _jit.HAVE_NUMBA, reason="numba is not installed")
def test_a_shared_kernel_cache_folder_is_refused_before_numba_reads_it(tmp_path: Path) -> None:
    shared = tmp_path / "kernels"
    shared.mkdir()
    os.chmod(shared, 0o777)
    out = tmp_path / "out"
    out.mkdir()
    proc = _fly({_jit.CACHE_DIR_ENV: str(shared)}, out)
    assert proc.returncode == 2, proc.stderr
    assert "refused as the kernel cache folder" in proc.stderr
    assert "chmod go-w" in proc.stderr and _jit.CACHE_DIR_ENV in proc.stderr
    assert "Traceback" not in proc.stderr and list(out.iterdir()) == []
    proc = _fly({"NUMBA_CACHE_DIR": str(shared)}, out)  # numba's own variable too
    assert proc.returncode == 2 and "refused as the numba cache folder" in proc.stderr


@posix
@pytest.mark.skipif(not _jit.HAVE_NUMBA, reason="numba is not installed")
def test_a_planted_index_file_in_the_kernel_cache_is_refused(tmp_path: Path) -> None:
    cache = tmp_path / "kernels"
    # numba keeps its index files in subfolders named after the sources' folders
    leaf = cache / f"numba-{_jit.kernel_sources_digest()[:20]}" / "work" / "estimators"
    leaf.mkdir(parents=True)
    planted = leaf / "_kernels.mahony_block-1.py311.nbi"
    planted.write_bytes(b"not numba's")
    os.chmod(planted, 0o666)  # as one another user of a shared folder could leave
    out = tmp_path / "out"
    out.mkdir()
    proc = _fly({_jit.CACHE_DIR_ENV: str(cache)}, out)
    assert proc.returncode == 2, proc.stderr
    assert planted.name in proc.stderr and "refused as a file of the kernel cache" in \
        proc.stderr


@posix
def test_a_plugin_library_without_its_recorded_hash_is_rebuilt_not_loaded(
        tmp_path: Path, monkeypatch) -> None:
    from fwa_mj.plants.mujoco.stepping import plugin

    monkeypatch.setenv(_jit.CACHE_DIR_ENV, str(tmp_path))
    monkeypatch.delenv(plugin.NO_PLUGIN_ENV, raising=False)
    monkeypatch.setattr(_jit, "HAVE_NUMBA", True)
    cc, lib = plugin._compiler(), plugin._libmujoco()
    if cc is None or lib is None:
        pytest.skip("no C compiler or MuJoCo library: the plugin is never built here")
    key = plugin._key(cc, lib)
    dest = _jit.cache_dir(f"mujoco-plugin-{key[:20]}") / "libfwa_mj_stepping.so"
    dest.write_bytes(b"\x7fELF planted")  # in the rig's own folder, but not what it built
    os.chmod(dest, 0o600)
    dest.with_suffix(".sha256").write_text("0" * 64)
    built, loaded = [], []
    monkeypatch.setattr(plugin, "_build", lambda *a: built.append(a) or (_ for _ in ()
                                                                         ).throw(OSError("x")))
    monkeypatch.setattr(plugin.mujoco, "mj_loadPluginLibrary", lambda p: loaded.append(p))
    got, why = plugin._load()
    assert got is None and "could not be built" in why
    assert len(built) == 1 and loaded == []  # rebuilt (here: failed), never loaded
