"""The golden table's comparisons (tests/golden.py): each case within the tolerance its
measured cross-platform spread gives (never by bits), the cases without a bound compared on the
table's platform only, and the spread that marks a case platform-sensitive (docs/testing.md)."""

from __future__ import annotations

import math

from golden import (
    BOUNDED_SPREAD,
    CROSS_PLATFORM_RTOL,
    SPREAD_FACTOR,
    case_tolerance,
    compare,
    compare_across_platforms,
    compare_case,
    platform_fingerprint,
    spread,
)

BASE = {"a": 1.0, "b": {"c": 0.25, "n": 3, "s": "flap_left"}, "z": 0.0, "nan": math.nan}


def _with(**changes: object) -> dict[str, object]:
    out = {"a": BASE["a"], "b": dict(BASE["b"]), "z": BASE["z"], "nan": BASE["nan"]}
    for k, v in changes.items():
        if k in ("c", "n", "s"):
            out["b"][k] = v  # type: ignore[index]
        else:
            out[k] = v
    return out


def test_exact_compare_sees_the_last_bit_and_the_tolerant_one_does_not() -> None:
    nudged = _with(a=math.nextafter(1.0, 2.0))
    assert compare(BASE, nudged) != []
    assert compare_across_platforms(BASE, nudged) == []
    assert compare_across_platforms(BASE, _with(a=1.0 + 0.5 * CROSS_PLATFORM_RTOL)) == []
    assert compare_across_platforms(BASE, _with(a=1.0 + 2.0 * CROSS_PLATFORM_RTOL)) != []
    assert compare_across_platforms(BASE, _with(z=1e-13)) == []  # absolute near zero
    assert compare_across_platforms(BASE, _with(z=1e-9)) != []


def test_the_tolerant_compare_keeps_ints_strings_nans_and_keys_exact() -> None:
    assert compare_across_platforms(BASE, _with(n=4)) != []
    assert compare_across_platforms(BASE, _with(s="flap_right")) != []
    assert compare_across_platforms(BASE, _with(nan=0.0)) != []
    missing = _with()
    del missing["z"]
    assert compare_across_platforms(BASE, missing) == ["z: missing (expected 0.0)"]


def test_spread_is_the_largest_relative_move_and_the_other_leaves_that_moved() -> None:
    worst, other = spread(BASE, _with(a=1.001, c=0.25 * (1 + 1e-6), n=5))
    assert math.isclose(worst, 1e-3, rel_tol=1e-9) and other == ["b.n"]
    assert spread(BASE, _with()) == (0.0, [])
    assert spread(BASE, _with(z=1.0))[0] == math.inf


def test_the_fingerprint_names_the_cpu_and_the_numerical_packages() -> None:
    fp = platform_fingerprint()
    assert {"machine", "cpu", "python", "numpy", "mujoco", "numba", "numpy_simd"} <= fp.keys()
    assert fp == platform_fingerprint()  # the same in one process


TABLE = {"cases": {"calm": BASE, "gusty": BASE, "flapping": BASE},
         "platform_sensitive": {"gusty": {"max_relative": 2e-3, "other": ["b.n"]},
                                "flapping": {"max_relative": 1.9, "other": []}}}


def test_a_case_is_compared_within_its_measured_spread_never_by_bits() -> None:
    nudged = _with(a=math.nextafter(1.0, 2.0))
    for same_platform in (True, False):  # the tolerance is the case's, wherever it flies
        assert compare_case(TABLE, "calm", nudged, same_platform)[0] == []
        assert compare_case(TABLE, "calm", _with(a=1.0 + 2 * CROSS_PLATFORM_RTOL),
                            same_platform)[0] != []
        gusty = SPREAD_FACTOR * 2e-3
        assert case_tolerance(TABLE, "gusty", same_platform)[:2] == (gusty, ("b.n",))
        assert compare_case(TABLE, "gusty", _with(a=1.0 + 0.9 * gusty, n=7),
                            same_platform)[0] == []  # b.n moved with the spread: type only
        assert compare_case(TABLE, "gusty", _with(a=1.0 + 1.1 * gusty), same_platform)[0] != []
        assert compare_case(TABLE, "gusty", _with(n=7.0), same_platform)[0] != []  # int kept
        assert compare_case(TABLE, "gusty", _with(s="x"), same_platform)[0] != []


def test_a_case_without_a_bound_is_compared_on_the_tables_platform_only() -> None:
    assert 1.9 > BOUNDED_SPREAD
    diffs, why = compare_case(TABLE, "flapping", _with(a=1.5), False)
    assert diffs is None and "compared on the table's platform only" in why
    assert compare_case(TABLE, "flapping", _with(a=1.0 + 0.5 * CROSS_PLATFORM_RTOL),
                        True)[0] == []
    assert compare_case(TABLE, "flapping", _with(a=1.0 + 2 * CROSS_PLATFORM_RTOL), True)[0] != []
