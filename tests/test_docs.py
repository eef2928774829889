"""Docs that must match the code: the scenario reference and the README's commands."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_scenario_reference_is_up_to_date():
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "scenario_reference.py"),
                          "--check"], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_ci_runs_exactly_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    blocks = re.findall(r"```(?:bash|sh)?\n(.*?)```", readme, flags=re.S)
    assert blocks, "README has no command block"
    first = blocks[0]
    assert "fwa-mj run" in first  # the first block installs and runs the headline scenario
    test_cmd = [ln for ln in first.splitlines() if "pytest" in ln]
    assert test_cmd, "the README's opening block shows no test command"
    cmd = test_cmd[0].split("#")[0].split("&&")[-1].strip()  # drop the trailing comment
    assert cmd in ci.splitlines(), f"{cmd!r} is not a line of .ci/run"
