"""examples/gym_policy.py end to end: a policy cloned through the Gymnasium environment is
flown by `fwa-mj run` as a custom controller, and judged by the rig's metrics.

A zero or a wrong-signed policy falls or flies off (metres of error, or a diverged run);
the bound below is ten times what the cloned policy measured, not a tuned threshold.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from fwa_mj import cli

pytest.importorskip("gymnasium")

REPO = Path(__file__).resolve().parent.parent
EXAMPLE = REPO / "examples" / "gym_policy.py"
FLIES_M = 0.1  # position RMSE of a policy that tracks the 1 m helix at all


def test_the_example_fits_a_policy_and_validates_it_with_fwa_mj_run(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, str(EXAMPLE), "--out", str(tmp_path), "--episodes", "2",
         "--duration", "5", "--validate-duration", "4", "--plants", "reduced,mujoco"],
        capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    scenario = (tmp_path / "gym_policy.yaml").read_text()
    assert "kind: custom" in scenario and "gym_policy.py:PolicyController" in scenario
    for plant in ("reduced", "mujoco"):
        m = json.loads((tmp_path / f"gym_policy-{plant}-custom.metrics.json").read_text())
        assert m["status"] == "completed", m["reason"]
        assert m["position_rmse_m"]["norm"] < FLIES_M
        assert (tmp_path / f"gym_policy-{plant}-custom.rrd").is_file()


def test_the_shipped_fitted_policy_flies(tmp_path: Path) -> None:
    code = cli.main(["run", str(REPO / "examples" / "gym_policy.yaml"), "--out",
                     str(tmp_path), "--no-record", "--quiet", "--allow-code"])
    assert code == 0
    m = json.loads((tmp_path / "gym_policy-reduced-custom.metrics.json").read_text())
    assert m["position_rmse_m"]["norm"] < FLIES_M


def test_a_policy_of_the_wrong_shape_is_bad_input(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("reference: {kind: helix}\nduration_s: 1\nevaluation_start_s: 0.5\n"
                   f"controller: {{kind: custom, entry: '{EXAMPLE}:PolicyController', "
                   "params: {weights: [[1, 2, 3]]}}\n")
    out = subprocess.run([sys.executable, "-m", "fwa_mj.cli", "run", str(bad), "--out",
                          str(tmp_path), "--allow-code"], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 2
    assert "params.weights" in out.stderr and "Traceback" not in out.stderr
