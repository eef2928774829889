"""Golden metrics: every shipped scenario on both plants flies to the metrics stored in
tests/data/golden_metrics.json within the case's stated tolerance (tests/golden.py, "not bits":
#24 item 2), so a refactor of the internals can show it changes nothing that matters. Only the
public API (load_scenario, simulate, compute_metrics) is used; the keys that depend on the wall
clock are left out (the table's `excluded_keys`).

To regenerate after an intended change, run `python tools/golden_metrics.py --update` (or
`--update --only SUBSTRING` for some cases) and say in the commit why the numbers changed.
The tolerances: tests/golden.py's module doc and docs/testing.md, "The golden table across
machines".
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from golden import case_keys, compare_case, fly_case, platform_fingerprint, strip

ROOT = Path(__file__).resolve().parent.parent
TABLE = json.loads((ROOT / "tests" / "data" / "golden_metrics.json").read_text())
#: on the table's own platform (the cases without a bound across CPUs are compared there only)
SAME_PLATFORM = TABLE.get("platform") == platform_fingerprint()


def test_table_covers_every_shipped_scenario():
    assert sorted(TABLE["cases"]) == sorted(case_keys(ROOT)), (
        "the shipped scenarios changed: run `python tools/golden_metrics.py --update`")


@pytest.mark.slow
@pytest.mark.parametrize("key", list(TABLE["cases"]), ids=list(TABLE["cases"]))
def test_metrics_match_golden_table(key):
    actual = strip(fly_case(ROOT, key), TABLE["excluded_keys"])
    diffs, why = compare_case(TABLE, key, actual, SAME_PLATFORM)
    if diffs is None:
        pytest.skip(f"{key}: {why}")
    assert diffs == [], f"{key} differs from the golden table ({why}):\n" + "\n".join(diffs)
