"""Golden metrics: every shipped scenario on both plants flies to exactly the metrics stored in
tests/data/golden_metrics.json (today's numbers, to the last digit), so a refactor of the
internals can show it changes nothing. Only the public API (load_scenario, simulate,
compute_metrics) is used; the keys that depend on the wall clock are left out (the table's
`excluded_keys`).

To regenerate after an intended change, run `python tools/golden_metrics.py --update` (or
`--update --only SUBSTRING` for some cases) and say in the commit why the numbers changed.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from golden import case_keys, compare, fly_case, strip

ROOT = Path(__file__).resolve().parent.parent
TABLE = json.loads((ROOT / "tests" / "data" / "golden_metrics.json").read_text())


def test_table_covers_every_shipped_scenario():
    assert sorted(TABLE["cases"]) == sorted(case_keys(ROOT)), (
        "the shipped scenarios changed: run `python tools/golden_metrics.py --update`")


@pytest.mark.slow
@pytest.mark.parametrize("key", list(TABLE["cases"]), ids=list(TABLE["cases"]))
def test_metrics_match_golden_table(key):
    actual = strip(fly_case(ROOT, key), TABLE["excluded_keys"])
    diffs = compare(TABLE["cases"][key], actual)
    assert diffs == [], f"{key} differs from the golden table:\n" + "\n".join(diffs)
