"""Every shipped scenario, on every plant the loader accepts it on (tests/golden.py case_keys:
the autopilot's flapping scenarios fly the MuJoCo plant only), gives a recording `rerun rrd
verify` accepts, and metrics that parse as strict JSON (issue #4). Durations are cut to keep the
suite short."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from golden import case_keys

from fwa_mj import compute_metrics, load_scenario, simulate
from fwa_mj.record import rerun_command, write_recording

ROOT = Path(__file__).resolve().parent.parent
#: (scenario file, plant) of every shipped scenario on each plant that takes its controller's
#: output (a refused one is the loader's exit 2, tested in tests/test_command_path.py)
CASES = [(ROOT / rel, plant) for rel, plant, *controller in
         (key.split("|") for key in case_keys(ROOT)) if not controller]


@pytest.mark.parametrize(("path", "plant"), CASES,
                         ids=[f"{path.stem}-{plant}" for path, plant in CASES])
def test_recording_of_shipped_scenario_verifies(tmp_path, path, plant):
    sc = load_scenario(path, {"plant.kind": plant, "duration_s": 1.0,
                              "evaluation_start_s": 0.0})
    res = simulate(sc)
    metrics = compute_metrics(res)
    json.dumps(metrics, allow_nan=False)
    rrd = write_recording(res, metrics, tmp_path / "run.rrd")
    out = subprocess.run([*rerun_command(), "rrd", "verify", str(rrd)], capture_output=True,
                         text=True)
    assert out.returncode == 0, out.stderr
