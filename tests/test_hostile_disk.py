"""Files written whole and no hang on a full disk (issue #25 classes 4 and 5): `trim
--envelope` wrote its JSON and PNG in place, so a Ctrl-C left an unreadable PNG and a full disk
a partial JSON; every file goes through the rig's atomic writer now (fwa_mj/outputs.py). A
MuJoCo run recording onto a full disk, or under `ulimit -f`, ends on SIGTERM within 5 s.

The write limit is RLIMIT_FSIZE (`ulimit -f`) in the child: a write beyond it fails (EFBIG,
Python ignores SIGXFSZ) at an exact byte, like a disk that fills there; with a SIGXFSZ handler
that SIGKILLs the process, the process dies at that byte instead, as a kill mid-write would.
Where a tmpfs can be mounted (root), a real full disk (ENOSPC) is tested too."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from procs import PROGRESS, wait_for

SCENARIO = "mujoco_hover"
FILES = (f"{SCENARIO}.envelope.json", f"{SCENARIO}.envelope.png")
TRIM = ["trim", SCENARIO, "--envelope", "--sweep", "2"]

#: runs `fwa-mj ARGS` with file sizes capped at LIMIT bytes; MODE kill: SIGKILL at the write
#: that crosses it, else the write fails
_CHILD = """\
import os, resource, signal, sys
limit, mode = int(sys.argv[1]), sys.argv[2]
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot  # its font cache before the cap
from fwa_mj.cli import main
if mode == "kill":
    signal.signal(signal.SIGXFSZ, lambda *a: os.kill(os.getpid(), signal.SIGKILL))
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
sys.exit(main(sys.argv[3:]))
"""


def _capped(limit: int, mode: str, args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", _CHILD, str(limit), mode, *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def envelope(tmp_path_factory) -> dict[str, bytes]:
    """The envelope's files as a whole run writes them (this also warms the map cache)."""
    pytest.importorskip("matplotlib")
    folder = tmp_path_factory.mktemp("whole")
    done = subprocess.run([sys.executable, "-m", "fwa_mj.cli", *TRIM, "--out", str(folder)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return {name: (folder / name).read_bytes() for name in FILES}


def _whole_or_absent(folder: Path, old: dict[str, bytes]) -> None:
    """Each envelope file is absent, the old one, or complete (JSON that parses, a PNG that
    decodes); never part of one."""
    import matplotlib.image

    for name in FILES:
        path = folder / name
        if not path.exists() or path.read_bytes() == old[name]:
            continue
        if name.endswith(".json"):
            assert json.loads(path.read_text())["points"], name
        else:
            assert matplotlib.image.imread(path).size > 0, name


@pytest.mark.parametrize("limit", [1000, 20000])  # inside the JSON (1.7 kB), inside the PNG
@pytest.mark.parametrize("mode", ["kill", "full"])
def test_trim_envelope_files_are_whole_after_a_kill_or_a_full_disk(tmp_path: Path, envelope,
                                                                  mode: str, limit: int) -> None:
    for stale in (True, False):
        out = tmp_path / f"out-{stale}"
        out.mkdir()
        if stale:  # an earlier envelope in place: it stays whole until the new one is
            for name, data in envelope.items():
                (out / name).write_bytes(data)
        done = _capped(limit, mode, [*TRIM, "--out", str(out)], tmp_path)
        if mode == "kill":
            assert done.returncode == -signal.SIGKILL, done.stderr
        else:
            assert done.returncode == 2, done.stderr
            assert "Traceback" not in done.stderr
            cut = FILES[0] if limit < len(envelope[FILES[0]]) else FILES[1]
            assert f"{cut}: cannot write: File too large" in done.stderr, done.stderr
            assert not list(out.glob(".*.tmp"))  # the temporary file is removed
        _whole_or_absent(out, envelope)
        if stale:
            assert sorted(p.name for p in out.iterdir() if not p.name.endswith(".tmp")) == \
                sorted(FILES)


def _mount_tmpfs(where: Path, size: str) -> bool:
    where.mkdir()
    try:
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs",
                               str(where)], capture_output=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0


def test_trim_envelope_on_a_real_full_disk(tmp_path: Path, envelope) -> None:
    mnt = tmp_path / "small"
    if not _mount_tmpfs(mnt, "8k"):  # two pages: the JSON fits, the PNG does not
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        done = subprocess.run([sys.executable, "-m", "fwa_mj.cli", *TRIM, "--out", str(mnt)],
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 2, done.stderr
        assert f"{FILES[1]}: cannot write: No space left on device (the disk is full)" in \
            done.stderr, done.stderr
        assert "Traceback" not in done.stderr
        assert sorted(p.name for p in mnt.iterdir()) == [FILES[0]]  # whole; no part of a PNG
        _whole_or_absent(mnt, envelope)
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True, timeout=30)


@pytest.mark.parametrize("disk", ["ulimit", "tmpfs"])
def test_a_mujoco_run_recording_onto_a_full_disk_ends_on_sigterm_within_5_s(
        tmp_path: Path, disk: str) -> None:
    out = tmp_path / "out"
    if disk == "tmpfs":
        if not _mount_tmpfs(out, "64k"):
            pytest.skip("cannot mount a tmpfs here (needs root)")
        cmd = [sys.executable, "-m", "fwa_mj.cli"]
    else:
        out.mkdir()
        cmd = [sys.executable, "-c", _CHILD, str(64 * 1024), "full"]
    proc = subprocess.Popen([*cmd, "run", SCENARIO, "--set", "duration_s=600", "--out",
                             str(out)], cwd=tmp_path, stderr=subprocess.PIPE, env=PROGRESS)
    try:
        wait_for(proc, b"simulated", timeout_s=300)  # flying, the recording filling the disk
        time.sleep(2.0)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
        waited = time.monotonic() - t0
        assert proc.returncode in (130, 2) and waited < 5.0, (proc.returncode, waited)
        left = sorted(p.name for p in out.iterdir())
        stem = f"{SCENARIO}-mujoco-ladrc_mpc"
        assert left in ([], [f"{stem}.manifest.json", f"{stem}.metrics.json", f"{stem}.rrd"]), \
            left  # nothing, or a complete set: never a part of one
    finally:
        if proc.poll() is None:  # it hung: end it (its helper dies with it) before the umount
            proc.kill()
            proc.wait(timeout=60)
        if disk == "tmpfs":
            subprocess.run(["umount", str(out)], capture_output=True, timeout=30)
