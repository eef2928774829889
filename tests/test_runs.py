"""Run folders, staged sets, locks, write errors and signals (docs/design.md, "Outputs"): a
run's files appear as one complete set or not at all, whatever happens to the process."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from procs import PROGRESS, wait_for

from fwa_mj.cli import main
from fwa_mj.outputs import (
    LATEST,
    DirLock,
    OutputError,
    RunFolder,
    inside,
    latest_folder,
    recover_sets,
)

ROOT = Path(__file__).resolve().parent.parent
SCEN = ROOT / "scenarios"
STEP = str(SCEN / "paper_altitude_step.yaml")
STEM = "paper_altitude_step-reduced-ladrc_mpc"
SHORT = ["--set", "duration_s=1", "--set", "evaluation_start_s=0"]
SET = [f"{STEM}.rrd", f"{STEM}.histories.parquet", f"{STEM}.manifest.json",
       f"{STEM}.metrics.json"]


def _cli(*args: str, cwd: Path) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "fwa_mj._entry", *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _visible(runs: Path) -> list[Path]:
    return sorted(p for p in runs.iterdir() if not p.name.startswith(".")
                  and p.name != LATEST) if runs.exists() else []


def _complete(folder: Path, record: bool = True) -> bool:
    names = {p.name for p in folder.iterdir()}
    want = set(SET if record else SET[1:])
    return names == want and json.loads((folder / SET[3]).read_text())["status"] in (
        "completed", "interrupted")


def test_two_runs_started_together_get_two_complete_folders(tmp_path):
    procs = [_cli("run", STEP, *SHORT, "--quiet", cwd=tmp_path)
             for _ in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    runs = tmp_path / "runs"
    folders = _visible(runs)
    assert len(folders) == 2 and all(_complete(f) for f in folders)
    assert all(f.name.startswith(STEM + "-") for f in folders)
    assert latest_folder(runs) in [f for f in folders]  # the one that finished last
    assert not [p for p in runs.iterdir() if p.name.startswith(".")]  # no stage, no lock


def test_a_run_killed_mid_flight_leaves_no_folder_and_the_next_run_cleans_up(
        tmp_path, capsys, monkeypatch):
    runs = tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, "-m", "fwa_mj._entry", "run", STEP, "--set",
                             "duration_s=400"], cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env=PROGRESS)
    wait_for(proc, b"simulated", timeout_s=300)  # its progress line: flying now
    proc.kill()
    proc.wait(timeout=60)
    stages = [p for p in runs.glob(".stage-*") if p.is_dir()]
    assert len(stages) == 1 and _visible(runs) == [] and latest_folder(runs) is None
    old = time.time() - 60  # past the grace a fresh stage is given
    os.utime(stages[0], (old, old))
    monkeypatch.chdir(tmp_path)
    assert main(["run", STEP, *SHORT, "--quiet", "--no-record"]) == 0
    assert "removed" in capsys.readouterr().err and not stages[0].exists()
    assert [latest_folder(runs)] == _visible(runs) and _complete(_visible(runs)[0], False)


_KILL_IN_COMMIT = textwrap.dedent("""
    import os, signal, sys
    import fwa_mj.outputs as o
    from fwa_mj.cli import main
    n_kill = int(sys.argv[1])
    real_finish, real_replace = o._finish_commit, os.replace
    calls = [0]
    def replace(a, b):
        calls[0] += 1
        if calls[0] == n_kill:
            os.kill(os.getpid(), signal.SIGKILL)
        real_replace(a, b)
    def finish(*args):
        o.os.replace = replace
        real_finish(*args)
    o._finish_commit = finish
    sys.exit(main(sys.argv[2:]))
