"""The command line as a user meets it: help, version, trim, manifests, signals."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from procs import PROGRESS, wait_for

from fwa_mj import __version__
from fwa_mj.cli import main

ROOT = Path(__file__).resolve().parent.parent
SCEN = ROOT / "scenarios"
TIMING = {"wall_s", "realtime_factor", "median_solve_us", "p99_solve_us"}


def _strip(m):
    if isinstance(m, dict):
        return {k: _strip(v) for k, v in m.items() if k not in TIMING}
    return m


def test_version_and_help_on_every_command(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and __version__ in capsys.readouterr().out
    for cmd in ("run", "validate", "trim", "view", "compare", "sweep"):
        with pytest.raises(SystemExit) as e:
            main([cmd, "--help"])
        assert e.value.code == 0
        assert "usage: fwa-mj " + cmd in capsys.readouterr().out


def test_no_command_prints_help_and_exits_2(capsys):
    assert main([]) == 2
    assert "usage" in capsys.readouterr().out


def test_trim_reports_hover_and_level_flight(capsys):
    assert main(["trim", str(SCEN / "mujoco_spiral.yaml")]) == 0
    out = capsys.readouterr().out
    assert "hover" in out and "level" in out and "actuators must give" in out


def test_view_of_a_missing_file_is_bad_input(tmp_path, capsys):
    assert main(["view", str(tmp_path / "nope.rrd")]) == 2


def test_from_manifest_reflies_identical_metrics(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    args = ["run", str(SCEN / "paper_spiral_noise.yaml"), "--out", str(out), "--no-record",
            "--quiet", "--seed", "7"]
    assert main(args) == 0
    stem = "paper_spiral_noise-reduced-ladrc_mpc"
    first = json.loads((out / f"{stem}.metrics.json").read_text())
    manifest = json.loads((out / f"{stem}.manifest.json").read_text())
    assert manifest["seed"] == 7 and manifest["versions"]["numpy"]
    assert manifest["scenario_resolved"]["noise"]["position_sigma_m"] == [0.5, 0.5, 0.5]
    again = tmp_path / "again"
    again.mkdir()
    assert main(["run", "--from-manifest", str(out / f"{stem}.manifest.json"), "--out",
                 str(again), "--no-record", "--quiet"]) == 0
    second = json.loads((again / f"{stem}.metrics.json").read_text())
    assert _strip(first) == _strip(second)


def test_mujoco_plant_run_from_the_cli(tmp_path, capsys):
    code = main(["run", str(SCEN / "paper_spiral_disturbed.yaml"), "--plant", "mujoco",
                 "--out", str(tmp_path), "--no-record"])
    m = json.loads((tmp_path / "paper_spiral_disturbed-mujoco-ladrc_mpc.metrics.json")
                   .read_text())
    assert code == 0 and m["status"] == "completed" and m["plant"] == "mujoco"
    assert m["wingbeat"]["position_amplitude_m"]["z"] > 1e-3  # the wings really shake it
    assert m["position_rmse_m"]["norm"] < 0.1


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_mid_run_writes_interrupted_metrics_and_recording(tmp_path, sig):
    out = tmp_path / "o"
    out.mkdir()
    long_run = tmp_path / "long.yaml"  # 120 s on the MuJoCo plant: still flying at the signal
    long_run.write_text((SCEN / "mujoco_spiral.yaml").read_text().replace(
        "duration_s: 30.0", "duration_s: 120.0").replace("name: mujoco_spiral", "name: long"))
    proc = subprocess.Popen(
        [sys.executable, "-m", "fwa_mj.cli", "run", str(long_run), "--out", str(out)],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        env=PROGRESS)
    err = wait_for(proc, b"simulated", timeout_s=300)  # the flight's progress line: flying
    time.sleep(1.0)
    assert proc.poll() is None, err
    proc.send_signal(sig)
    proc.wait(timeout=300)
    assert proc.returncode == 130, bytes(err)
    stem = out / "long-mujoco-ladrc_mpc"
    m = json.loads(stem.with_suffix(".metrics.json").read_text())
    assert m["status"] == "interrupted" and 0 < m["t_end_s"] < 120
    assert stem.with_suffix(".manifest.json").exists()
    rrd = stem.with_suffix(".rrd")
    assert rrd.exists() and not list(out.glob("*.partial"))
    from fwa_mj.record import rerun_command

    ok = subprocess.run([*rerun_command(), "rrd", "verify", str(rrd)], capture_output=True,
                        text=True)
    assert ok.returncode == 0, ok.stderr
