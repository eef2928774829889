"""README's and the guides' commands: tools/check_tour.py finds them, every `fwa-mj` command in
them parses with the CLI's own parser (a renamed flag or subcommand fails here, before CI runs
the README's), the guides' commands all run on a short budget, and `view` exits clearly
without a display."""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from toolmod import load_tool

from fwa_mj.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent


def _tool():
    return load_tool("check_tour")


def _fwa_commands(line: str) -> list[list[str]]:
    """The argv (after `fwa-mj`) of each `fwa-mj ...` part of a bash line."""
    out = []
    for part in line.split("  #")[0].split("&&"):
        words = shlex.split(part, comments=True)
        if words and words[0] == "fwa-mj":
            out.append(words[1:])
    return out


def _pages() -> list[tuple[str, str]]:
    pages = [("README.md", (ROOT / "README.md").read_text())]
    pages += [(f"docs/guides/{p.name}", p.read_text())
              for p in sorted((ROOT / "docs" / "guides").glob("*.md"))]
    return pages


def test_every_fwa_mj_command_parses():
    tool = _tool()
    parser = build_parser()
    seen = set()
    for source, text in _pages():
        for step in tool.steps(text, source):
            if step.kind != "bash":
                continue
            for argv in _fwa_commands(step.text):
                seen.add(parser.parse_args(argv).command)
    assert {"run", "compare", "sweep", "trim", "validate", "view", "report", "list",
            "export"} <= seen


def test_quick_only_shortens_the_sweep_line(capsys, monkeypatch):
    tool = _tool()
    monkeypatch.setattr(sys, "argv", ["check_tour.py", "--list", "--quick"])
    assert tool.main() == 0
    listed = capsys.readouterr().out.splitlines()
    full = [s.label() for s in tool.steps((ROOT / "README.md").read_text(), "README.md")]
    assert len(listed) == len(full)
    for a, b in zip(listed, full, strict=True):
        if b.startswith("fwa-mj sweep"):
            assert tool.QUICK_SWEEP in a and a != b
        else:
            assert a == b


def test_a_guides_run_gets_the_short_budget_and_keeps_its_comment():
    tool = _tool()
    line = "fwa-mj run flapping_cruise        # level flight"
    assert tool.shortened(line, quick=False, guide=True) == (
        "fwa-mj run flapping_cruise" + tool.SHORT_BUDGET + "  # level flight")
    line = "mkdir -p o && fwa-mj compare x --out o"
    assert tool.shortened(line, quick=False, guide=True).endswith(tool.SHORT_BUDGET)
    assert tool.shortened(line, quick=False, guide=False) == line


def test_setup_line_is_the_readmes_first_command():
    tool = _tool()
    line = tool.setup_command((ROOT / "README.md").read_text())
    assert line.startswith("python3 -m venv .venv") and line.endswith("fwa-mj run")
    assert '".[fast,figures]"' in line  # what the README's report command needs


def test_the_readmes_controller_is_the_shipped_example():
    tool = _tool()
    blocks = [s.text for s in tool.steps((ROOT / "README.md").read_text(), "README.md")
              if s.kind == "python"]
    assert (ROOT / "examples" / "hover_pd.py").read_text() in blocks


def test_view_without_a_display_says_how_to_open_the_file(tmp_path: Path):
    rrd = tmp_path / "x.rrd"
    rrd.write_bytes(b"")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run([sys.executable, "-m", "fwa_mj.cli", "view", str(rrd)], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert _tool().NO_DISPLAY_TEXT in proc.stderr and f"rerun {rrd}" in proc.stderr


def test_a_command_documented_to_fail_must_end_with_its_code():
    tool = _tool()
    assert tool.expected_exit(tool.Step("bash", "fwa-mj run x  # it tumbles (exit 3)", "")) == 3
    assert tool.expected_exit(tool.Step("bash", "fwa-mj run x  # flies", "")) == 0


@pytest.mark.slow
@pytest.mark.parametrize("page", sorted(p.name for p in (ROOT / "docs" / "guides").glob("*.md")))
def test_every_guide_command_runs_on_a_short_budget(page: str):
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "check_tour.py"), "--guides",
                           "--page", page], capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
