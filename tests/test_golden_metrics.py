"""Golden metrics: every shipped scenario on both plants flies to exactly the metrics stored in
tests/data/golden_metrics.json (today's numbers, to the last digit), so a refactor of the
internals can show it changes nothing. Only the public API (load_scenario, simulate,
compute_metrics) is used; the keys that depend on the wall clock are left out (the table's
`excluded_keys`).

To regenerate after an intended change, run `python tools/golden_metrics.py --update` (or
`--update --only SUBSTRING` for some cases) and say in the commit why the numbers changed.

Exactly on the platform the table was made on (its "platform" entry); on another, within
tests/golden.py's CROSS_PLATFORM_RTOL, and without the cases the table records as
platform-sensitive (docs/testing.md, "The golden table across machines").
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from golden import (
    CROSS_PLATFORM_RTOL,
    case_keys,
    compare,
    compare_across_platforms,
    fly_case,
    platform_fingerprint,
    strip,
)

ROOT = Path(__file__).resolve().parent.parent
TABLE = json.loads((ROOT / "tests" / "data" / "golden_metrics.json").read_text())
#: exact comparison only on the table's own platform
SAME_PLATFORM = TABLE.get("platform") == platform_fingerprint()


def test_table_covers_every_shipped_scenario():
    assert sorted(TABLE["cases"]) == sorted(case_keys(ROOT)), (
        "the shipped scenarios changed: run `python tools/golden_metrics.py --update`")


@pytest.mark.slow
@pytest.mark.parametrize("key", list(TABLE["cases"]), ids=list(TABLE["cases"]))
def test_metrics_match_golden_table(key):
    if SAME_PLATFORM:
        actual = strip(fly_case(ROOT, key), TABLE["excluded_keys"])
        diffs = compare(TABLE["cases"][key], actual)
        assert diffs == [], f"{key} differs from the golden table:\n" + "\n".join(diffs)
        return
    moved = TABLE.get("platform_sensitive", {}).get(key)
    if moved is not None:
        pytest.skip(f"{key} is platform-sensitive (between two platforms its floats moved by "
                    f"up to {moved['max_relative']:g} relative, other leaves: "
                    f"{', '.join(moved['other']) or 'none'}): compared exactly on the "
                    f"table's platform only")
    actual = strip(fly_case(ROOT, key), TABLE["excluded_keys"])
    diffs = compare_across_platforms(TABLE["cases"][key], actual)
    assert diffs == [], (f"{key} differs from the golden table (another platform than the "
                         f"table's: within {CROSS_PLATFORM_RTOL:g} relative):\n"
                         + "\n".join(diffs))
