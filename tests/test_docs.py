"""Docs that must match the code: the generated reference pages, the README's results table,
the README's length and words, and the README's commands."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from toolmod import load_tool

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
#: the pages a user reads for reference, where history has no place
REFERENCE_PAGES = ("README.md", "docs/reference/scenario.md", "docs/reference/metrics.md",
                   "docs/reference/cli.md", "docs/reference/api.md")


@pytest.mark.parametrize("tool", ["scenario_reference", "metrics_reference", "cli_reference",
                                  "results_table"])
def test_generated_page_is_up_to_date(tool: str) -> None:
    out = subprocess.run([sys.executable, str(ROOT / "tools" / f"{tool}.py"), "--check"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def _leaves(node: object, path: str = "") -> list[str]:
    if isinstance(node, dict) and node:
        return [leaf for k, v in node.items() for leaf in _leaves(v, f"{path}.{k}" if path
                                                               else k)]
    return [path]


def test_every_metrics_key_a_shipped_scenario_writes_is_documented() -> None:
    tool = load_tool("metrics_reference")
    documented = [d.key for _, d in tool.entries()]
    golden = json.loads((ROOT / "tests" / "data" / "golden_metrics.json").read_text())
    keys = set(golden["excluded_keys"])  # wall-clock keys: in every metrics.json, not stored
    for case in golden["cases"].values():
        keys.update(_leaves(case))
    missing = sorted(k for k in keys if not tool.covered(k, documented))
    assert not missing, f"undocumented metrics keys (add a MetricDoc): {missing}"
    stale = [k for k in documented if not any(k == x or x.startswith(k + ".") for x in keys)]
    assert not stale, f"documented keys no shipped scenario writes: {stale}"


def test_readme_is_a_users_guide() -> None:
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 300
    for page in REFERENCE_PAGES:
        body = (ROOT / page).read_text(encoding="utf-8").lower()
        assert "session" not in body, f"{page} reads as a diary: history is CHANGELOG.md's"


def test_readme_links_resolve() -> None:
    text = README.read_text(encoding="utf-8")
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if "://" in target:
            continue
        assert (ROOT / target).exists(), f"README links to {target}, which is not there"


def test_ci_runs_exactly_the_readme_test_command():
    readme = README.read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    blocks = re.findall(r"```(?:bash|sh)?\n(.*?)```", readme, flags=re.S)
    assert blocks, "README has no command block"
    first = blocks[0]
    assert "fwa-mj run" in first  # the first block installs and runs the headline scenario
    test_cmd = [ln for ln in first.splitlines() if "pytest" in ln]
    assert test_cmd, "the README's opening block shows no test command"
    cmd = test_cmd[0].split("#")[0].split("&&")[-1].strip()  # drop the trailing comment
    assert cmd in ci.splitlines(), f"{cmd!r} is not a line of .ci/run"
