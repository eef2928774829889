"""The recording written by the forked helper (fwa_mj/recording_helper.py): the same
recording as an in-process write, the write handed back when the helper is gone, its errors
raised as the in-process write raises them, and no helper outliving its parent.

The helper forks only a process that has not imported rerun, and this module's process has
(to read recordings back), so each case forks in a fresh interpreter."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from tests.test_record import EXPECTED_ENTITIES, SCENARIO, Readback, _verify

REPO = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork on this platform")

FLY = f"""
import json, os, signal, sys
from pathlib import Path
from fwa_mj.metrics import compute_metrics
from fwa_mj import recording_helper as forked
from fwa_mj.scenario import scenario_from_dict
from fwa_mj.sim import simulate
helper = forked.start()
assert helper is not None, "the helper did not fork"
res = simulate(scenario_from_dict({SCENARIO!r}, "rec_test.yaml"))
metrics = compute_metrics(res)
assert "rerun" not in sys.modules, "the parent imported rerun"
"""


def _child(script: str, tmp_path: Path, env: dict[str, str] | None = None
           ) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], cwd=REPO,
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, **(env or {})})
    return proc


def _same_recording(a: Path, b: Path) -> None:
    ra, rb = Readback(a), Readback(b)
    assert ra.entities == rb.entities
    assert ra.rows.equals(rb.rows)
    assert ra.static.equals(rb.static)
    assert ra.range_ns == rb.range_ns


def test_the_helper_writes_the_recording_an_in_process_write_does(tmp_path: Path) -> None:
    path, ref = tmp_path / "helper.rrd", tmp_path / "in_process.rrd"
    proc = _child(FLY + f"""
out = helper.write(res, metrics, {str(path)!r})
rerun_here = "rerun" in sys.modules
from fwa_mj.record import write_recording
write_recording(res, metrics, {str(ref)!r})  # the same run, written here
print(json.dumps({{"out": str(out), "rerun_here": rerun_here}}))
""", tmp_path)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    # written by the child: the parent had not imported the recording stack
    assert got == {"out": str(path), "rerun_here": False}
    assert not path.with_name(path.name + ".partial").exists()
    assert _verify(path).returncode == 0
    _same_recording(ref, path)


def test_a_helper_that_died_hands_the_write_back(tmp_path: Path) -> None:
    path = tmp_path / "back.rrd"
    proc = _child(FLY + f"""
