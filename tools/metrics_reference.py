#!/usr/bin/env python3
"""Write docs/reference/metrics.md, every metrics.json key, from the declarations in the code:
fwa_mj/metrics.py's METRICS_DOC for the core and each registered component's metrics_doc
(fwa_mj/registry.py MetricDoc) for what its metrics hook adds.

    python tools/metrics_reference.py          # rewrite the page
    python tools/metrics_reference.py --check  # exit 1 if it is out of date (a test uses it)

tests/test_docs.py also checks that every key of every shipped scenario's golden metrics
(tests/data/golden_metrics.json) is covered by an entry here.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/_generated.py
from _generated import ROOT, cell, page_main  # noqa: E402

from fwa_mj import registry  # noqa: E402
from fwa_mj.metrics import METRICS_DOC  # noqa: E402
from fwa_mj.registry import MetricDoc  # noqa: E402

TARGET = ROOT / "docs" / "reference" / "metrics.md"

HEADER = """# Metrics keys

Every run writes `<scenario>-<plant>-<controller>.metrics.json`: one JSON object, SI units
(attitude in radians; `_deg` keys in degrees), every number finite or null (a metric that
cannot be computed is null, never NaN). Keys written by a component are present in every run
(null where that component did not fly), so sweeps and comparisons have one set of columns.
"(window)" means over the periods from `evaluation_start_s` (2 s by default) to the end. A
key covers the keys below it: `position_rmse_m` is `{x, y, z, norm}`.
"""


def entries() -> list[tuple[str, MetricDoc]]:
    """(who writes it, entry) of every documented key: the core, then the components."""
    out: list[tuple[str, MetricDoc]] = [("core", d) for d in METRICS_DOC]
    slots: Iterable[tuple[str, Iterable[registry.PlantComponent | registry.ControllerComponent
                                         | registry.EstimatorComponent]]] = (
        ("plant", registry.PLANTS), ("controller", registry.CONTROLLERS),
        ("estimator", registry.ESTIMATORS))
    seen: set[str] = {d.key for d in METRICS_DOC}
    for slot, components in slots:
        for c in components:
            for d in c.metrics_doc:
                if d.key not in seen:  # a key two components write (eso) is listed once
                    seen.add(d.key)
                    out.append((f"{slot} `{c.name}`", d))
                else:
                    out = [(f"{w}, `{c.name}`" if e.key == d.key and w != "core" else w, e)
                           for w, e in out]
    return out


def covered(key: str, documented: Iterable[str]) -> bool:
    """Whether a dotted leaf key is documented (itself or a key above it)."""
    parts = key.split(".")
    prefixes = {".".join(parts[:i]) for i in range(1, len(parts) + 1)}
    return bool(prefixes & set(documented))


def render() -> str:
    lines = [HEADER, "| key | unit | meaning | written by |", "|---|---|---|---|"]
    for who, d in entries():
        lines.append(f"| `{d.key}` | {cell(d.unit)} | {cell(d.doc)} | {who} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(page_main(TARGET, render, "tools/metrics_reference.py"))
