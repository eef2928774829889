"""Every shipped scenario, on both plants, gives a recording `rerun rrd verify` accepts, and
metrics that parse as strict JSON (issue #4). Durations are cut to keep the suite short."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from fwa_mj import compute_metrics, load_scenario, simulate
from fwa_mj.record import rerun_command, write_recording

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = sorted((ROOT / "scenarios").glob("*.yaml")) + sorted(
    (ROOT / "scenarios" / "faults").glob("*.yaml"))


@pytest.mark.parametrize("plant", ["reduced", "mujoco"])
@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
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
