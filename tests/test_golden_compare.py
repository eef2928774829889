"""The golden table's comparisons (tests/golden.py): exact on the table's platform, within a
tolerance elsewhere, and the spread that marks a case platform-sensitive (docs/testing.md)."""

from __future__ import annotations

import math

from golden import (
    CROSS_PLATFORM_RTOL,
    compare,
    compare_across_platforms,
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