os.kill(helper.pid, signal.SIGKILL)
helper.write(res, metrics, {str(path)!r})
print("rerun_here", "rerun" in sys.modules)
""", tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[-1] == "True"  # written in the parent, as before the helper
    assert _verify(path).returncode == 0
    assert Readback(path).entities >= EXPECTED_ENTITIES


def test_the_helpers_errors_are_the_in_process_writes(tmp_path: Path) -> None:
    """Rerun switched off by its environment variable: the OutputError naming the file that
    an in-process write raises (the CLI's exit 2), and no file."""
    path = tmp_path / "off.rrd"
    proc = _child(FLY + f"""
from fwa_mj.outputs import OutputError
try:
    helper.write(res, metrics, {str(path)!r})
except OutputError as exc:
    print("OutputError", exc)
""", tmp_path, env={"RERUN": "off"})
    assert proc.returncode == 0, proc.stderr
    assert f"OutputError {path}: Rerun logging is disabled" in proc.stdout
    assert not path.exists() and not path.with_name(path.name + ".partial").exists()


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_the_helper_does_not_outlive_a_killed_parent(tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-c", textwrap.dedent("""
        import os, signal
        from fwa_mj import recording_helper as forked
        helper = forked.start()
        print(helper.pid, flush=True)
        signal.pause()
    """)], cwd=REPO, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    pid = int(proc.stdout.readline())
    assert _alive(pid)
    os.kill(pid, signal.SIGINT)  # the helper ignores it: Ctrl-C is its parent's
    os.kill(pid, signal.SIGTERM)
    time.sleep(0.5)
    assert _alive(pid)
    proc.kill()
    proc.wait(timeout=30)
    deadline = time.monotonic() + 10
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(pid)


_LOCKS_IN_HELPER = textwrap.dedent("""
    import os, sys, time
    from pathlib import Path
    from fwa_mj import recording_helper
    from fwa_mj.outputs import DirLock

    lock = DirLock(Path(sys.argv[1])).acquire()
    helper = recording_helper.start()
    assert helper is not None, "the helper did not fork"
    target = os.path.realpath(lock.path)

    def held_by_helper():
        fds = Path(f"/proc/{helper.pid}/fd")
        return [p for p in fds.iterdir() if os.path.realpath(p) == target]

    deadline = time.monotonic() + 10
    while held_by_helper() and time.monotonic() < deadline:
        time.sleep(0.01)
    print(len(held_by_helper()))
    helper.end()
""")


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc (Linux)")
def test_the_helper_holds_no_copy_of_its_parents_locks(tmp_path: Path) -> None:
    # a flock belongs to the open file, which a fork shares: a helper holding a copy kept a
    # killed run's stage locked, and the next run could not clean it up (a fresh-clone CI
    # run of test_runs.py's kill test met it); the helper closes its copies
    proc = subprocess.run([sys.executable, "-c", _LOCKS_IN_HELPER, str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "0"


_RUN_FORKS_FIRST = textwrap.dedent("""
    import json, os, sys
    from fwa_mj import recording_helper, scenario
    events = []
    _start, _load = recording_helper.start, scenario.load_scenario

    def start():
        helper = _start()
        events.append(["start", helper is not None,
                       sorted(m for m in ("numba", "scipy.linalg", "osqp") if m in sys.modules)])
        return helper

    def load(*args, **kwargs):
        events.append(["load"])
        return _load(*args, **kwargs)

    recording_helper.start, scenario.load_scenario = start, load
    from fwa_mj.cli import main
    code = main(["run", sys.argv[1], "--out", sys.argv[2], "--force", "--quiet"])
    try:
        os.waitpid(-1, os.WNOHANG)
        children = "some"
    except ChildProcessError:
        children = "none"
    print(json.dumps({"code": code, "events": events, "rerun_here": "rerun" in sys.modules,
                      "children": children}))
""")


def _run_forks_first(scenario: Path, out: Path) -> dict[str, object]:
    proc = subprocess.run([sys.executable, "-c", _RUN_FORKS_FIRST, str(scenario), str(out)],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    got: dict[str, object] = json.loads(proc.stdout.strip().splitlines()[-1])
    got["stderr"] = proc.stderr
    return got


def test_fwa_mj_run_forks_the_helper_before_its_start_up(tmp_path: Path) -> None:
    """`fwa-mj run` forks the helper before it reads the scenario and before numba, scipy
    and OSQP are imported (the child's imports overlap the whole start-up, not only the
    flight), and the recording is still the child's, complete."""
    import yaml

    scenario = tmp_path / "rec_test.yaml"
    scenario.write_text(yaml.safe_dump(SCENARIO))
    got = _run_forks_first(scenario, tmp_path)
    assert got["code"] == 0, got["stderr"]
    assert got["events"] == [["start", True, []], ["load"]]
    assert got["rerun_here"] is False  # written by the helper
    assert got["children"] == "none"  # and the helper waited for
    (rrd,) = tmp_path.glob("*.rrd")
    assert _verify(rrd).returncode == 0
    assert Readback(rrd).entities >= EXPECTED_ENTITIES


def test_bad_input_ends_the_early_helper(tmp_path: Path) -> None:
    """A scenario refused after the fork: the same refusal as with no helper, nothing
    written, and no helper left behind."""
    import yaml

    scenario = tmp_path / "bad.yaml"
    scenario.write_text(yaml.safe_dump({**SCENARIO, "duration_s": -1.0}))
    (tmp_path / "out").mkdir()
    got = _run_forks_first(scenario, tmp_path / "out")
    assert got["code"] == 2
    assert got["events"][0][:2] == ["start", True]
    assert got["children"] == "none"
    assert list((tmp_path / "out").iterdir()) == []
    plain = subprocess.run([sys.executable, "-m", "fwa_mj.cli", "run", str(scenario),
                            "--out", str(tmp_path / "out"), "--no-record"],
                           cwd=REPO, capture_output=True, text=True, timeout=300)
    assert plain.returncode == 2
    assert "duration_s" in plain.stderr and plain.stderr in str(got["stderr"])


def test_the_helper_reads_back_no_module_it_has_not_imported(tmp_path: Path) -> None:
    """A run's pickle naming a module the parent imported after the fork (a custom
    controller's): refused, never imported in the helper (the parent then writes the
    recording); the rig's own modules are read back as before."""
    import pickle

    from fwa_mj import recording_helper as forked

    marker = tmp_path / "imported.txt"
    (tmp_path / "user_mod_for_helper.py").write_text(textwrap.dedent(f"""
        with open({str(marker)!r}, "a") as f:
            f.write("imported\\n")

        class Thing:
            pass
    """))
    sys.path.insert(0, str(tmp_path))
    try:
        import user_mod_for_helper  # type: ignore[import-not-found]

        blob = pickle.dumps(user_mod_for_helper.Thing())
        del sys.modules["user_mod_for_helper"]
        with pytest.raises(pickle.UnpicklingError, match="user_mod_for_helper"):
            forked._loads(blob)
        assert marker.read_text() == "imported\n"  # once: the parent's import only
        assert "user_mod_for_helper" not in sys.modules
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("user_mod_for_helper", None)
    from fwa_mj.sim import ExitStatus

    assert forked._loads(pickle.dumps([ExitStatus.COMPLETED, Path("x")])) == \
        [ExitStatus.COMPLETED, Path("x")]


_READ_BACK = textwrap.dedent("""
    import json, sys
    from pathlib import Path
    from fwa_mj import recording_helper
    recording_helper._preload()
    before = set(sys.modules)
    res, metrics, path, kwargs = recording_helper._loads(Path(sys.argv[1]).read_bytes())
    print(json.dumps({"new": sorted(set(sys.modules) - before), "numba": "numba" in sys.modules,
                      "n": res.n}))
""")


def test_the_helper_reads_a_run_back_with_what_it_preloaded(tmp_path: Path) -> None:
    """An early-forked helper (before the parent imported the components) reads the run
    back importing nothing more after the flight, and never numba: the estimators'
    settings are apart from their kernels (fwa_mj/estimators/settings.py)."""
    import pickle

    from fwa_mj.metrics import compute_metrics
    from fwa_mj.scenario import scenario_from_dict
    from fwa_mj.sim import simulate

    res = simulate(scenario_from_dict({**SCENARIO, "duration_s": 1.0,
                                       "evaluation_start_s": 0.2}, "rec_test.yaml"))
    blob = tmp_path / "run.pickle"
    blob.write_bytes(pickle.dumps((res, compute_metrics(res), tmp_path / "x.rrd", {}),
                                  protocol=pickle.HIGHEST_PROTOCOL))
    proc = subprocess.run([sys.executable, "-c", _READ_BACK, str(blob)], cwd=REPO,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got == {"new": [], "numba": False, "n": res.n}
