"""The package's layers, read from the source (ast), not by importing.

The command line is the top layer (#24 item 4): no module of fwa_mj outside fwa_mj/cli/
imports fwa_mj.cli. The one module above it is fwa_mj/_entry.py, the `fwa-mj` script, which
must stay outside the package so that its signal handling is installed before the CLI's imports
run. And no import circle anywhere in the package (#24 items 1 and 3): every import counts,
one inside a function too (a lazy import is still a dependency), except those under
``if TYPE_CHECKING:``, which never run."""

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


# ----------------------------------------------------------------------------- no circles


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or \
        (isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def imported_modules(source: str, module: str, known: set[str], *,
                     is_package: bool = False) -> set[str]:
    """The modules of `known` that `source` (the module `module`) imports: plain and from
    imports (relative too; ``from pkg import mod`` names pkg.mod when that is a module),
    anywhere but under ``if TYPE_CHECKING:``, and importlib.import_module / __import__ with a
    literal name."""
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for other in child.orelse:
                    visit_node(other)
                continue
            visit_node(child)

    def visit_node(node: ast.AST) -> None:
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            target = _absolute(module, is_package, node.level, node.module)
            for a in node.names:
                sub = f"{target}.{a.name}"
                found.add(sub if sub in known else target)
        elif isinstance(node, ast.Call) and node.args and \
                isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
            func = node.func
            called = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if called in ("import_module", "__import__"):
                found.add(node.args[0].value)
        visit(node)

    visit(ast.parse(source))
    return {m for m in found if m in known and m != module}


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles of `graph` (module: modules it imports): its strongly connected
    components of more than one module (Tarjan's algorithm, iterative), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def package_graph() -> dict[str, set[str]]:
    paths = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
    known = set(paths)
    return {name: imported_modules(p.read_text(), name, known,
                                   is_package=p.name == "__init__.py")
            for name, p in paths.items()}


def test_no_import_circle_anywhere_in_the_package() -> None:
    graph = package_graph()
    assert len(graph) > 50 and "fwa_mj.plants.mujoco.plant" in graph
    assert "fwa_mj.plants.mujoco.stepping.stepper" in graph["fwa_mj.plants.mujoco.plant"]
    found = circles(graph)
    assert found == [], "import circles:\n" + "\n".join(" <-> ".join(c) for c in found)


def test_a_circle_is_seen_through_lazy_and_relative_imports_and_not_type_checking() -> None:
    known = {"fwa_mj.a", "fwa_mj.b", "fwa_mj.c", "fwa_mj.pkg", "fwa_mj.pkg.mod"}
    src = {
        "fwa_mj.a": "from fwa_mj import b\n",
        "fwa_mj.b": "def f():\n    from .c import x\n",
        "fwa_mj.c": "import importlib\nimportlib.import_module('fwa_mj.a')\n",
        "fwa_mj.pkg": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                      "    from fwa_mj.pkg.mod import T\n",
        "fwa_mj.pkg.mod": "from .. import pkg\n",
    }
    graph = {m: imported_modules(s, m, known, is_package=m == "fwa_mj.pkg")
             for m, s in src.items()}
    assert graph["fwa_mj.a"] == {"fwa_mj.b"} and graph["fwa_mj.b"] == {"fwa_mj.c"}
    assert graph["fwa_mj.pkg"] == set() and graph["fwa_mj.pkg.mod"] == {"fwa_mj.pkg"}
    assert circles(graph) == [["fwa_mj.a", "fwa_mj.b", "fwa_mj.c"]]
    graph["fwa_mj.pkg"] = {"fwa_mj.pkg.mod"}  # the same import outside TYPE_CHECKING
    assert circles(graph) == [["fwa_mj.a", "fwa_mj.b", "fwa_mj.c"],
                              ["fwa_mj.pkg", "fwa_mj.pkg.mod"]]
