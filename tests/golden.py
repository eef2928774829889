"""Flatten and compare metrics dicts exactly: the one implementation shared by
tests/test_golden_metrics.py and tools/golden_metrics.py.

Exact means exact: floats compare by their bits (float.hex), so 0.1 + 0.2 is not 0.3, -0.0 is
not 0.0 and NaN equals NaN; an int is not a float of the same value; strings and None compare
with ==. Nested dicts become "a.b" paths and lists "a[0]" paths; an empty dict or list is a
leaf of its own, so a section that empties out shows as a difference.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

__all__ = ["flatten", "compare", "same", "strip", "case_keys", "fly_case", "PLANTS"]

PLANTS = ("reduced", "mujoco")


def flatten(metrics: Any, prefix: str = "") -> dict[str, Any]:
    """{key path: leaf value} of a nested dict/list."""
    out: dict[str, Any] = {}
    if isinstance(metrics, dict) and metrics:
        for k, v in metrics.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(metrics, (list, tuple)) and metrics:
        for i, v in enumerate(metrics):
            out.update(flatten(v, f"{prefix}[{i}]"))
    else:
        out[prefix] = list(metrics) if isinstance(metrics, tuple) else metrics
    return out


def same(a: Any, b: Any) -> bool:
    """Exact equality of two leaves (see the module docstring)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return a.hex() == b.hex() or (math.isnan(a) and math.isnan(b))
    return bool(a == b)


def compare(expected: Any, actual: Any) -> list[str]:
    """One line per key path where `actual` differs from `expected` (empty: identical)."""
    e, a = flatten(expected), flatten(actual)
    diffs = []
    for path in sorted(e.keys() | a.keys()):
        if path not in a:
            diffs.append(f"{path}: missing (expected {e[path]!r})")
        elif path not in e:
            diffs.append(f"{path}: unexpected {a[path]!r}")
        elif not same(e[path], a[path]):
            diffs.append(f"{path}: expected {e[path]!r}, got {a[path]!r}")
    return diffs


def strip(metrics: dict[str, Any], excluded: list[str]) -> dict[str, Any]:
    """A copy of `metrics` without the dotted key paths in `excluded` (a path whose parent is
    missing or null is skipped)."""
    out = _copy(metrics)
    for path in excluded:
        *parents, last = path.split(".")
        node: Any = out
        for k in parents:
            node = node.get(k) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(last, None)
    return out


def _copy(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _copy(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_copy(v) for v in x]
    return x


def case_keys(root: Path) -> list[str]:
    """The case keys, "<scenario path relative to root>|<plant>", of every shipped scenario
    (scenarios/*.yaml and scenarios/faults/*.yaml, not the sweeps) on every plant."""
    paths = sorted((root / "scenarios").glob("*.yaml")) + sorted(
        (root / "scenarios" / "faults").glob("*.yaml"))
    return [f"{p.relative_to(root).as_posix()}|{plant}" for p in paths for plant in PLANTS]


def fly_case(root: Path, key: str) -> dict[str, Any]:
    """The full metrics dict of one case, through the public API only."""
    from fwa_mj import compute_metrics, load_scenario, simulate

    rel, plant = key.rsplit("|", 1)
    sc = load_scenario(root / rel, {"plant.kind": plant})
    return compute_metrics(simulate(sc))