""")


def _seeds(out: Path) -> dict[str, object]:
    """Which run each file of the set in `out` belongs to (json: its seed; rrd: its bytes)."""
    found: dict[str, object] = {}
    for name in SET:
        p = out / name
        if p.exists():
            found[name] = p.read_bytes() if name.endswith((".rrd", ".parquet")) else \
                json.loads(p.read_text())["seed"]
    return found


@pytest.mark.parametrize("kill_at", [1, 2, 3, 4, 5])
def test_a_force_rerun_killed_mid_commit_leaves_old_or_new_set_never_a_mix(tmp_path, kill_at):
    out = tmp_path / "o"
    out.mkdir()
    common = [STEP, *SHORT, "--out", str(out), "--quiet"]
    assert main(["run", *common, "--seed", "1"]) == 0
    old = _seeds(out)
    script = tmp_path / "kill.py"
    script.write_text(_KILL_IN_COMMIT)
    proc = subprocess.run([sys.executable, str(script), str(kill_at), "run", *common,
                           "--seed", "2", "--force"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    now = _seeds(out)
    # the commit moves the old metrics aside first and the new metrics in last: a metrics
    # file present means the whole set is there, all of one run
    if f"{STEM}.metrics.json" in now:
        assert now == old or (len(now) == len(SET) and set(now.values()) - {old[SET[0]]} and
                              now[SET[2]] == now[SET[3]] == 2), now
    recover_sets(out)  # what the next fwa-mj writing into `out` does first
    new = _seeds(out)
    assert len(new) == len(SET) and new[SET[2]] == new[SET[3]] == 2 and new[SET[0]] != old[SET[0]]
    left = sorted(p.name for p in out.iterdir())  # the killed process's empty lock file stays
    assert left in (sorted(SET), sorted([*SET, ".fwa-mj.lock"]))


def test_a_failed_commit_restores_the_old_set(tmp_path, monkeypatch, capsys):
    out = tmp_path / "o"
    out.mkdir()
    common = ["run", STEP, *SHORT, "--out", str(out), "--quiet"]
    assert main([*common, "--seed", "1"]) == 0
    old = _seeds(out)
    import fwa_mj.outputs as o

    real_finish, real_replace = o._finish_commit, os.replace
    calls = [0]

    def replace(a: object, b: object) -> None:
        calls[0] += 1
        if calls[0] == 6:  # old set aside (4), the new recording in: then the disk fails
            raise OSError(errno.EIO, "Input/output error")
        real_replace(a, b)  # type: ignore[arg-type]

    def finish(*args: object) -> None:
        monkeypatch.setattr(o.os, "replace", replace)
        try:
            real_finish(*args)  # type: ignore[arg-type]
        finally:
            monkeypatch.setattr(o.os, "replace", real_replace)

    monkeypatch.setattr(o, "_finish_commit", finish)
    assert main([*common, "--seed", "2", "--force"]) == 2
    assert "cannot write" in capsys.readouterr().err
    assert _seeds(out) == old and sorted(p.name for p in out.iterdir()) == sorted(SET)


def test_force_without_a_recording_removes_the_old_one(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    common = ["run", STEP, *SHORT, "--out", str(out), "--quiet"]
    assert main(common) == 0
    assert main([*common, "--no-record"]) == 2  # the old recording is part of the set
    assert main([*common, "--no-record", "--force", "--seed", "3"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(SET[1:])  # no stale .rrd beside


def test_a_second_writer_on_a_locked_out_is_refused(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    with DirLock(out):
        for cmd in (["run", STEP], ["compare", STEP, "--plants", "reduced"],
                    ["sweep", str(SCEN / "sweeps" / "paper_spiral_robustness.yaml")]):
            assert main([*cmd, "--out", str(out), "--quiet"]) == 2
            err = capsys.readouterr().err
            assert "another fwa-mj" in err and str(os.getpid()) in err
        assert [p.name for p in out.iterdir()] == [".fwa-mj.lock"]
    assert list(out.iterdir()) == []  # released: the lock file goes with it
    assert main(["run", STEP, *SHORT, "--out", str(out), "--quiet"]) == 0


def test_a_second_process_is_refused_while_a_run_writes(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    first = _cli("run", STEP, "--set", "duration_s=400", "--out", str(out), cwd=tmp_path)
    deadline = time.monotonic() + 120
    while not (out / ".fwa-mj.lock").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    second = subprocess.run([sys.executable, "-m", "fwa_mj.cli", "run", STEP, "--out",
                             str(out)], cwd=tmp_path, capture_output=True, text=True,
                            timeout=300)
    first.send_signal(signal.SIGTERM)
    first.communicate(timeout=300)
    assert second.returncode == 2 and "another fwa-mj" in second.stderr, second.stderr
    assert first.returncode == 130


# ------------------------------------------------------------------------------ write errors


def _enospc(*_: object, **__: object) -> None:
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.mark.parametrize("where", ["manifest", "recording", "metrics", "flush"])
@pytest.mark.parametrize("explicit_out", [False, True])
def test_a_full_disk_at_each_write_is_exit_2_naming_the_file_and_keeps_nothing(
        tmp_path, monkeypatch, capsys, where, explicit_out):
    import rerun as rr

    import fwa_mj.jobs
    import fwa_mj.record

    monkeypatch.chdir(tmp_path)
    out = tmp_path / "o"
    out.mkdir()
    writes = {"manifest": 1, "metrics": 2}
    real_json = fwa_mj.jobs.atomic_write_json
    calls = [0]

    def json_write(path: Path, obj: object) -> None:
        calls[0] += 1
        if calls[0] == writes.get(where):
            _enospc()
        real_json(path, obj)

    monkeypatch.setattr(fwa_mj.jobs, "atomic_write_json", json_write)
    if where == "recording":
        monkeypatch.setattr(fwa_mj.record, "write_recording", _enospc)
    if where == "flush":  # the Rerun file sink reporting a full disk on the flush
        def flush(self: object, **kw: object) -> None:
            raise RuntimeError("Failed to write: No space left on device (os error 28)")

        monkeypatch.setattr(rr.RecordingStream, "flush", flush)
    args = ["run", STEP, *SHORT, "--quiet"]
    code = main([*args, "--out", str(out)] if explicit_out else args)
    err = capsys.readouterr().err
    suffix = {"manifest": ".manifest.json", "recording": ".rrd", "flush": ".rrd",
              "metrics": ".metrics.json"}[where]
    assert code == 2 and err.count("\n") == 1, err
    assert f"{STEM}{suffix}: cannot write: No space left on device" in err, err
    assert list(out.iterdir()) == []
    runs = tmp_path / "runs"
    assert not runs.exists() or list(runs.iterdir()) == []


def test_a_stalled_recording_close_ends_with_a_message_not_a_hang(tmp_path, monkeypatch,
                                                                   capsys):
    import rerun as rr

    import fwa_mj.record.writer as writer

    monkeypatch.setattr(writer, "FLUSH_TIMEOUT_S", 0.5)
    monkeypatch.setattr(rr.RecordingStream, "disconnect", lambda self: time.sleep(3))
    t0 = time.monotonic()
    assert main(["run", STEP, *SHORT, "--quiet", "--out", str(tmp_path)]) == 2
    assert "not closed within 0.5 s" in capsys.readouterr().err
    assert time.monotonic() - t0 < 60 and list(tmp_path.iterdir()) == []


def _mount_tmpfs(where: Path, size: str) -> bool:
    where.mkdir()
    try:
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs",
                               str(where)], capture_output=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0


@pytest.mark.parametrize("explicit_out", [False, True])
def test_a_real_full_disk_on_a_small_tmpfs(tmp_path, explicit_out):
    mnt = tmp_path / "small"
    if not _mount_tmpfs(mnt, "200k"):
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        args = ["run", STEP, "--set", "duration_s=3"]  # its recording is ~0.5 MB
        proc = subprocess.run([sys.executable, "-m", "fwa_mj.cli", *args,
                               *(["--out", str(mnt)] if explicit_out else [])],
                              cwd=mnt, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr
        ours = [line for line in proc.stderr.splitlines() if line.startswith("fwa-mj:")]
        assert len(ours) == 1 and f"{STEM}.rrd: cannot write: No space left on device (the " \
            f"disk is full)" in ours[0], proc.stderr  # beside it: Rerun's own log lines
        left = [p for p in mnt.rglob("*") if p.is_file()]
        assert left == [], left
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True, timeout=30)


# ------------------------------------------------------------------------------ signals


_SWALLOWING_START_UP = textwrap.dedent("""
    import os, signal, sys
    from fwa_mj import _entry, scenario

    class Unraisable:  # the handler runs inside __del__: Python prints it as unraisable
        def __del__(self):
            os.kill(os.getpid(), signal.{sig})
            for _ in range(100000):  # the handler runs at a loop's back edge, in here
                pass

    def swallowed_by_c_code():
        if "{how}" == "unraisable":
            Unraisable()
        else:  # cleared without a word, as some C code does
            try:
                os.kill(os.getpid(), signal.{sig})
                for _ in range(100000):
                    pass
            except BaseException:
                pass

    real = scenario.load_scenario
    def load_scenario(*args, **kw):  # in start-up, before the flight's stop flag is set up
        swallowed_by_c_code()
        return real(*args, **kw)
    scenario.load_scenario = load_scenario
    sys.argv = ["fwa-mj", "run", {step!r}, "--set", "duration_s=600"]
    sys.exit(_entry.main())
