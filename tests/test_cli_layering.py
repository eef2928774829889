"""The command line is the top layer (#24 item 4): no module of fwa_mj outside fwa_mj/cli/
imports fwa_mj.cli, read from the source (ast), not by importing. The one module above it is
fwa_mj/_entry.py, the `fwa-mj` script, which must stay outside the package so that its signal
handling is installed before the CLI's imports run."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import fwa_mj

PACKAGE = Path(fwa_mj.__file__).resolve().parent
CLI = "fwa_mj.cli"
#: modules allowed to import the CLI: the console script (pyproject.toml [project.scripts])
ABOVE_THE_CLI = {"fwa_mj._entry"}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _absolute(module: str, is_package: bool, level: int, name: str | None) -> str:
    """The absolute module a `from ... import` names (PEP 328 relative levels)."""
    if level == 0:
        return name or ""
    base = module.split(".")
    base = base[:len(base) - level + (1 if is_package else 0)]
    return ".".join(base + ([name] if name else []))


def _is_cli(name: str) -> bool:
    return name == CLI or name.startswith(CLI + ".")


def cli_imports(source: str, module: str, *, is_package: bool = False) -> list[str]:
    """Every import of fwa_mj.cli (or of a module in it) in `source`, as 'line: what'.
    Counts `import`, `from ... import` (relative too, and `from fwa_mj import cli`) and
    importlib.import_module / __import__ called with a literal name."""
    found = []
    for node in ast.walk(ast.parse(source)):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = _absolute(module, is_package, node.level, node.module)
            names = [target] + [f"{target}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Call) and node.args and \
                isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
            func = node.func
            called = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if called in ("import_module", "__import__"):
                names = [node.args[0].value]
        hits = [n for n in names if _is_cli(n)]
        if hits:
            found.append(f"{node.lineno}: {hits[0]}")
    return found


def test_no_module_below_the_cli_imports_it() -> None:
    modules = sorted(PACKAGE.rglob("*.py"))
    assert len(modules) > 50 and (PACKAGE / "cli" / "__init__.py") in modules
    offenders = []
    for path in modules:
        name = _module_name(path)
        if _is_cli(name) or name in ABOVE_THE_CLI:
            continue
        for hit in cli_imports(path.read_text(), name, is_package=path.name == "__init__.py"):
            offenders.append(f"{path.relative_to(PACKAGE.parent)}:{hit}")
    assert offenders == [], "modules below the command line import it:\n" + "\n".join(offenders)


def test_the_entry_script_is_the_one_module_above_the_cli() -> None:
    entry = PACKAGE / "_entry.py"
    hits = cli_imports(entry.read_text(), "fwa_mj._entry")
    assert [hit.split(": ", 1)[1] for hit in hits] == ["fwa_mj.cli"]


@pytest.mark.parametrize(("source", "module", "is_package"), [
    ("import fwa_mj.cli", "fwa_mj.report", False),
    ("import fwa_mj.cli.common as c", "fwa_mj.report", False),
    ("from fwa_mj.cli import main", "fwa_mj.report", False),
    ("from fwa_mj.cli.common import StopFlag", "fwa_mj.sweep.execute", False),
    ("from fwa_mj import cli", "fwa_mj.report", False),
    ("from . import cli", "fwa_mj.report", False),
    ("from .cli.run import run", "fwa_mj", True),
    ("from ...cli import main", "fwa_mj.plants.mujoco", True),
    ("from ....cli import common", "fwa_mj.plants.mujoco.analysis.trim", False),
    ("def f():\n    from fwa_mj.cli import summary_table\n", "fwa_mj.report", False),
    ("import importlib\nimportlib.import_module('fwa_mj.cli')", "fwa_mj.jobs", False),
    ("__import__('fwa_mj.cli.run')", "fwa_mj.jobs", False),
])
def test_every_way_of_importing_the_cli_is_seen(source: str, module: str,
                                                is_package: bool) -> None:
    assert cli_imports(source, module, is_package=is_package) != []


@pytest.mark.parametrize(("source", "module", "is_package"), [
    ("import fwa_mj.client", "fwa_mj.report", False),
    ("from fwa_mj import commands, columns", "fwa_mj.report", False),
    ("from . import cli_tools", "fwa_mj.report", False),
    ("from .plants import cli", "fwa_mj.report", False),  # fwa_mj.plants.cli, not the CLI
    ("from ..cli import main", "fwa_mj.plants.mujoco", True),  # fwa_mj.plants.cli too
    ("x = 'fwa_mj.cli'  # a string is not an import", "fwa_mj.report", False),
])
def test_what_is_not_the_cli_is_not_counted(source: str, module: str, is_package: bool) -> None:
    assert cli_imports(source, module, is_package=is_package) == []