""")


@pytest.mark.parametrize("how", ["unraisable", "cleared"])
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_a_signal_whose_keyboard_interrupt_c_code_swallowed_still_ends_the_command(
        tmp_path, sig, how):
    # what a fresh-clone CI run met: a SIGTERM in start-up printed a one-frame traceback and
    # the 600 s flight then ran to its end with exit 0 (fwa_mj/interrupts.py)
    code = _SWALLOWING_START_UP.format(sig=sig, how=how, step=STEP)
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 130, proc.stderr
    assert "Traceback" not in proc.stderr and "fwa-mj: interrupted" in proc.stderr
    runs = tmp_path / "runs"
    assert not runs.exists() or _visible(runs) == []  # stopped before its first period


@pytest.mark.parametrize("under_cli", [False, True])
def test_osqp_never_sees_a_ctrl_c_under_the_command_line(monkeypatch, under_cli):
    # OSQP swaps in its own SIGINT handler during a solve and reports a Ctrl-C only through
    # its status, so one landing after its last check was lost (a CI run's flight went on to
    # exit 0); under the command line the solve runs with SIGINT blocked, and only there
    import numpy as np
    import scipy.sparse as sp

    from fwa_mj import interrupts
    from fwa_mj.control.ladrc_mpc.mpc import _OsqpQp

    def mask() -> set[int]:
        return set(signal.pthread_sigmask(signal.SIG_BLOCK, set()))

    seen: list[set[int]] = []

    class Recorder:  # OSQP's solver object, recording the signal mask its solve runs under
        def __init__(self, inner: object) -> None:
            self.inner = inner

        def __getattr__(self, name: str) -> object:
            return getattr(self.inner, name)

        def solve(self, *args: object, **kw: object) -> object:
            seen.append(mask())
            return self.inner.solve(*args, **kw)  # type: ignore[attr-defined]

    eye = sp.identity(2, format="csc")
    qp = _OsqpQp(eye, np.zeros(2), eye, -np.ones(2), np.ones(2),
                 {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9})
    if qp._ext is not None:
        qp._ext = Recorder(qp._ext)
    else:
        qp.osqp = Recorder(qp.osqp)
    monkeypatch.setattr(interrupts, "_installed", under_cli)
    before = mask()
    status, _, _, x, _ = qp.solve(np.array([1.0, -4.0]), -np.ones(2), np.ones(2))
    assert np.allclose(x, [-1.0, 1.0], atol=1e-3)  # the solve itself is untouched
    assert (signal.SIGINT in seen[0]) is under_cli
    assert mask() == before


@pytest.mark.parametrize("delay_s", [0.4, 1.5, 4.0])
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_at_any_stage_is_exit_130_with_a_complete_set_or_none(tmp_path, delay_s, sig):
    # 600 s of flight (tens of seconds of wall time even on an idle machine): the signal
    # always lands before the run could end by itself
    proc = _cli("run", STEP, "--set", "duration_s=600", cwd=tmp_path)
    time.sleep(delay_s)  # imports, start-up or flight, depending on the load
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    runs = tmp_path / "runs"
    folders = _visible(runs)
    assert all(_complete(f) for f in folders) and len(folders) <= 1
    assert not runs.exists() or not [p for p in runs.iterdir() if p.name.startswith(".")]
    if folders:
        assert latest_folder(runs) == folders[0]


# ------------------------------------------------------------------------------ folders


def test_run_folder_unit_behaviour(tmp_path):
    a, b = RunFolder(tmp_path, "x-y-z"), RunFolder(tmp_path, "x-y-z")
    assert a.stage != b.stage
    a.staged("f.json").write_text("1")
    b.staged("f.json").write_text("2")
    fa, fb = a.commit(), b.commit()
    assert fa != fb and (fa / "f.json").read_text() == "1" and latest_folder(tmp_path) == fb
    with pytest.raises(OutputError, match="leaves the output folder"):
        RunFolder(tmp_path, "q").staged("../escape")
    with pytest.raises(OutputError, match="cannot name"):
        RunFolder(tmp_path, "../up")


def test_latest_falls_back_to_a_text_file_where_symlinks_fail(tmp_path, monkeypatch):
    def no_symlink(*_: object) -> None:
        raise OSError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(os, "symlink", no_symlink)
    f = RunFolder(tmp_path, "s-p-c")
    folder = f.commit()
    link = tmp_path / LATEST
    assert not link.is_symlink() and link.read_text() == folder.name + "\n"
    assert latest_folder(tmp_path) == folder


def test_inside_refuses_a_link_that_leaves_the_folder(tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "out" / "x.metrics.json").symlink_to(tmp_path / "elsewhere" / "x")
    with pytest.raises(OutputError, match="leaves"):
        inside(tmp_path / "out", "x.metrics.json")
    assert inside(tmp_path / "out", "y.json") == tmp_path / "out" / "y.json"


def test_compare_without_out_writes_one_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["compare", STEP, "--set", "duration_s=2.5", "--plants", "reduced",
                 "--no-record", "--quiet"]) == 0
    runs = tmp_path / "runs"
    [folder] = _visible(runs)
    assert folder.name.startswith("paper_altitude_step-compare-")
    names = {p.name for p in folder.iterdir()}
    assert {"paper_altitude_step.compare.json", "paper_altitude_step.compare.md",
            f"{STEM}.metrics.json", "paper_altitude_step-reduced-pid.metrics.json"} <= names
    table = json.loads((folder / "paper_altitude_step.compare.json").read_text())
    assert all(Path(r["runs"][0]["metrics_file"]).exists() for r in table["rows"])
    assert latest_folder(runs) == folder
    assert main(["compare", STEP, "--set", "duration_s=2.5", "--plants", "reduced",
                 "--no-record", "--quiet"]) == 0  # again: a second folder, no clash
    assert len(_visible(runs)) == 2


def _tiny_sweep(tmp_path: Path) -> Path:
    f = tmp_path / "tiny.yaml"
    f.write_text(f"name: tiny\nscenario: {STEP}\nsamples: 3\nduration_s: 2.5\nparameters:\n"
                 f"  - {{kind: uniform, key: plant.mass_scale, low: 0.9, high: 1.1}}\n")
    return f


def test_sweep_without_out_has_its_folder_and_resume_finds_it(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    f = _tiny_sweep(tmp_path)
    runs = tmp_path / "runs"
    from fwa_mj.sweep import load_sweep, run_sweep
    from fwa_mj.sweep.execute import new_sweep_folder, newest_sweep_folder

    folder = new_sweep_folder(runs, "tiny")  # an interrupted sweep: two of three rows
    landed: list[int] = []
    part = run_sweep(load_sweep(f), folder, workers=1, stop=lambda: len(landed) >= 2,
                     progress=lambda done, *_: landed.append(done))
    assert not part.complete and newest_sweep_folder(runs, "tiny") == folder
    assert latest_folder(runs) is None  # not complete: runs/latest does not point at it
    assert main(["sweep", str(f), "--resume", "--workers", "1", "--quiet"]) == 0
    assert (folder / "tiny.summary.json").exists() and latest_folder(runs) == folder
    assert main(["sweep", str(f), "--workers", "1", "--quiet"]) == 0  # a new folder
    second = newest_sweep_folder(runs, "tiny")
    assert second != folder and latest_folder(runs) == second
    rows = [(folder / "tiny.csv").read_text(), (second / "tiny.csv").read_text()]
    assert rows[0].splitlines()[0] == rows[1].splitlines()[0]


def test_resume_without_out_and_without_a_folder_is_bad_input(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", str(_tiny_sweep(tmp_path)), "--resume", "--quiet"]) == 2
    assert "no folder of sweep tiny to resume" in capsys.readouterr().err


def test_a_stage_without_a_commit_marker_is_removed_and_the_old_set_kept(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    common = ["run", STEP, *SHORT, "--out", str(out), "--quiet", "--no-record"]
    assert main(common) == 0
    old = _seeds(out)
    stage = out / ".fwa-mj-stage-killed"  # a run killed while it wrote its set
    stage.mkdir()
    (stage / SET[3]).write_text('{"seed": 99}')
    assert main([*common, "--seed", "5"]) == 2  # results exist: refused, after the clean-up
    err = capsys.readouterr().err
    assert f"removed {stage}" in err and "--force" in err
    assert not stage.exists() and _seeds(out) == old


def test_realtime_factor_counts_the_controller_build(tmp_path, monkeypatch):
    # the command builds the controller before simulate() (a custom one's failure is bad
    # input); README "Speed" says realtime_factor's wall time includes that build. A build
    # that sleeps 0.5 s must show in wall_s: a lower bound, which no load can break
    from fwa_mj import jobs
    from fwa_mj.scenario import load_scenario

    real = jobs.make_controller

    def slow_build(sc):
        time.sleep(0.5)
        return real(sc)

    monkeypatch.setattr(jobs, "make_controller", slow_build)
    sc = load_scenario(STEP, {"duration_s": 0.2, "evaluation_start_s": 0})
    res, metrics, _ = jobs.fly_and_write(sc, tmp_path, scenario_path=None, inputs=[],
                                         record=False)
    assert res.wall_s >= 0.5
    assert metrics["realtime_factor"] == pytest.approx(res.t_end_s / res.wall_s)
